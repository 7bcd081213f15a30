"""Every typed exception of the project, with the exit code the command line gives it.

The one exit-code contract of every ``sccdc`` command and every node executable:

=====  =====================================================================
code   meaning
=====  =====================================================================
0      done, and the result is good
1      it ran and the result is bad: infeasible, a constraint violated, a
       barrier crossed, a forged source or a stop seen (:class:`BadResultError`)
2      invalid input or environment; the message names the parameter or file
       and what is valid (:class:`InputError`)
3      internal error: one line, and the path where the traceback was saved
128+N  ended by signal N (130 for Ctrl-C, 143 for SIGTERM)
=====  =====================================================================

Errors subclass built-ins where one fits (python-control's convention), so ``except
ValueError`` still catches a :class:`ConfigError`. The command line and the nodes catch
by type, never by class name.
"""

from __future__ import annotations

EXIT_OK = 0
EXIT_BAD_RESULT = 1
EXIT_INPUT = 2
EXIT_INTERNAL = 3
EXIT_SIGNAL_BASE = 128
#: the stdout line a node process prints with its exit code once decided, before the
#: middleware's teardown (``sccdc run`` keeps that code for a process whose teardown hangs)
EXIT_MARK = "SCCDC_EXIT"
#: the stdout line of a process that ended itself in a hung teardown (:class:`..app.ExitWatch`),
#: bypassing the middleware's clean-up: ``sccdc run`` then cleans the shared memory it left
EXIT_CUT = "SCCDC_TEARDOWN_CUT"


class SccdcError(Exception):
    """Base of the project's errors; ``exit_code`` is what a command exits with."""

    exit_code = EXIT_INTERNAL
    label = "error"


class InputError(SccdcError, ValueError):
    """Invalid input or environment: a file, an argument, a message, a missing tool."""

    exit_code = EXIT_INPUT
    label = "input error"


class ConfigError(InputError):
    """A configuration is invalid; the message names the parameter, value and valid range."""

    label = "config error"


class BagError(InputError):
    """A bag cannot be read or does not hold what it claims; the message names the file."""

    label = "bag error"


class BadResultError(SccdcError):
    """The command ran and its result is bad (a violation, a crossing, a forged source)."""

    exit_code = EXIT_BAD_RESULT
    label = "bad result"


class SimulationError(BadResultError, RuntimeError):
    """A run could not continue (non-finite value, math domain error); names t and where."""

    label = "simulation error"


class RunError(BadResultError, RuntimeError):
    """The ROS stack could not be run to the end; the message says which process and why."""

    label = "run error"


class RunStalledError(RunError):
    """The running stack made no progress for the stall timeout; ``t_s`` is the sim time it had reached."""

    def __init__(self, message: str, t_s: float) -> None:
        super().__init__(message)
        self.t_s = t_s


class RunInterruptedError(RunError):
    """A command got SIGINT, SIGTERM or SIGHUP and stopped what it had started."""

    def __init__(self, message: str, signum: int) -> None:
        super().__init__(message)
        self.signum = signum
        self.exit_code = EXIT_SIGNAL_BASE + signum


class BarrierCrossedError(ArithmeticError):
    """``|z_i|`` reached its barrier ``L_i``: the BLF ``log(L^2/(L^2 - z^2))`` is undefined.

    Raised before any term with ``1/(L_i^2 - z_i^2)`` is evaluated, so no NaN is produced.
    ``t`` is filled in by the caller that knows the time.
    """

    def __init__(self, index: int, z: float, L: float, t: float | None = None) -> None:
        self.index = index
        self.z = z
        self.L = L
        self.t = t
        super().__init__(self._text())

    def _text(self) -> str:
        when = "" if self.t is None else f" at t = {self.t:.6g} s"
        return (
            f"barrier crossed: |z{self.index}| = {abs(self.z):.6g} reached "
            f"L{self.index} = {self.L:.6g}{when}"
        )

    def at(self, t: float) -> BarrierCrossedError:
        """Return a copy with the time filled in."""
        return BarrierCrossedError(self.index, self.z, self.L, t)


#: what a law evaluation may raise on a numerically bad point (caught where it is evaluated)
LAW_FAILURES = (ZeroDivisionError, ValueError, OverflowError)

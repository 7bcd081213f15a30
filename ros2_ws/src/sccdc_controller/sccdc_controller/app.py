"""What every command shares: the exit-code contract, output paths, progress lines.

:func:`guarded` runs a command under the contract of :mod:`.core.errors`: 0 good, 1 a bad
result, 2 invalid input naming what is valid, 3 an internal error (one line, and the
file the traceback was saved to), 128+N on signal N. No raw traceback reaches a user.
"""

from __future__ import annotations

import contextlib
import faulthandler
import os
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, TextIO

from .core.errors import (
    EXIT_CUT,
    EXIT_INTERNAL,
    EXIT_SIGNAL_BASE,
    InputError,
    SccdcError,
)
from .core.laws import cache_dir

CONTRACT = """exit codes: 0 done and good; 1 it ran and the result is bad (infeasible, a constraint
violated, a barrier crossed, a forged source, a stop); 2 invalid input or environment (the
message names the parameter or file and what is valid); 3 internal error (one line and the
file the traceback was saved to); 128+N ended by signal N"""


class Interrupted(BaseException):
    """A signal turned into an exception (BaseException: no ``except Exception`` eats it)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


@contextlib.contextmanager
def signals_raise(signums: tuple[int, ...] = (signal.SIGTERM, signal.SIGHUP)) -> Iterator[None]:
    """Turn the given signals into :class:`Interrupted` while the block runs (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, _frame: Any) -> None:
        raise Interrupted(signum)

    old = {s: signal.signal(s, handler) for s in signums}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def worker_init() -> None:
    """Initializer of a local worker process: the client owns the signals.

    Ctrl-C reaches the whole process group; the client reports the interruption and
    shuts its workers down (SIGTERM, which must end a worker quietly rather than run
    the handler it inherited from the client and print a traceback).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    for s in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(s, signal.SIG_DFL)


def crash_dir() -> Path:
    return cache_dir() / "crashes"


def _crash_file(command: str, kind: str = "") -> tuple[Path, TextIO] | None:
    """A new file of this process in the crash folder (``/tmp`` if that is not writable), its first
    line the command line; its path and the open file, or None if nothing is writable."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    for base in (crash_dir(), Path("/tmp")):  # noqa: S108 - the fallback when the cache is not writable
        try:
            base.mkdir(parents=True, exist_ok=True)
            path = base / f"{command}-{stamp}-{os.getpid()}{kind}.txt"
            f = path.open("w", encoding="utf-8")
        except OSError:
            continue
        f.write(f"{command}: {' '.join(sys.argv)}\n")
        return path, f
    return None


def save_traceback(command: str, exc: BaseException) -> Path | None:
    """Write the traceback of ``exc`` to a file of its own; its path (None if nothing writable)."""
    made = _crash_file(command)
    if made is None:
        return None
    path, f = made
    with f:
        f.write("".join(traceback.format_exception(type(exc), exc, exc.__traceback__)))
    return path


class ExitWatch:
    """Ends a process that has not ended ``limit_s`` after it was armed, with the code it decided.

    Armed by a stop signal and again once the process has printed its verdict; what is left
    after either is closing files and the middleware's teardown, 0.1-0.2 s for a node here.
    That teardown was seen to hang (in one CI run of hundreds, on 2026-12-24, never
    reproduced); a hung process then waited for its launcher's SIGKILL, and its exit code
    and every clue of where it hung were lost. At the deadline every Python thread's stack
    goes to a file of its own, written by faulthandler's own thread, which needs no GIL: a
    hang that holds the GIL (a DDS thread's callback blocked on it while the main thread
    waits in a destroy) still leaves its stacks. Just after, if the GIL is free, one line
    names the file and the process ends with ``os._exit``: with the code it printed as
    decided, else ``undecided`` (128 + N when a signal armed it, as the contract has it for a
    process ended by signal N). Where the GIL stays held, the launcher's kill ends it, the
    stacks written. :meth:`disarm` once the teardown is over.
    """

    #: below the 5 s after which ``sccdc run`` (:meth:`.runner.ProcessGroup.stop`) kills
    #: and ros2 launch escalates SIGINT to SIGTERM; 20 times a normal node's stop
    LIMIT_S = 4.0

    def __init__(self, command: str, limit_s: float = LIMIT_S) -> None:
        self.command = command
        self.limit_s = limit_s
        self.code: int | None = None
        self.undecided = EXIT_INTERNAL
        self.reason = ""
        self._stacks: tuple[Path, TextIO] | None = None
        self._over = threading.Event()

    def arm(self, reason: str, code: int | None = None, undecided: int = EXIT_INTERNAL) -> None:
        """Start the clock, once (a later call only records a decided ``code``).

        ``undecided``: the exit code should the clock run out before a ``code`` is decided.
        Called from a signal handler too: Python runs it in the main thread between bytecodes.
        """
        if code is not None:
            self.code = code
        if self.reason:
            return
        self.reason = reason
        self.undecided = undecided
        self._stacks = _crash_file(self.command, "-stacks")
        if self._stacks is not None:
            self._stacks[1].write(f"did not end {self.limit_s:g} s after {reason}; the stack of every thread:\n")
            self._stacks[1].flush()
            faulthandler.dump_traceback_later(self.limit_s, file=self._stacks[1])
        threading.Thread(target=self._expire, name="exit-watch", daemon=True).start()

    def disarm(self) -> None:
        """The teardown is over: no dump, no exit, and the stacks file (its header only) removed."""
        if not self.reason or self._over.is_set():
            return
        self._over.set()
        faulthandler.cancel_dump_traceback_later()
        if self._stacks is not None:
            self._stacks[1].close()
            self._stacks[0].unlink(missing_ok=True)

    def _expire(self) -> None:
        if self._over.wait(self.limit_s + 0.2):  # + 0.2: after faulthandler's dump
            return
        code = self.undecided if self.code is None else self.code
        where = f"the stack of every thread saved to {self._stacks[0]}" if self._stacks else "no file was writable"
        print(f"{self.command}: teardown error: did not end {self.limit_s:g} s after {self.reason}; "
              f"{where}; exiting {code}", file=sys.stderr, flush=True)
        print(EXIT_CUT, flush=True)
        os._exit(code)


def internal_error(command: str, exc: BaseException, err: TextIO | None = None) -> int:
    """Report an unexpected exception in one line, the traceback saved to a file; exit code 3."""
    path = save_traceback(command, exc)
    where = f"; traceback saved to {path}" if path else "; the traceback could not be saved"
    text = str(exc).splitlines()[0][:300] if str(exc) else ""
    print(f"{command}: internal error: {type(exc).__name__}{': ' + text if text else ''}{where}",
          file=err or sys.stderr, flush=True)
    return EXIT_INTERNAL


def guarded(command: str, fn: Callable[[], int]) -> int:
    """Run ``fn`` under the exit-code contract (see the module docstring)."""
    try:
        with signals_raise():
            return int(fn())
    except SccdcError as exc:
        print(f"{command}: {exc.label}: {exc}", file=sys.stderr, flush=True)
        return exc.exit_code
    except KeyboardInterrupt:
        print(f"{command}: interrupted (SIGINT)", file=sys.stderr, flush=True)
        return EXIT_SIGNAL_BASE + signal.SIGINT
    except Interrupted as sig:
        print(f"{command}: interrupted ({signal.Signals(sig.signum).name})", file=sys.stderr, flush=True)
        return EXIT_SIGNAL_BASE + sig.signum
    except BrokenPipeError:
        # the reader of our output went away (``| head``): the shell's convention
        with contextlib.suppress(OSError):
            sys.stderr.close()
        return EXIT_SIGNAL_BASE + signal.SIGPIPE
    except SystemExit:
        raise  # argparse: 0 for --help, 2 for a usage error, with its own message
    except RecursionError as exc:
        return internal_error(command, exc)
    except Exception as exc:  # the contract: no raw traceback, whatever the input
        return internal_error(command, exc)




# ------------------------------------------------------------------------------------
# output paths: checked before any work, never overwriting an earlier run
# ------------------------------------------------------------------------------------
def writable_dir(path: Path, what: str) -> None:
    """InputError unless a file can be made in ``path``: a probe written and removed, not ``os.access``,
    which says yes to root for a read-only mount or ``/proc``."""
    probe = path / f".sccdc-write-probe-{os.getpid()}"
    try:
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise InputError(f"{what} {path}: not writable ({exc.strerror or exc})") from None


def fresh_dir(path: str | Path, what: str) -> Path:
    """A directory to write into: new, or existing and empty; created now and checked writable."""
    p = Path(path)
    if p.is_symlink() and not p.exists():
        raise InputError(f"{what} {p}: a dangling symbolic link (to {os.readlink(p)}); choose another path")
    if p.exists():
        if not p.is_dir():
            raise InputError(f"{what} {p}: exists and is not a directory; choose a new directory")
        entries = [e.name for e in p.iterdir()]
        if entries:
            shown = ", ".join(sorted(entries)[:5]) + (", ..." if len(entries) > 5 else "")
            raise InputError(f"{what} {p}: holds files of an earlier run ({shown}); they are never overwritten: "
                             "choose a new or empty directory")
    else:
        try:
            p.mkdir(parents=True)
        except OSError as exc:
            raise InputError(f"{what} {p}: cannot be created ({exc.strerror or exc})") from None
    writable_dir(p, what)
    return p


def fresh_file(path: str | Path, what: str) -> Path:
    """A file to write: must not exist; its directory exists (or is created) and is writable."""
    p = Path(path)
    if p.is_symlink() or p.exists():
        kind = "a directory" if p.is_dir() else "a file"
        raise InputError(f"{what} {p}: {kind} exists already; it is never overwritten: choose a new name")
    parent = p.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{what} {p}: its directory cannot be created ({exc.strerror or exc})") from None
    if not parent.is_dir():
        raise InputError(f"{what} {p}: {parent} is not a directory")
    writable_dir(parent, what)
    return p


def new_run_dir(base: str | Path) -> Path:
    """``base/<date>-<time>`` (with a suffix if taken): the default output of one run.

    A ``latest`` link in ``base`` points at it, so the newest figures are at a fixed path.
    """
    root = Path(base)
    stamp = time.strftime("%Y%m%d-%H%M%S")
    for k in range(1000):
        cand = root / (stamp if k == 0 else f"{stamp}-{k}")
        if not cand.exists() and not cand.is_symlink():
            out = fresh_dir(cand, "--out")
            link = root / "latest"
            with contextlib.suppress(OSError):
                if link.is_symlink():
                    link.unlink()
                if not link.exists():
                    link.symlink_to(cand.name)
            return out
    raise InputError(f"--out: no free run directory under {root}")


# ------------------------------------------------------------------------------------
# progress
# ------------------------------------------------------------------------------------
class Progress:
    """A progress line: live on a terminal, a line per tenth of the work otherwise."""

    def __init__(self, what: str, total: float, unit: str = "", stream: TextIO | None = None,
                 already: float = 0.0) -> None:
        self.what = what
        self.already = already  # done before this process started (a resume): not in the rate
        self.total = total
        self.unit = unit
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty()
        self.start = time.monotonic()
        self.next_tenth = 0.1
        self.last_draw = 0.0
        self.open = False

    def __call__(self, done: float, extra: str = "") -> None:
        frac = done / self.total if self.total else 1.0
        now = time.monotonic()
        if self.tty:
            if now - self.last_draw < 0.1 and frac < 1.0:
                return
        elif frac + 1e-12 < self.next_tenth:
            return
        self.last_draw = now
        elapsed = now - self.start
        rate = (done - self.already) / elapsed if elapsed > 0 else 0.0
        text = (f"  {self.what}: {done:,.6g} / {self.total:,.6g}{self.unit} ({100 * frac:5.1f} %), "
                f"{rate:,.3g}{self.unit}/s, {elapsed:.0f} s{(', ' + extra) if extra else ''}")
        if self.tty:
            print(f"\r{text}\x1b[K", end="", file=self.stream, flush=True)
            self.open = True
        else:
            print(text, file=self.stream, flush=True)
            self.next_tenth = (int(frac * 10) + 1) / 10
        if frac >= 1.0:
            self.close()

    def close(self) -> None:
        if self.open:
            print(file=self.stream, flush=True)
            self.open = False


def derivation_progress(stream: TextIO | None = None) -> Callable[[str, float], None]:
    """A :data:`~.core.laws.DeriveProgress` that speaks once building the law has taken 2 s."""
    out = stream or sys.stderr
    start = time.monotonic()

    def show(what: str, _stage_s: float) -> None:
        elapsed = time.monotonic() - start
        if elapsed >= 2.0:
            print(f"  building the law: {what} ({elapsed:.1f} s so far)", file=out, flush=True)

    return show

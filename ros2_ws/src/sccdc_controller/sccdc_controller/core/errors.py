"""Exceptions of the numerical core (all subclass built-ins, as python-control does)."""

from __future__ import annotations


class ConfigError(ValueError):
    """A configuration is invalid; the message names the parameter, value and valid range."""


class InfeasibleError(ValueError):
    """A feasibility condition of Theorem 1 (or of sampling) fails before a run starts."""


class SimulationError(RuntimeError):
    """A run could not continue (non-finite value, math domain error); names t and where."""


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

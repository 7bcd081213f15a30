"""Small dense linear algebra the core needs beyond numpy (numpy has no matrix exponential)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def expm(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """Matrix exponential by scaling and squaring with a degree-20 Taylor polynomial.

    For the small (<= 6x6) observer matrices of this project the scaled norm is at most
    1/2, where the truncation error of the degree-20 series is below 1e-25 relative, so
    the result is accurate to rounding.
    """
    a = np.asarray(a, dtype=float)
    if a.ndim != 2 or a.shape[0] != a.shape[1]:
        raise ValueError("expm needs a square matrix")
    norm = float(np.max(np.sum(np.abs(a), axis=1))) if a.size else 0.0
    squarings = max(0, int(np.ceil(np.log2(norm / 0.5))) if norm > 0.5 else 0)
    scaled = a / (2.0**squarings)
    result = np.eye(a.shape[0])
    term = np.eye(a.shape[0])
    for k in range(1, 21):
        term = term @ scaled / k
        result = result + term
    for _ in range(squarings):
        result = result @ result
    return result


def zoh_discretize(
    a: NDArray[np.float64], b: NDArray[np.float64], dt_s: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Exact discretization of ``q' = A q + B w`` with ``w`` held over ``dt_s``.

    Returns ``(Phi, Gamma)`` with ``q_{k+1} = Phi q_k + Gamma w_k``, from the exponential
    of the augmented matrix ``[[A, B], [0, 0]] dt``.
    """
    m, r = b.shape
    aug = np.zeros((m + r, m + r))
    aug[:m, :m] = a
    aug[:m, m:] = b
    e = expm(aug * dt_s)
    return e[:m, :m], e[:m, m:]


def foh_discretize(
    a: NDArray[np.float64], b: NDArray[np.float64], dt_s: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Exact discretization of ``q' = A q + B w`` with ``w`` linear over ``dt_s``.

    ``w(t_k + s) = w_k + (w_{k+1} - w_k) s / dt``. Returns ``(Phi, Gamma0, Gamma1)`` with
    ``q_{k+1} = Phi q_k + Gamma0 w_k + Gamma1 (w_{k+1} - w_k)``, from the exponential of
    ``[[A dt, B dt, 0], [0, 0, I], [0, 0, 0]]`` (first-order hold).
    """
    m, r = b.shape
    aug = np.zeros((m + 2 * r, m + 2 * r))
    aug[:m, :m] = a * dt_s
    aug[:m, m:m + r] = b * dt_s
    aug[m:m + r, m + r:] = np.eye(r)
    e = expm(aug)
    return e[:m, :m], e[:m, m:m + r], e[:m, m + r:]


def hurwitz(coeffs: list[float]) -> bool:
    """Whether the monic polynomial ``s^k + c1 s^(k-1) + ... + ck`` is Hurwitz (k <= 3)."""
    if len(coeffs) == 2:
        c1, c2 = coeffs
        return c1 > 0 and c2 > 0
    if len(coeffs) == 3:
        c1, c2, c3 = coeffs
        return c1 > 0 and c2 > 0 and c3 > 0 and c1 * c2 > c3
    raise ValueError("only degrees 2 and 3 are used")

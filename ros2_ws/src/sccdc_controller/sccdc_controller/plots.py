"""Figures of a closed-loop run: tracking error, states with constraint bands, z with barriers."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .core.simulate import SimResult


def constraint_band(ax: Any, k_c: float, top: float, i: int) -> None:
    """Shade ``|x_i| > k_ci`` up to ``top`` and draw the bounds (label ``±k_ci``)."""
    ax.axhspan(k_c, top, color="red", alpha=0.12)
    ax.axhspan(-top, -k_c, color="red", alpha=0.12)
    ax.axhline(k_c, color="red", lw=1, label=f"±k_c{i + 1} = {k_c:g}")
    ax.axhline(-k_c, color="red", lw=1)


def barrier_lines(ax: Any, L: float, i: int) -> None:
    """Draw the barriers ``±L_i`` of ``z_i``."""
    ax.axhline(L, color="purple", lw=1, label=f"±L{i + 1} = {L:g}")
    ax.axhline(-L, color="purple", lw=1)


def finish_panel(ax: Any, ylabel: str) -> None:
    ax.set_ylabel(ylabel)
    ax.legend(loc="upper right", fontsize=8)
    ax.grid(alpha=0.3)


def plot_run(res: SimResult, k_c: tuple[float, ...], barriers: tuple[float, ...] | None,
             out_dir: str | Path, title: str) -> list[Path]:
    """Write ``tracking.png``, ``states.png``, ``z.png`` and ``input.png`` into ``out_dir``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []
    t = res.t
    n = res.x.shape[1]

    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    axes[0].plot(t, res.x1d, "k--", label="x1d (reference)")
    axes[0].plot(t, res.x[:, 0], label="x1")
    axes[0].set_ylabel("output")
    axes[0].legend(loc="upper right")
    axes[1].plot(t, res.x[:, 0] - res.x1d)
    axes[1].set_ylabel("tracking error x1 - x1d")
    axes[1].set_xlabel("t [s]")
    half = t >= t[-1] / 2 if len(t) else t
    if np.any(half):
        lim = float(np.max(np.abs((res.x[:, 0] - res.x1d)[half])))
        axes[1].set_title(f"max |e| in the second half: {lim:.3g} (symlog: linear below it)", fontsize=9)
        if lim > 0:
            # the start-up transient is 100x the steady error; symlog shows both
            axes[1].set_yscale("symlog", linthresh=lim)
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    paths.append(out / "tracking.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    fig, axes = plt.subplots(n, 1, figsize=(8, 2.4 * n), sharex=True, squeeze=False)
    for i in range(n):
        ax = axes[i, 0]
        ax.plot(t, res.x[:, i], label=f"x{i + 1}")
        top = max(k_c[i] * 1.15, float(np.max(np.abs(res.x[:, i]))) if len(t) else k_c[i])
        constraint_band(ax, k_c[i], top, i)
        finish_panel(ax, f"x{i + 1}")
    axes[-1, 0].set_xlabel("t [s]")
    fig.suptitle(title + ": states and constraints")
    fig.tight_layout()
    paths.append(out / "states.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    nz = res.z.shape[1]
    fig, axes = plt.subplots(nz, 1, figsize=(8, 2.4 * nz), sharex=True, squeeze=False)
    for i in range(nz):
        ax = axes[i, 0]
        ax.plot(t, res.z[:, i], label=f"z{i + 1}")
        if barriers is not None:
            barrier_lines(ax, barriers[i], i)
        finish_panel(ax, f"z{i + 1}")
    axes[-1, 0].set_xlabel("t [s]")
    fig.suptitle(title + ": backstepping errors")
    fig.tight_layout()
    paths.append(out / "z.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(8, 3))
    ax.plot(t, res.u)
    ax.set_yscale("symlog", linthresh=max(1.0, float(np.median(np.abs(res.u))) if len(t) else 1.0))
    ax.set_ylabel("u (symlog)")
    ax.set_xlabel("t [s]")
    ax.grid(alpha=0.3)
    fig.suptitle(title + ": control input")
    fig.tight_layout()
    paths.append(out / "input.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    return paths

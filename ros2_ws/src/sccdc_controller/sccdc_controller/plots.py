"""Every figure of the project: one run (simulate, run), a comparison (compare, report), a sweep.

Conventions: states with their constraint bands, ``z_i`` with their barriers, the input
with the actuator limit when there is one, state units on the axes, tick labels in
``%.3g`` (never ``4.15538x10^-5``). A run that diverged is drawn up to where it diverged
and left out of the axis limits, so the other runs stay visible.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .core.config import Config
from .core.simulate import SimResult

COLORS = {"sccdc": "tab:blue", "fnrcdc": "tab:orange", "flc": "tab:green", "rfc": "tab:red", "pi": "tab:purple"}


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def readable_ticks(ax: Any) -> None:
    """Tick labels in ``%.3g`` on both axes."""
    from matplotlib.ticker import FuncFormatter

    fmt = FuncFormatter(lambda v, _pos: f"{v:.3g}")
    ax.yaxis.set_major_formatter(fmt)
    ax.xaxis.set_major_formatter(fmt)


def constraint_band(ax: Any, k_c: float, top: float, i: int, unit: str = "") -> None:
    """Shade ``|x_i| > k_ci`` up to ``top`` and draw the bounds (label ``±k_ci``)."""
    ax.axhspan(k_c, top, color="red", alpha=0.12)
    ax.axhspan(-top, -k_c, color="red", alpha=0.12)
    ax.axhline(k_c, color="red", lw=1, label=f"±k_c{i + 1} = {k_c:g}{(' ' + unit) if unit else ''}")
    ax.axhline(-k_c, color="red", lw=1)


def barrier_lines(ax: Any, L: float, i: int) -> None:
    """Draw the barriers ``±L_i`` of ``z_i``."""
    ax.axhline(L, color="purple", lw=1, label=f"±L{i + 1} = {L:g}")
    ax.axhline(-L, color="purple", lw=1)


def limit_lines(ax: Any, u_max: float | None) -> None:
    if u_max is not None:
        ax.axhline(u_max, color="red", lw=1, ls="--", label=f"±u_max = {u_max:g}")
        ax.axhline(-u_max, color="red", lw=1, ls="--")


def finish_panel(ax: Any, ylabel: str) -> None:
    ax.set_ylabel(ylabel)
    handles, _ = ax.get_legend_handles_labels()
    if handles:
        ax.legend(loc="upper right", fontsize=8)
    ax.grid(alpha=0.3)
    readable_ticks(ax)


def _unit(cfg: Config, i: int, rate: bool = False) -> str:
    u = cfg.plant.units[i]
    if rate:
        return f" [{u}/s]" if u else " [1/s]"
    return f" [{u}]" if u else ""


def _save(plt: Any, fig: Any, path: Path, paths: list[Path]) -> None:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    paths.append(path)


def _symlog_error(ax: Any, t: np.ndarray, e: np.ndarray) -> float:
    half = t >= t[-1] / 2 if len(t) else t
    lim = float(np.nanmax(np.abs(e[half]))) if np.any(half) and np.isfinite(e[half]).any() else 0.0
    if lim > 0:
        # the start-up transient is 100x the steady error; symlog shows both
        ax.set_yscale("symlog", linthresh=lim)
    return lim


def input_panel(ax: Any, t: np.ndarray, u: np.ndarray, u_applied: np.ndarray, u_max: float | None,
                label: str = "u", color: str | None = None) -> None:
    ax.plot(t, u, color=color, lw=1, label=f"{label} commanded" if u_max is not None else label)
    if u_max is not None:
        ax.plot(t, u_applied, color=color, lw=1, ls=":", label=f"{label} applied")
    limit_lines(ax, u_max)
    finite = np.abs(u[np.isfinite(u)])
    ax.set_yscale("symlog", linthresh=max(1.0, float(np.median(finite)) if finite.size else 1.0))


def plot_run(res: SimResult, cfg: Config, barriers: tuple[float, ...] | None, out_dir: str | Path,
             title: str) -> list[Path]:
    """Write ``tracking.png``, ``states.png``, ``z.png`` and ``input.png`` into ``out_dir``."""
    plt = _plt()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []
    t = res.t
    n = res.x.shape[1]
    k_c = cfg.plant.k_c

    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    axes[0].plot(t, res.x1d, "k--", label="x1d (reference)")
    axes[0].plot(t, res.x[:, 0], label="x1")
    finish_panel(axes[0], f"output{_unit(cfg, 0)}")
    e = res.x[:, 0] - res.x1d
    axes[1].plot(t, e)
    lim = _symlog_error(axes[1], t, e)
    axes[1].set_title(f"max |e| in the second half: {lim:.3g} (symlog: linear below it)", fontsize=9)
    finish_panel(axes[1], f"tracking error x1 - x1d{_unit(cfg, 0)}")
    axes[1].set_xlabel("t [s]")
    fig.suptitle(title)
    _save(plt, fig, out / "tracking.png", paths)

    fig, axes = plt.subplots(n, 1, figsize=(8, 2.4 * n), sharex=True, squeeze=False)
    for i in range(n):
        ax = axes[i, 0]
        ax.plot(t, res.x[:, i], label=f"x{i + 1}")
        top = max(k_c[i] * 1.15, float(np.nanmax(np.abs(res.x[:, i]))) if len(t) else k_c[i])
        constraint_band(ax, k_c[i], top, i, cfg.plant.units[i])
        finish_panel(ax, f"x{i + 1}{_unit(cfg, i)}")
    axes[-1, 0].set_xlabel("t [s]")
    fig.suptitle(title + ": states and constraints")
    _save(plt, fig, out / "states.png", paths)

    nz = res.z.shape[1]
    fig, axes = plt.subplots(nz, 1, figsize=(8, 2.4 * nz), sharex=True, squeeze=False)
    for i in range(nz):
        ax = axes[i, 0]
        ax.plot(t, res.z[:, i], label=f"z{i + 1}")
        if barriers is not None:
            barrier_lines(ax, barriers[i], i)
        finish_panel(ax, f"z{i + 1}{_unit(cfg, i)}")
    axes[-1, 0].set_xlabel("t [s]")
    fig.suptitle(title + ": backstepping errors")
    _save(plt, fig, out / "z.png", paths)

    fig, ax = plt.subplots(figsize=(8, 3))
    input_panel(ax, t, res.u, res.u_applied, cfg.plant.u_max)
    finish_panel(ax, "u (symlog)")
    ax.set_xlabel("t [s]")
    fig.suptitle(title + ": control input")
    _save(plt, fig, out / "input.png", paths)
    return paths


# ------------------------------------------------------------------------------------
# comparison figures (compare, report): the paper's figures for the example
# ------------------------------------------------------------------------------------
@dataclass
class Curve:
    """One controller's run in a comparison figure."""

    law: str
    res: SimResult
    estimate_names: tuple[str, ...]  # the observer state layout of its q
    observed: tuple[int, ...]  # channels with an observer (1-based)
    barriers: tuple[float, ...] | None
    uses_observer: bool

    @property
    def label(self) -> str:
        d = self.res.diverged
        return self.law.upper() + (f" (diverged at t = {d['t']:.3g} s)" if d else "")


def _ylim_from(ax: Any, curves: Sequence[tuple[Curve, np.ndarray]], floor: float = 0.0) -> None:
    """Axis limits from the runs that did not diverge (a diverged one would flatten the rest)."""
    kept = [np.abs(v[np.isfinite(v)]) for c, v in curves if c.res.diverged is None and v.size]
    top = max([floor, *(float(v.max()) for v in kept if v.size)])
    if top > 0 and any(c.res.diverged is not None for c, _ in curves):
        ax.set_ylim(-1.1 * top, 1.1 * top)


def comparison_figures(curves: Sequence[Curve], cfg: Config, out: Path, title: str) -> list[Path]:
    """The paper's figures for this example, numbered from ``report.first_figure``.

    1. reference and tracking errors of all controllers            (paper Figs. 1, 8)
    2. per state: ``x_i``, its estimate and the estimation error      (Figs. 2-3, 9-11)
    3. per observed channel: ``Delta_i``, its estimate and the error  (Figs. 4-5, 12-13)
    4. ``z_i`` of SCCDC with their barriers                         (Figs. 6, 14)
    5. the states of SCCDC and FNRCDC with the constraint bands     (Figs. 7, 15)
    6. the input of every controller, with the actuator limit
    """
    plt = _plt()
    ran = [c for c in curves if len(c.res.t)]
    if not ran:
        return []
    n = cfg.n
    k_c = cfg.plant.k_c
    number = cfg.report.first_figure
    paths: list[Path] = []

    def save(fig: Any, stem: str) -> None:
        nonlocal number
        _save(plt, fig, out / f"fig{number:02d}_{stem}.png", paths)
        number += 1

    observed = [c for c in ran if c.uses_observer] or ran[:1]

    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    axes[0].plot(ran[0].res.t, ran[0].res.x1d, "k", label="x1d")
    finish_panel(axes[0], f"x1d{_unit(cfg, 0)}")
    steady = 0.0
    errs = []
    for c in ran:
        r = c.res
        e = r.x[:, 0] - r.x1d
        errs.append((c, e))
        axes[1].plot(r.t, e, color=COLORS.get(c.law), label=c.label, lw=1)
        half = r.t >= r.t[-1] / 2
        if c.res.diverged is None and np.any(half):
            steady = max(steady, float(np.nanmax(np.abs(e[half]))))
    axes[1].set_yscale("symlog", linthresh=max(steady / 10, 1e-6))
    _ylim_from(axes[1], errs)
    finish_panel(axes[1], f"tracking error x1 - x1d{_unit(cfg, 0)} (symlog)")
    axes[1].set_xlabel("t [s]")
    fig.suptitle(f"{title}: desired trajectory and tracking errors")
    save(fig, "tracking")

    def estimate_figure(top: str, error: str, linthresh: float, suptitle: str, name: str,
                        draw: Any) -> None:
        fig, axes = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
        draw(axes)
        finish_panel(axes[0], top)
        axes[1].set_yscale("symlog", linthresh=linthresh)
        finish_panel(axes[1], error)
        axes[1].set_xlabel("t [s]")
        fig.suptitle(suptitle)
        save(fig, name)

    for i in range(n):
        name = f"xh{i + 1}"
        with_est = [c for c in observed if name in c.estimate_names]

        def draw_state(axes: Any, i: int = i, name: str = name, with_est: list[Curve] = with_est) -> None:
            for c in observed:
                r = c.res
                axes[0].plot(r.t, r.x[:, i], color=COLORS.get(c.law), label=f"x{i + 1} ({c.law.upper()})")
            for c in with_est:
                r = c.res
                xh = r.q[:, c.estimate_names.index(name)]
                axes[0].plot(r.t, xh, "--", color=COLORS.get(c.law), label=f"x̂{i + 1} ({c.law.upper()})")
                axes[1].plot(r.t, r.x_meas[:, i] - xh, color=COLORS.get(c.law), label=c.law.upper())

        if not with_est:
            continue  # a channel without an observer has no estimate to show
        estimate_figure(f"x{i + 1} and estimate{_unit(cfg, i)}", f"error x{i + 1} - x̂{i + 1}{_unit(cfg, i)}", 1e-4,
                        f"{title}: x{i + 1}, its estimate and the estimation error", f"x{i + 1}_estimate", draw_state)

    for ch in ran[0].observed:
        def draw_dist(axes: Any, ch: int = ch) -> None:
            for j, c in enumerate(observed):
                r = c.res
                if j == 0 and np.isfinite(r.delta[:, ch - 1]).any():
                    axes[0].plot(r.t, r.delta[:, ch - 1], "k", label=f"Delta{ch} (true)")
                axes[0].plot(r.t, r.xe_hat[:, ch - 1], "--", color=COLORS.get(c.law),
                             label=f"xe_hat{ch} ({c.law.upper()})")
                axes[1].plot(r.t, r.delta[:, ch - 1] - r.xe_hat[:, ch - 1], color=COLORS.get(c.law),
                             label=c.law.upper())

        estimate_figure(f"Delta{ch}{_unit(cfg, ch - 1, rate=True)}", f"estimation error{_unit(cfg, ch - 1, rate=True)}",
                        1e-2, f"{title}: disturbance of channel {ch}, its ESO estimate and the error",
                        f"d{ch}_estimate", draw_dist)

    sc = next((c for c in ran if c.barriers), None)  # the barrier law (SCCDC)
    if sc is not None:
        r = sc.res
        fig, axes = plt.subplots(n, 1, figsize=(8, 2.3 * n), sharex=True, squeeze=False)
        for i in range(n):
            ax = axes[i, 0]
            ax.plot(r.t, r.z[:, i], color=COLORS["sccdc"], label=f"z{i + 1}")
            if sc.barriers:
                barrier_lines(ax, sc.barriers[i], i)
            finish_panel(ax, f"z{i + 1}{_unit(cfg, i)}")
        axes[-1, 0].set_xlabel("t [s]")
        fig.suptitle(f"{title}: z_i of {sc.law.upper()} and their barriers")
        save(fig, "z_barriers")

    fig, axes = plt.subplots(n, 1, figsize=(8, 2.3 * n), sharex=True, squeeze=False)
    for i in range(n):
        ax = axes[i, 0]
        top = k_c[i]
        for c in observed:
            r = c.res
            ax.plot(r.t, r.x[:, i], color=COLORS.get(c.law), label=c.label, lw=1)
            if c.res.diverged is None:
                top = max(top, float(np.nanmax(np.abs(r.x[:, i]))))
        constraint_band(ax, k_c[i], top * 1.05, i, cfg.plant.units[i])
        ax.set_ylim(-1.1 * top, 1.1 * top)
        finish_panel(ax, f"x{i + 1}{_unit(cfg, i)}")
    axes[-1, 0].set_xlabel("t [s]")
    fig.suptitle(f"{title}: states with their constraints")
    save(fig, "states_constraints")

    fig, ax = plt.subplots(figsize=(8, 3.5))
    us = []
    for c in ran:
        r = c.res
        ax.plot(r.t, r.u, color=COLORS.get(c.law), lw=1, label=c.label)
        us.append((c, r.u))
    limit_lines(ax, cfg.plant.u_max)
    finite = np.concatenate([np.abs(v[np.isfinite(v)]) for c, v in us if c.res.diverged is None] or [np.ones(1)])
    ax.set_yscale("symlog", linthresh=max(1.0, float(np.median(finite)) if finite.size else 1.0))
    _ylim_from(ax, us, cfg.plant.u_max or 0.0)
    finish_panel(ax, "u (symlog)")
    ax.set_xlabel("t [s]")
    fig.suptitle(f"{title}: control input of every controller")
    save(fig, "input")
    return paths


# ------------------------------------------------------------------------------------
# sweep
# ------------------------------------------------------------------------------------
def sweep_margins(margins: np.ndarray, path: Path, controller: str, runs: int, violated: int) -> None:
    """Histograms of each state's smallest margin ``min_t (k_ci - |x_i|)/k_ci`` over the runs."""
    plt = _plt()
    n = margins.shape[1]
    fig, axes = plt.subplots(n, 1, figsize=(7, 2.2 * n + 0.6), squeeze=False)
    for i in range(n):
        ax = axes[i, 0]
        col = margins[:, i][np.isfinite(margins[:, i])]
        if col.size:
            ax.hist(col, bins=40, color="tab:blue")
        ax.axvline(0.0, color="red", label="constraint")
        ax.set_xlabel(f"smallest margin of x{i + 1}: min_t (k_c{i + 1} - |x{i + 1}|)/k_c{i + 1}")
        ax.set_ylabel("runs")
        finish_panel(ax, "runs")
    fig.suptitle(f"{controller}: {runs} runs, {violated} with violations")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ------------------------------------------------------------------------------------
# tune
# ------------------------------------------------------------------------------------
def tune_history(rows: Sequence[tuple[int, float, bool]], path: Path) -> None:
    """Every trial's objective (feasible or not) and the best feasible one so far, against the trial."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 4))
    if rows:
        n = np.array([r[0] for r in rows])
        v = np.array([r[1] for r in rows])
        ok = np.array([r[2] for r in rows])
        real = v < 1e5  # trials refused before a full run have no steady error
        ax.scatter(n[ok & real], v[ok & real], s=10, color="tab:blue", label="feasible trial")
        ax.scatter(n[~ok & real], v[~ok & real], s=8, color="tab:red", alpha=0.4, marker="x", label="infeasible trial")
        best, line = np.inf, []
        for k, val, feasible in rows:
            if feasible:
                best = min(best, val)
            line.append((k, best))
        pts = [(k, b) for k, b in line if np.isfinite(b)]
        if pts:
            ax.step([k for k, _ in pts], [b for _, b in pts], where="post", color="k", label="best feasible so far")
        if np.any(real & (v > 0)):  # log needs a positive value to show; an all-refused study has none
            ax.set_yscale("log")
        else:
            ax.text(0.5, 0.5, "no trial ran to the end: every one was refused before or during its run",
                    transform=ax.transAxes, ha="center", va="center")
    ax.set_xlabel("trial")
    finish_panel(ax, "steady max |x1 - x1d|")
    fig.suptitle("sccdc tune: the search")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def tuned_vs_start(tuned: SimResult, start: SimResult | None, cfg: Config, path: Path) -> None:
    """Tracking error, states with their bands and u with its limit: the tuned run and the start's."""
    plt = _plt()
    n = cfg.n
    fig, axes = plt.subplots(n + 2, 1, figsize=(8, 2.2 * (n + 2)), sharex=True, squeeze=False)
    runs = [("tuned", tuned, "tab:blue")] + ([("start", start, "tab:gray")] if start is not None else [])
    for label, r, color in runs:
        axes[0, 0].plot(r.t, r.x[:, 0] - r.x1d, color=color, lw=1, label=label)
        for i in range(n):
            axes[1 + i, 0].plot(r.t, r.x[:, i], color=color, lw=1, label=label)
        axes[n + 1, 0].plot(r.t, r.u, color=color, lw=1, label=f"u ({label})")
    _symlog_error(axes[0, 0], tuned.t, tuned.x[:, 0] - tuned.x1d)
    finish_panel(axes[0, 0], f"x1 - x1d{_unit(cfg, 0)}")
    for i in range(n):
        top = max(cfg.plant.k_c[i] * 1.1, float(np.nanmax(np.abs(tuned.x[:, i]))))
        constraint_band(axes[1 + i, 0], cfg.plant.k_c[i], top, i, cfg.plant.units[i])
        finish_panel(axes[1 + i, 0], f"x{i + 1}{_unit(cfg, i)}")
    limit_lines(axes[n + 1, 0], cfg.plant.u_max)
    finish_panel(axes[n + 1, 0], "u")
    axes[-1, 0].set_xlabel("t [s]")
    fig.suptitle("sccdc tune: the tuned gains" + (" against the start" if start is not None else
                                                  " (the start was refused)"))
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)

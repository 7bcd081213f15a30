"""Metrics and plots of a recorded run, computed exactly as for an offline run."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from . import bags
from .core.config import Config
from .core.errors import BarrierCrossedError
from .core.simulate import SimResult, Stack


def result_from_bag(stack: Stack, path: str | Path, wall_s: float) -> SimResult:
    """A :class:`SimResult` from a recorded run (t = sample number x dt, as the loop uses).

    A barrier crossing is reconstructed by evaluating the law at the recorded state and
    estimate of the sample that failed, which gives the same i, z and L the loop saw.
    """
    rec = bags.load_run(path)
    cfg = stack.cfg
    t = rec.seq * cfg.dt_s
    crossed: BarrierCrossedError | None = None
    if rec.failure:
        seq = int(rec.seq[-1]) + 1
        last_state = _failure_sample(path, seq)
        if last_state is not None:
            x, q = last_state
            ts = seq * cfg.dt_s
            try:
                stack.controller.compute(ts, x, q)
            except BarrierCrossedError as exc:
                crossed = exc.at(ts)
    c = stack.constants
    x1d = np.broadcast_to(np.asarray(stack.funcs.x1d_vec((t,), c)[0], dtype=float), t.shape).copy()
    return SimResult(
        law=stack.law, t=t, x=rec.x, q=rec.q, u=rec.u, z=rec.z, alpha=np.zeros((len(t), 0)),
        du_dxn=np.full(len(t), np.nan), x1d=x1d, delta=rec.delta, xe_hat=rec.xe_hat,
        barrier_crossed=crossed, wall_s=wall_s, steps=len(t) - 1,
    )


def _failure_sample(path: str | Path, seq: int) -> tuple[tuple[float, ...], tuple[float, ...]] | None:
    state = est = None
    for topic, _, msg in bags.messages(path, ("/plant/state", "/eso/estimate")):
        if topic == "/plant/state" and int(msg.seq) == seq:
            state = msg
        elif topic == "/eso/estimate" and int(msg.state_seq) == seq:
            est = msg
    if state is None or est is None:
        return None
    return tuple(state.x), tuple(est.q)


def recording_summary(path: str | Path) -> dict[str, Any] | None:
    import json

    f = Path(path) / "recording.json"
    return json.loads(f.read_text()) if f.exists() else None


def plots(res: SimResult, cfg: Config, barriers: tuple[float, ...] | None, out: Path,
          title: str) -> list[Path]:
    from .plots import plot_run

    return plot_run(res, tuple(cfg["plant.k_c"]), barriers, out, title)

"""Random draws of a robustness study from the ``sweep.*`` ranges of a config.

A draw is a pure function of ``(config, seed)``: the true plant's constants (the
controller keeps the nominal ones), an initial state in ``[sweep.x0_lo, sweep.x0_hi]``, and
an initial disturbance-estimate error in ``[sweep.xe0_lo, sweep.xe0_hi]``, and for a
MuJoCo truth the factor on its masses in ``sweep.mass_scale``. The sweep runs
draws; the tuner checks every trial on the same ones (common random numbers).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import Config
from .feasibility import Report, initial_checks
from .simulate import Loop


@dataclass(frozen=True)
class Draw:
    seed: int
    constants: dict[str, float]
    x0: tuple[float, ...]
    xe0_error: tuple[float, ...]
    mass_scale: float = 1.0


def draw(cfg: Config, seed: int) -> Draw:
    rng = np.random.default_rng(seed)
    consts = dict(cfg.plant.constants)
    for name, (lo, hi) in sorted(cfg.sweep.constants.items()):
        consts[name] = float(rng.uniform(lo, hi))
    sw = cfg.sweep
    x0 = tuple(float(rng.uniform(lo, hi)) for lo, hi in zip(sw.x0_lo, sw.x0_hi, strict=True))
    xe = tuple(float(rng.uniform(lo, hi)) for lo, hi in zip(sw.xe0_lo, sw.xe0_hi, strict=True))
    lo, hi = sw.mass_scale
    # drawn last and only when it varies: the draws of every other config stay what they were
    mass = float(rng.uniform(lo, hi)) if hi > lo else lo
    return Draw(seed, consts, x0, xe, mass)


def draw_loop(base: Loop, cfg: Config, seed: int) -> tuple[Loop, str]:
    """The loop of draw ``seed`` and, when its initial state is infeasible, why (else '').

    The observer sees the measured x(0) and an initial disturbance estimate off by the
    drawn error, relative to the true Delta(0, x(0)).
    """
    d = draw(cfg, seed)
    truth = tuple(d.constants[c] for c in base.plant.constant_names)
    delta0 = base.runtime.with_constants(truth).delta(0.0, d.x0)
    q_cfg = cfg.with_values({"plant.x0": list(d.x0), "eso.xhat0": list(d.x0),
                             "eso.xe0": [a + b for a, b in zip(delta0, d.xe0_error, strict=True)]})
    loop = base.for_run(d.x0, base.observers.bank.initial_state(q_cfg), truth, d.mass_scale)
    report = Report(loop.name)
    initial_checks(loop, report)
    errs = report.errors()
    return loop, (f"{errs[0].condition}: {errs[0].message}" if errs else "")

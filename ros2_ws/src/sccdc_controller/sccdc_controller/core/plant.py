"""The true plant of a run, sampled: what the offline simulator and ``plant_sim`` both step.

A :class:`SampledPlant` holds the true state, integrates it over one control period with
the *applied* input held (zero-order hold), and measures it:

* the **actuator** (:class:`Actuator`) limits the commanded input: first the rate
  ``|u_k - u_{k-1}| <= plant.du_max dt_s``, then the amplitude ``|u| <= plant.u_max``;
  the applied input is what the plant integrates, what ``PlantState.u_applied`` carries
  and what the observer uses (else it would learn the saturation as a disturbance);
* the **measurement** adds seeded white noise of ``plant.noise_std`` per state
  (:class:`MeasurementNoise`): the observer and the law see ``x + noise``, the metrics
  the true ``x``.

The truth itself is a :class:`TruePlant`: eq. (1) with ``plant.delta`` integrated by RK4
(:class:`ModelPlant`), or an engine such as MuJoCo (:mod:`.mujoco_plant`). The plant node
makes exactly the calls the offline simulator makes, on the same objects, which is why the
two agree to the bit.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from .config import Config
from .errors import ConfigError
from .interfaces import JointMap
from .model import PlantFunctions, PlantModel, State, build_plant, compile_plant, rk4_step


class TruePlant(Protocol):
    """The truth a sampled plant steps: its state, one held-input period, its disturbance."""

    n: int

    def reset(self, x0: State) -> None: ...

    def state(self) -> State: ...

    def step(self, t_s: float, u: float, dt_s: float) -> None: ...

    def disturbance(self, t_s: float) -> State:
        """The true lumped disturbances Delta_i at the current state (for evaluation)."""
        ...


@dataclass(frozen=True)
class PlantRuntime:
    """The compiled model of a config with a choice of constants (nominal or the truth's)."""

    plant: PlantModel
    funcs: PlantFunctions
    constants: State
    substeps: int

    def step(self, t_s: float, x: State, u: float, dt_s: float) -> State:
        """``x(t + dt)`` from ``x(t)`` with ``u`` held over the period."""
        return rk4_step(self.funcs.rhs, t_s, x, u, self.constants, dt_s, self.substeps)

    def delta(self, t_s: float, x: State) -> State:
        """The true disturbances at ``(t, x)``."""
        return tuple(float(v) for v in self.funcs.delta((t_s,), x, self.constants))

    def with_constants(self, constants: State) -> PlantRuntime:
        return PlantRuntime(self.plant, self.funcs, constants, self.substeps)


def build_plant_runtime(cfg: Config, plant: PlantModel | None = None) -> PlantRuntime:
    model = plant if plant is not None else build_plant(cfg)
    return PlantRuntime(model, compile_plant(model), tuple(cfg.plant.constants[c] for c in model.constant_names),
                        cfg.plant.substeps)


class ModelPlant:
    """Eq. (1) with the true constants, integrated by RK4 (``plant.engine: model``)."""

    def __init__(self, runtime: PlantRuntime) -> None:
        self.runtime = runtime
        self.n = runtime.plant.n
        self._x: State = (0.0,) * self.n

    def reset(self, x0: State) -> None:
        self._x = tuple(float(v) for v in x0)

    def state(self) -> State:
        return self._x

    def step(self, t_s: float, u: float, dt_s: float) -> None:
        self._x = self.runtime.step(t_s, self._x, u, dt_s)

    def disturbance(self, t_s: float) -> State:
        return self.runtime.delta(t_s, self._x)


class Actuator:
    """Rate limit, then amplitude limit, of the commanded input (None: unlimited)."""

    def __init__(self, u_max: float | None, du_max: float | None, dt_s: float) -> None:
        self.u_max = u_max
        self.du_step = None if du_max is None else du_max * dt_s

    def apply(self, u: float, u_prev: float) -> float:
        if self.du_step is not None:
            u = min(max(u, u_prev - self.du_step), u_prev + self.du_step)
        if self.u_max is not None:
            u = min(max(u, -self.u_max), self.u_max)
        return u


class MeasurementNoise:
    """Seeded white noise per state; draws in blocks, one vector per sample, in order."""

    BLOCK = 4096

    def __init__(self, std: Sequence[float], seed: int) -> None:
        self.std = np.asarray(std, dtype=float)
        self.active = bool(np.any(self.std > 0.0))
        self.rng = np.random.default_rng(seed)
        self._block = np.zeros((0, len(self.std)))
        self._next = 0

    def sample(self) -> State:
        if self._next >= len(self._block):
            self._block = self.rng.standard_normal((self.BLOCK, len(self.std))) * self.std
            self._next = 0
        row = self._block[self._next]
        self._next += 1
        return tuple(float(v) for v in row)


class SampledPlant:
    """The plant of one run: true state, applied input, measurement, sample counter ``k``."""

    def __init__(self, truth: TruePlant, actuator: Actuator, noise: MeasurementNoise, x0: State,
                 dt_s: float, joint_map: JointMap | None = None) -> None:
        self.truth = truth
        self.actuator = actuator
        self.noise = noise
        self.dt_s = dt_s
        # read through a JointState, x arrives as scale * (x / scale): the offline loop sees
        # exactly what the nodes read, to the bit
        self.joint_map = joint_map
        self.k = 0
        self.u_applied = 0.0
        self.saturated = False
        truth.reset(x0)
        self.x_true = truth.state()
        self.x = self._measure()

    def _measure(self) -> State:
        # x_raw: the measurement before a JointState's round trip (what a plant publishes, / scale)
        x = self.x_raw = self.x_true if not self.noise.active else tuple(
            a + b for a, b in zip(self.x_true, self.noise.sample(), strict=True))
        return x if self.joint_map is None else self.joint_map.round_trip(x)

    @property
    def t_s(self) -> float:
        return self.k * self.dt_s

    def advance(self, u: float) -> float:
        """Apply ``u`` (through the actuator) over one period; measure; return the applied input."""
        applied = self.actuator.apply(u, self.u_applied)
        self.saturated = applied != u
        self.truth.step(self.k * self.dt_s, applied, self.dt_s)
        self.u_applied = applied
        self.k += 1
        self.x_true = self.truth.state()
        self.x = self._measure()
        return applied

    def disturbance(self) -> State:
        return self.truth.disturbance(self.k * self.dt_s)


def truth_of(cfg: Config, runtime: PlantRuntime, constants: State | None = None, mass_scale: float = 1.0,
             mjcf_dir: Path | None = None) -> TruePlant:
    """The true plant of ``cfg``: the model with the true constants, or the MuJoCo model.

    ``mass_scale``: the MuJoCo truth's mass mismatch; ``mjcf_dir``: what a relative
    ``plant.mjcf`` is relative to (default: the params file's folder).
    """
    rt = runtime if constants is None else runtime.with_constants(constants)
    if cfg.plant.engine == "mujoco":
        from .mujoco_plant import MujocoPlant, resolve_mjcf

        return MujocoPlant(cfg, rt, resolve_mjcf(cfg, mjcf_dir), mass_scale)
    if mass_scale != 1.0:
        raise ConfigError("a mass scale needs plant.engine = 'mujoco' (the model engine's masses are its constants: "
                          "draw those with sweep.constants)")
    return ModelPlant(rt)


def sampled_plant(cfg: Config, runtime: PlantRuntime, constants: State | None = None,
                  x0: State | None = None, mass_scale: float = 1.0, mjcf_dir: Path | None = None) -> SampledPlant:
    """The sampled plant of a run of ``cfg`` (``constants``: the true plant's, when mismatched)."""
    joint_map = JointMap.from_config(cfg) if cfg.interface.state == "joint_state" else None
    return SampledPlant(truth_of(cfg, runtime, constants, mass_scale, mjcf_dir),
                        Actuator(cfg.plant.u_max, cfg.plant.du_max, cfg.dt_s),
                        MeasurementNoise(cfg.plant.noise_std, cfg.plant.noise_seed),
                        cfg.plant.x0 if x0 is None else x0, cfg.dt_s, joint_map)

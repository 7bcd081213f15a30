"""The MuJoCo engine as the true plant (``plant.engine: mujoco``): physics no one here wrote.

The MJCF model of ``plant.mjcf`` is the truth; the YAML's ``mu`` and ``G`` are only what
the controller believes. MuJoCo steps the model with its own integrator and timestep
(``option timestep``, which must divide ``dt_s``: ``dt_s / timestep`` steps per control
period, the input held). The state map of the interfaces (:class:`.interfaces.JointMap`)
says which joint coordinate each ``x_i`` is: ``scale_i * qpos`` of a position state's
joint, ``scale_i * qvel`` of a velocity state's.

* **Input**: ``u`` (after the actuator model of :mod:`.plant`) goes to the motor actuator
  ``plant.actuator`` as its control. Its ``ctrlrange`` must be ``+-plant.u_max`` (one
  limit, declared once in the YAML and checked against the model), so MuJoCo's own clamp
  never differs from ours.
* **Disturbance**: ``plant.delta_i`` (an acceleration, the unit of ``dx_i/dt``) is applied
  as a generalized force on the velocity state's degree of freedom, ``Delta_i / scale_i``
  times the diagonal of the joint-space inertia MuJoCo computed at the last step (exact
  for the shipped models, whose inertia does not depend on the configuration). A
  position state's ``delta`` must be 0: no force moves a position directly.
* **Mismatch**: ``mass_scale`` multiplies every body's mass and inertia (the sweep's
  ``sweep.mass_scale`` draws it); the constants of ``plant.delta`` follow
  ``sweep.constants`` as for the model engine.

The same object is the truth of the offline simulator and of the plant node, so the two
agree to the bit (MuJoCo's stepping is deterministic for a given model and input).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from .config import Config
from .errors import ConfigError
from .interfaces import JointMap
from .model import State

#: the largest MJCF file read (models with meshes keep those in other files)
MAX_MJCF_BYTES = 16 * 2**20
_ONE_DOF = {"hinge", "slide"}


def _mujoco() -> Any:
    try:
        import mujoco
    except ImportError as exc:  # pinned in requirements/python.txt; missing means a broken install
        raise ConfigError(f"plant.engine = 'mujoco' needs the mujoco package, which does not import here: {exc}; "
                          "rerun bin/bootstrap") from None
    return mujoco


def resolve_mjcf(cfg: Config, base_dir: Path | None = None) -> Path:
    """``plant.mjcf`` as a path: absolute, or relative to ``base_dir`` (default: the params file's folder)."""
    raw = cfg.plant.mjcf
    path = Path(raw)
    if not path.is_absolute():
        if base_dir is None:
            src = Path(cfg.source)
            if not src.is_file():
                raise ConfigError(f"plant.mjcf = {raw!r} is relative and {cfg.source} is no params file to resolve "
                                  "it against; give an absolute path")
            base_dir = src.parent
        path = base_dir / path
    if not path.is_file():
        raise ConfigError(f"plant.mjcf = {raw!r}: {path} is not a file")
    size = path.stat().st_size
    if size > MAX_MJCF_BYTES:
        raise ConfigError(f"plant.mjcf = {raw!r}: {size} bytes, more than the {MAX_MJCF_BYTES} read")
    return path.resolve()


def load_model(path: Path) -> Any:
    """The compiled MJCF model (ConfigError naming the file and MuJoCo's reason)."""
    mujoco = _mujoco()
    try:
        return mujoco.MjModel.from_xml_path(str(path))
    except (ValueError, OSError) as exc:
        first = str(exc).strip().splitlines()[:3]
        raise ConfigError(f"plant.mjcf: {path} is not a valid MJCF model: {' '.join(first)[:400]}") from None


def _names(model: Any, kind: Any, count: int) -> list[str]:
    mujoco = _mujoco()
    return [mujoco.mj_id2name(model, kind, i) or f"#{i}" for i in range(count)]


def _is_zero(expr: str) -> bool:
    try:
        return float(expr) == 0.0
    except ValueError:
        return False


class MujocoPlant:
    """A :class:`~.plant.TruePlant` stepped by MuJoCo (see the module docstring)."""

    def __init__(self, cfg: Config, runtime: Any, path: Path, mass_scale: float = 1.0) -> None:
        mujoco = _mujoco()
        self._mj = mujoco
        self.runtime = runtime  # for plant.delta with the truth's constants
        self.n = cfg.n
        self.path = path
        model = load_model(path)
        if mass_scale != 1.0:
            model.body_mass[1:] *= mass_scale
            model.body_inertia[1:] *= mass_scale
        self.model = model
        self.data = mujoco.MjData(model)
        self.map = JointMap.from_config(cfg)
        ts = float(model.opt.timestep)
        ratio = cfg.dt_s / ts
        self.substeps = round(ratio)
        if self.substeps < 1 or abs(ratio - self.substeps) > 1e-9 * ratio:
            raise ConfigError(f"plant.mjcf: the model's timestep {ts:g} s does not divide dt_s = {cfg.dt_s:g} s "
                              f"({ratio:.6g} steps per period); set <option timestep=...> to dt_s / N")
        self.timestep_s = ts
        joint_names = _names(model, mujoco.mjtObj.mjOBJ_JOINT, model.njnt)
        types = {int(mujoco.mjtJoint.mjJNT_HINGE): "hinge", int(mujoco.mjtJoint.mjJNT_SLIDE): "slide",
                 int(mujoco.mjtJoint.mjJNT_BALL): "ball", int(mujoco.mjtJoint.mjJNT_FREE): "free"}
        self.addr: list[tuple[bool, int]] = []  # (is position, qpos or qvel address)
        self.force_dofs: list[tuple[int, int]] = []  # (state index, dof) of velocity states
        for i, (joint, fname) in enumerate(zip(self.map.joints, self.map.fields, strict=True)):
            jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, joint)
            if jid < 0:
                raise ConfigError(f"interface.joints[{i}] = {joint!r} is not a joint of {path.name} (its joints: "
                                  f"{', '.join(joint_names) or 'none'})")
            jtype = types.get(int(model.jnt_type[jid]), "?")
            if jtype not in _ONE_DOF:
                raise ConfigError(f"interface.joints[{i}] = {joint!r} is a {jtype} joint; a state is one coordinate "
                                  "of a hinge or slide joint")
            if fname == "position":
                self.addr.append((True, int(model.jnt_qposadr[jid])))
                if not _is_zero(cfg.plant.delta[i]):
                    raise ConfigError(f"plant.delta[{i}] = {cfg.plant.delta[i]!r}: with plant.engine mujoco a "
                                      f"disturbance is a generalized force, so it acts on velocity states; x{i + 1} "
                                      f"is the position of {joint!r} (valid: '0')")
            else:
                dof = int(model.jnt_dofadr[jid])
                self.addr.append((False, dof))
                self.force_dofs.append((i, dof))
        self.actuator = self._actuator(cfg, path)
        self.scale = self.map.scale
        self.madr = [int(model.dof_Madr[d]) for _, d in self.force_dofs]
        self.reset(cfg.plant.x0)

    def _actuator(self, cfg: Config, path: Path) -> int:
        mujoco, model = self._mj, self.model
        names = _names(model, mujoco.mjtObj.mjOBJ_ACTUATOR, model.nu)
        if cfg.plant.actuator:
            aid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, cfg.plant.actuator)
            if aid < 0:
                raise ConfigError(f"plant.actuator = {cfg.plant.actuator!r} is not an actuator of {path.name} (its "
                                  f"actuators: {', '.join(names) or 'none'})")
        elif model.nu == 1:
            aid = 0
        else:
            raise ConfigError(f"{path.name} has {model.nu} actuators ({', '.join(names) or 'none'}); name the one u "
                              "drives in plant.actuator")
        limited = bool(model.actuator_ctrllimited[aid])
        lo, hi = (float(v) for v in model.actuator_ctrlrange[aid])
        u_max = cfg.plant.u_max
        if u_max is None:
            if limited:
                raise ConfigError(f"actuator {names[aid]!r} of {path.name} limits its control to [{lo:g}, {hi:g}] but "
                                  f"plant.u_max is unset; set plant.u_max = {max(-lo, hi):g} (the limit is declared "
                                  "once, in the YAML, and checked against the model)")
        elif not (limited and math.isclose(hi, u_max, rel_tol=1e-12) and math.isclose(-lo, u_max, rel_tol=1e-12)):
            shown = f"[{lo:g}, {hi:g}]" if limited else "unlimited"
            raise ConfigError(f"actuator {names[aid]!r} of {path.name}: ctrlrange {shown} is not +-plant.u_max = "
                              f"+-{u_max:g}; give it ctrlrange=\"{-u_max:g} {u_max:g}\" ctrllimited=\"true\"")
        return int(aid)

    # -- TruePlant ---------------------------------------------------------------------
    def reset(self, x0: State) -> None:
        mj, d = self._mj, self.data
        mj.mj_resetData(self.model, d)
        for (is_pos, adr), v, s in zip(self.addr, x0, self.scale, strict=True):
            (d.qpos if is_pos else d.qvel)[adr] = v / s
        mj.mj_forward(self.model, d)

    def state(self) -> State:
        qpos, qvel = self.data.qpos, self.data.qvel
        return tuple(s * float(qpos[a] if p else qvel[a]) for (p, a), s in zip(self.addr, self.scale, strict=True))

    def step(self, t_s: float, u: float, dt_s: float) -> None:
        mj, model, d = self._mj, self.model, self.data
        d.ctrl[self.actuator] = u
        frc = d.qfrc_applied
        for s in range(self.substeps):
            if self.force_dofs:
                delta = self.runtime.delta(t_s + s * self.timestep_s, self.state())
                for (i, dof), madr in zip(self.force_dofs, self.madr, strict=True):
                    frc[dof] = delta[i] / self.scale[i] * float(d.M[madr])
            mj.mj_step(model, d)

    def disturbance(self, t_s: float) -> State:
        """The injected Delta at the current state (the model mismatch comes on top, unknown)."""
        return tuple(float(v) for v in self.runtime.delta(t_s, self.state()))

    # -- for a JointState ----------------------------------------------------------------
    def joint_names(self) -> list[str]:
        """The model's hinge and slide joints, the ones a JointState reports."""
        mj, model = self._mj, self.model
        keep = (int(mj.mjtJoint.mjJNT_HINGE), int(mj.mjtJoint.mjJNT_SLIDE))
        return [mj.mj_id2name(model, mj.mjtObj.mjOBJ_JOINT, j) or f"joint{j}" for j in range(model.njnt)
                if int(model.jnt_type[j]) in keep]

    def joint_arrays(self) -> tuple[list[float], list[float], list[float]]:
        """Position, velocity and actuator effort of every hinge and slide joint (the JointState arrays)."""
        mj, model, d = self._mj, self.model, self.data
        keep = (int(mj.mjtJoint.mjJNT_HINGE), int(mj.mjtJoint.mjJNT_SLIDE))
        pos, vel, eff = [], [], []
        for j in range(model.njnt):
            if int(model.jnt_type[j]) in keep:
                pos.append(float(d.qpos[model.jnt_qposadr[j]]))
                dof = model.jnt_dofadr[j]
                vel.append(float(d.qvel[dof]))
                eff.append(float(d.qfrc_actuator[dof]))
        return pos, vel, eff

    def mass(self) -> float:
        """Total mass of the model's bodies (what ``mass_scale`` scales)."""
        return float(np.sum(self.model.body_mass))

"""What a run sets on top of the params file: the same for ``sccdc run`` and for the launch file.

``sccdc run`` passes these as ``-p NAME:=VALUE`` to each process; ``sccdc.launch.py``
passes the same dictionaries as node parameters. The recorder then stops by itself once
``bag.expect_samples`` samples and their answers are recorded (or at a failure or an
honoured stop), writes ``run.json`` and ``recording.json``, and exits; the launch file
shuts the launch down when it does, as ``sccdc run`` stops its processes.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from .core import config as cfgmod
from .core.errors import ConfigError


def stack_overrides(config: str | Path, law: str | None, bag: str | Path, *, duration_s: float | None = None,
                    storage: str = "mcap", supervisor: bool = False,
                    sets: tuple[str, ...] = ()) -> tuple[dict[str, Any], dict[str, Any]]:
    """``(every node's, the recorder's)`` parameter overrides of one run, typed (ConfigError if invalid)."""
    cfg = cfgmod.load(config, [*sets, *([f"duration_s={duration_s!r}"] if duration_s is not None else [])])
    name = law or cfg.controller.law
    if name not in cfgmod.LAWS:
        raise ConfigError(f"controller {name!r}: expected one of {', '.join(cfgmod.LAWS)}")
    common: dict[str, Any] = {"controller.law": name, "duration_s": cfg.duration_s, "lockstep.recorder": True,
                              "supervisor.enabled": supervisor}
    recorder = dict(common, **{"bag.path": str(bag), "bag.expect_samples": cfg.steps + 1, "bag.storage": storage})
    return common, recorder


def stack_processes(config: str | Path) -> list[tuple[list[str], str, str, tuple[str, ...]]]:
    """The processes ``sccdc run`` starts by default for ``config``: (nodes, package, executable, arguments).

    The layout is :func:`.runner.chosen_compose` of the config's timing mode, as
    :func:`.runner.process_groups` groups it, each process as :func:`.runner.group_executable`
    starts it. The launch file starts these, so a launch and ``sccdc run`` run the same processes.
    """
    from . import runner  # runner imports this module

    mode = cfgmod.load(config).timing.mode
    return [(group, *runner.group_executable(group))
            for group in runner.process_groups(False, runner.chosen_compose(None, mode))]

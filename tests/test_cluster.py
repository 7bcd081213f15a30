"""Sweeps and tuning on a real Dask cluster (a scheduler and two workers on loopback, started here)."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from sccdc_controller import cli
from sccdc_controller.cluster import LocalEngine, guarded_call

from conftest import EXAMPLES

distributed = pytest.importorskip("distributed")
DASK = Path(sys.executable).with_name("dask")
CONFIG = str(EXAMPLES / "example2.yaml")
SHORT = ["--set", "sweep.duration_s=0.5"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Cluster:
    """``dask scheduler`` and ``dask worker`` processes on 127.0.0.1."""

    def __init__(self, tmp: Path, workers: int = 2) -> None:
        self.port = _free_port()
        self.address = f"tcp://127.0.0.1:{self.port}"
        self.tmp = tmp
        self.scheduler = self._start("scheduler", [str(DASK), "scheduler", "--host", "127.0.0.1", "--port",
                                                   str(self.port), "--no-dashboard"])
        self.workers = [self._start(f"worker{i}", [str(DASK), "worker", self.address, "--nthreads", "1",
                                                   "--nworkers", "1", "--no-dashboard", "--no-nanny",
                                                   "--local-directory", str(tmp / f"w{i}")])
                        for i in range(workers)]
        self.wait_for_workers(workers)

    def _start(self, name: str, argv: list[str]) -> subprocess.Popen[bytes]:
        log = (self.tmp / f"{name}.log").open("wb")
        return subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, start_new_session=True,
                                env=dict(os.environ, PYTHONSAFEPATH="1"))

    def wait_for_workers(self, n: int, timeout_s: float = 60.0) -> None:
        client = distributed.Client(self.address, timeout=30)
        try:
            client.wait_for_workers(n, timeout=timeout_s)
        finally:
            client.close()

    def kill(self, proc: subprocess.Popen[bytes]) -> None:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()

    def close(self) -> None:
        for p in [*self.workers, self.scheduler]:
            self.kill(p)


@pytest.fixture
def cluster(tmp_path: Path) -> Iterator[Cluster]:
    c = Cluster(tmp_path)
    try:
        yield c
    finally:
        c.close()


def _rows(out: Path) -> list[dict[str, Any]]:
    return sorted((json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines()),
                  key=lambda r: r["seed"])


def _summary(out: Path) -> dict[str, Any]:
    doc: dict[str, Any] = json.loads((out / "sweep.json").read_text())
    return {k: v for k, v in doc.items() if k not in ("engine", "wall_s")}


def test_a_cluster_sweep_equals_the_local_one_run_for_run(cluster: Cluster, tmp_path: Path) -> None:
    args = ["sweep", CONFIG, "--runs", "20", "--seed", "7", *SHORT]
    assert cli.main([*args, "--workers", "1", "--out", str(tmp_path / "local")]) == 0
    assert cli.main([*args, "--scheduler", cluster.address, "--out", str(tmp_path / "dask")]) == 0
    assert _rows(tmp_path / "dask") == _rows(tmp_path / "local")
    assert _summary(tmp_path / "dask") == _summary(tmp_path / "local")
    assert json.loads((tmp_path / "dask" / "sweep.json").read_text())["engine"].startswith("Dask")


def test_a_worker_killed_mid_sweep_loses_nothing_and_doubles_nothing(cluster: Cluster, tmp_path: Path) -> None:
    out = tmp_path / "dask"
    runs = 60
    proc = subprocess.Popen([sys.executable, "-m", "sccdc_controller.cli", "sweep", CONFIG, "--runs", str(runs),
                             *SHORT, "--scheduler", cluster.address, "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    end = time.monotonic() + 120
    while not ((out / "runs.jsonl").exists() and len((out / "runs.jsonl").read_text().splitlines()) >= 10):
        assert time.monotonic() < end and proc.poll() is None, proc.communicate()[0][-3000:]
        time.sleep(0.1)
    cluster.kill(cluster.workers[0])  # SIGKILL, mid-run: its tasks must go elsewhere
    text = proc.communicate(timeout=300)[0]
    assert proc.returncode == 0, text[-3000:]
    seeds = [r["seed"] for r in _rows(out)]
    assert seeds == list(range(1, runs + 1))  # every run once: none lost, none doubled
    # and they are the runs a local sweep gives
    assert cli.main(["sweep", CONFIG, "--runs", str(runs), *SHORT, "--workers", "1", "--out", str(tmp_path / "l")]) == 0
    assert _rows(out) == _rows(tmp_path / "l")


def test_a_scheduler_that_goes_away_ends_the_sweep_clearly_and_keeps_what_was_written(
        cluster: Cluster, tmp_path: Path) -> None:
    out = tmp_path / "dask"
    proc = subprocess.Popen([sys.executable, "-m", "sccdc_controller.cli", "sweep", CONFIG, "--runs", "400",
                             *SHORT, "--scheduler", cluster.address, "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    end = time.monotonic() + 120
    while not ((out / "runs.jsonl").exists() and len((out / "runs.jsonl").read_text().splitlines()) >= 5):
        assert time.monotonic() < end and proc.poll() is None, proc.communicate()[0][-3000:]
        time.sleep(0.1)
    cluster.kill(cluster.scheduler)
    text = proc.communicate(timeout=180)[0]
    assert proc.returncode == 1, text[-3000:]
    assert "went away" in text and "--resume" in text and "Traceback" not in text
    kept = _rows(out)
    assert len(kept) >= 5 and len({r["seed"] for r in kept}) == len(kept)


def test_a_tune_on_the_cluster_continues_a_study_started_locally(cluster: Cluster, tmp_path: Path) -> None:
    import optuna

    out = tmp_path / "tune"
    base = ["tune", CONFIG, "--trials", "3", "--seed", "2", "--set", "duration_s=0.5", "--out", str(out)]
    cli.main([*base, "--workers", "1"])
    cli.main([*base, "--resume", "--scheduler", cluster.address])
    study = optuna.load_study(study_name="sccdc-tune", storage=f"sqlite:///{out / 'study.db'}")
    assert len(study.trials) == 6
    assert json.loads((out / "summary.json").read_text())["engine"].startswith("Dask")


def test_a_run_that_raises_is_a_row_with_its_seed_and_rerun_command_and_the_sweep_goes_on(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from sccdc_controller import sweep as sweep_mod

    real = sweep_mod.run_draw

    def flaky(task: Any, seed: int) -> dict[str, Any]:
        if seed == 3:
            raise RuntimeError("a bug in run 3")
        return real(task, seed)

    monkeypatch.setattr(sweep_mod, "run_draw", flaky)
    doc = sweep_mod.sweep(CONFIG, ["sweep.duration_s=0.2"], "sccdc", 5, 1, 1, tmp_path, engine=LocalEngine(1))
    rows = _rows(tmp_path)
    assert [r["seed"] for r in rows] == [1, 2, 3, 4, 5]
    bad = next(r for r in rows if r["seed"] == 3)
    assert "a bug in run 3" in bad["error"] and bad["rerun"].endswith("--runs 1 --seed 3")
    assert doc["errors"] == 1 and doc["ran"] == 4
    assert guarded_call(lambda: 1 / 0)["internal_error"].startswith("ZeroDivisionError")


def test_no_scheduler_at_the_address_is_invalid_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    port = _free_port()
    rc = cli.main(["sweep", CONFIG, "--runs", "2", "--scheduler", f"tcp://127.0.0.1:{port}", "--out",
                   str(tmp_path / "o")])
    assert rc == 2 and "no Dask scheduler answers" in capsys.readouterr().err
    rc = cli.main(["sweep", CONFIG, "--runs", "2", "--scheduler", "udp:/x", "--out", str(tmp_path / "p")])
    assert rc == 2


def test_a_local_cluster_runs_the_same_sweep(tmp_path: Path) -> None:
    args = ["sweep", CONFIG, "--runs", "6", *SHORT]
    assert cli.main([*args, "--scheduler", "local", "--out", str(tmp_path / "lc")]) == 0
    assert cli.main([*args, "--workers", "1", "--out", str(tmp_path / "one")]) == 0
    assert _rows(tmp_path / "lc") == _rows(tmp_path / "one")


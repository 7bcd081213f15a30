"""Engines that run a study's tasks: local processes, or a Dask cluster (``--scheduler``).

Both offer the two interfaces the studies use: ``run(fn, task, items)`` yields
``fn(task, item)`` for every item as it completes, a bounded number in flight (the sweep);
``submit(fn, *args)`` and ``wait_any(futures)`` (the tuner's ask/tell loop). A task is a
pure function of its arguments, so results do not depend on the engine. A task that
raises becomes a row with its error (the caller names the seed and the command that reruns
it) and the study goes on.

Dask (``distributed``): ``--scheduler tcp://HOST:PORT`` uses a running scheduler;
``--scheduler local`` starts a ``LocalCluster`` of one single-threaded worker process per
CPU. Workers need this project's environment (``bin/env.sh``): they import
``sccdc_controller`` to run a task and derive each law once (a per-process cache keyed by
the task). A worker that dies loses nothing: the scheduler reruns its tasks elsewhere and
each result arrives once. A scheduler that goes away ends the study with
:class:`~.core.errors.RunError`; what was written stays, and ``--resume`` continues.
"""

from __future__ import annotations

import contextlib
import os
import traceback
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import Any

from .app import worker_init
from .core.errors import InputError, RunError

#: runs in flight per worker: enough to keep each busy, few enough to bound the client's memory
IN_FLIGHT_PER_WORKER = 4


def guarded_call(fn: Callable[..., Any], *args: Any) -> Any:
    """``fn(*args)``, or ``{"internal_error": ...}`` when it raises (the study goes on)."""
    try:
        return fn(*args)
    except Exception as exc:
        tb = traceback.format_exc(limit=6)
        return {"internal_error": f"{type(exc).__name__}: {exc}"[:500], "traceback": tb[-3000:]}


def _batch(fn: Callable[..., Any], task: Any, items: list[Any]) -> list[Any]:
    return [guarded_call(fn, task, item) for item in items]


class LocalEngine:
    """``workers`` processes of this machine (this process alone for one worker)."""

    def __init__(self, workers: int) -> None:
        self.workers = workers
        self.name = f"{workers} local process{'es' if workers > 1 else ''}"
        self.pool = ProcessPoolExecutor(max_workers=workers, initializer=worker_init) if workers > 1 else None

    def submit(self, fn: Callable[..., Any], *args: Any) -> Future[Any]:
        if self.pool is not None:
            return self.pool.submit(guarded_call, fn, *args)
        fut: Future[Any] = Future()
        fut.set_result(guarded_call(fn, *args))
        return fut

    def wait_any(self, futures: set[Any]) -> set[Any]:
        done, _ = wait(futures, return_when=FIRST_COMPLETED)
        return set(done)

    def result(self, fut: Future[Any]) -> Any:
        return fut.result()

    def run(self, fn: Callable[..., Any], task: Any, items: Iterable[Any]) -> Iterator[tuple[Any, Any]]:
        """``(item, fn(task, item))`` for every item, as each completes."""
        if self.pool is None:
            for item in items:
                yield item, guarded_call(fn, task, item)
            return
        yield from _stream(self, fn, task, items, self.workers * IN_FLIGHT_PER_WORKER, 1)

    def close(self) -> None:
        if self.pool is not None:
            self.pool.shutdown(cancel_futures=True)


def _stream(engine: Any, fn: Callable[..., Any], task: Any, items: Iterable[Any], limit: int,
            batch: int) -> Iterator[tuple[Any, Any]]:
    """``(item, result)`` as they complete, at most ``limit`` tasks of ``batch`` items in flight."""
    it = iter(items)
    flight: dict[Any, list[Any]] = {}

    def fill() -> None:
        while len(flight) < limit:
            chunk = [x for _, x in zip(range(batch), it, strict=False)]
            if not chunk:
                return
            fut = engine.submit(_batch, fn, task, chunk) if batch > 1 else engine.submit(fn, task, chunk[0])
            flight[fut] = chunk

    fill()
    while flight:
        for fut in engine.wait_any(set(flight)):
            chunk = flight.pop(fut)
            out = engine.result(fut)
            if batch > 1 and isinstance(out, list):
                yield from zip(chunk, out, strict=True)
            elif batch > 1:  # the whole batch failed (its worker gave up): each item says so
                yield from ((x, out) for x in chunk)
            else:
                yield chunk[0], out
        fill()


class DaskEngine:
    """A Dask cluster: a running scheduler's address, or ``local`` for a LocalCluster here."""

    def __init__(self, address: str, connect_timeout_s: float = 10.0, lost_after_s: float = 20.0,
                 local_workers: int | None = None) -> None:
        try:
            import logging

            from distributed import Client, LocalCluster

            # distributed logs its reconnect attempts with tracebacks; the command says what happened.
            # Its config gives child loggers (distributed.client) their own level, so set each one.
            for name in [*logging.root.manager.loggerDict, "distributed", "tornado"]:
                if name.split(".")[0] in ("distributed", "tornado"):
                    logging.getLogger(name).setLevel(logging.CRITICAL)
        except ImportError as exc:
            raise InputError(f"--scheduler needs the distributed package, which does not import: {exc}") from None
        self.address = address
        self.lost_after_s = lost_after_s
        self.cluster: Any = None
        if address == "local":
            n = local_workers or max(1, len(os.sched_getaffinity(0)))
            self.cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None)
            self.client = Client(self.cluster)
        elif address.startswith(("tcp://", "tls://", "inproc://", "ucx://")):
            try:
                self.client = Client(address, timeout=connect_timeout_s)
            except (OSError, TimeoutError) as exc:
                raise InputError(f"--scheduler {address}: no Dask scheduler answers there ({type(exc).__name__}: "
                                 f"{exc}); start one (dask scheduler) or use --scheduler local") from None
        else:
            raise InputError(f"--scheduler {address!r}: expected tcp://HOST:PORT (a running Dask scheduler) or local")
        self.workers = max(1, len(self.client.scheduler_info().get("workers", {})))
        self.name = f"Dask {'LocalCluster' if self.cluster is not None else address} ({self.workers} workers)"

    def submit(self, fn: Callable[..., Any], *args: Any) -> Any:
        # pure=False: a rerun of the same seed is a new task (a retried study must not reuse keys)
        return self.client.submit(guarded_call, fn, *args, pure=False)

    def wait_any(self, futures: set[Any]) -> set[Any]:
        """The futures done, waiting for at least one; RunError once the scheduler stays away."""
        import time

        from distributed import wait as dwait

        away_since: float | None = None
        while True:
            try:
                done = dwait(list(futures), timeout=2.0, return_when="FIRST_COMPLETED").done
            except TimeoutError:
                done = set()
            except Exception as exc:  # CommClosedError, FuturesCancelledError: the scheduler is gone
                raise self._lost(exc) from None
            if done:
                return set(done)
            if self.client.status != "running":
                away_since = away_since or time.monotonic()
                if time.monotonic() - away_since > self.lost_after_s:
                    raise self._lost(ConnectionError(f"client {self.client.status} for {self.lost_after_s:g} s"))
            else:
                away_since = None

    def result(self, fut: Any) -> Any:
        try:
            return fut.result()
        except OSError as exc:
            raise self._lost(exc) from None
        except Exception as exc:
            if self.client.status != "running" or type(exc).__name__ in ("CancelledError", "FuturesCancelledError"):
                raise self._lost(exc) from None
            # a task the cluster gave up on (KilledWorker once its retries are spent)
            return {"internal_error": f"{type(exc).__name__}: {exc}"[:500]}

    def _lost(self, exc: BaseException) -> RunError:
        first = (str(exc).strip().splitlines() or [""])[0][:200]
        return RunError(f"the Dask scheduler at {self.address} went away ({type(exc).__name__}: {first}); what "
                        "was written so far is kept: rerun with --resume to continue")

    def run(self, fn: Callable[..., Any], task: Any, items: Iterable[Any], batch: int = 1
            ) -> Iterator[tuple[Any, Any]]:
        """``(item, fn(task, item))`` as each completes; ``batch`` items per Dask task (short runs)."""
        yield from _stream(self, fn, task, items, self.workers * IN_FLIGHT_PER_WORKER, batch)

    def close(self) -> None:
        # closing a client whose scheduler went away: nothing is left to close
        with contextlib.suppress(Exception):
            self.client.close(timeout=5)
        if self.cluster is not None:
            self.cluster.close(timeout=10)


def engine(scheduler: str | None, workers: int) -> LocalEngine | DaskEngine:
    """The engine of ``--scheduler`` (or ``workers`` local processes without it)."""
    return DaskEngine(scheduler) if scheduler else LocalEngine(workers)

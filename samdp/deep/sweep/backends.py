"""Where trials run: in-process, a local process pool, or Ray.

Every backend runs the same pure function, :func:`samdp.deep.sweep.trials.execute_trial`, on the
same payloads, with one torch/BLAS thread per worker, so results do not depend on the backend
(tested: a local and a Ray sweep of the same spec give bit-identical results).

- ``inline`` (``--workers 0``): in the driver process, one trial at a time (debugging).
- ``local`` (default): :class:`concurrent.futures.ProcessPoolExecutor` with the ``spawn`` start
  method (no fork of a process that holds torch/MuJoCo state). A worker that dies (killed,
  out of memory) breaks the pool; its trials and those not started are reported as failed and a
  re-run of the sweep picks them up. Workers die with their driver (each watches its parent
  pid, every 0.2 s): a killed driver leaves no orphan running or taking trials; and every
  trial holds a lock while it runs (:func:`samdp.deep.sweep.trials.trial_lock`), so a re-run
  never runs a trial beside another process.
- ``ray``: Ray core tasks, ``num_cpus=1`` each, on ``ray.init(address=...)`` (an existing
  cluster; the output directory must then be on a file system every node sees) or on a local Ray
  started with ``num_cpus=workers``. Ray is the optional ``[ray]`` extra, imported only here.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Any

from samdp.deep.sweep.trials import THREAD_ENV, execute_trial, limit_threads

__all__ = ["Backend", "InlineBackend", "LocalBackend", "RayBackend", "make_backend", "BACKENDS"]

BACKENDS = ("local", "ray")


class Backend:
    """Runs payloads and yields their records as they complete (in completion order)."""

    name = "backend"
    workers = 1

    def run(self, payloads: Iterable[dict[str, Any]]) -> Iterator[dict[str, Any]]:
        raise NotImplementedError

    def close(self, wait: bool = True) -> None:
        """Release workers (a no-op where there are none); ``wait=False`` stops the running
        trials instead of waiting for them (an interrupted sweep: a stopped trial runs again,
        a training from its last checkpoint)."""


class InlineBackend(Backend):
    """Runs trials one by one in this process."""

    name = "inline"

    def run(self, payloads: Iterable[dict[str, Any]]) -> Iterator[dict[str, Any]]:
        for p in payloads:
            yield execute_trial(p)


#: seconds between a pool worker's checks that its driver is alive
WATCH_S = 0.2


def _die_with(parent_pid: int) -> None:
    """In a pool worker: a daemon thread that SIGKILLs this process as soon as its parent (the
    sweep driver) is gone (the worker is re-parented), so that no orphan takes queued trials
    or runs one beside a re-run of the sweep."""

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(WATCH_S)
        os.kill(os.getpid(), signal.SIGKILL)

    threading.Thread(target=watch, name="samdp-die-with-driver", daemon=True).start()


def _init_worker(parent_pid: int) -> None:
    limit_threads()
    _die_with(parent_pid)


class LocalBackend(Backend):
    """A pool of ``workers`` spawned processes, one thread each.

    Parameters
    ----------
    workers : int
        Number of worker processes (>= 1).
    """

    name = "local"

    def __init__(self, workers: int) -> None:
        if workers < 1:
            raise ValueError(f"workers must be >= 1 for the local pool, got {workers}")
        self.workers = workers
        self._pool: ProcessPoolExecutor | None = None

    def _ensure(self) -> ProcessPoolExecutor:
        if self._pool is None:
            # children inherit the environment at spawn: BLAS pools sized before any import
            os.environ.update(THREAD_ENV)
            self._pool = ProcessPoolExecutor(self.workers,
                                             mp_context=multiprocessing.get_context("spawn"),
                                             initializer=_init_worker,
                                             initargs=(os.getpid(),))
        return self._pool

    def run(self, payloads: Iterable[dict[str, Any]]) -> Iterator[dict[str, Any]]:
        pool = self._ensure()
        futs = {pool.submit(execute_trial, p): p for p in payloads}
        pending = set(futs)
        while pending:
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            for f in finished:
                try:
                    yield f.result()
                except Exception as e:  # noqa: BLE001 - BrokenProcessPool, pickling errors
                    yield {"id": futs[f]["id"], "status": "error",
                           "error": f"worker failed: {type(e).__name__}: {e}"}
        if self._pool is not None and getattr(self._pool, "_broken", False):
            self.close()  # a broken pool cannot take the next stage; start a fresh one

    def close(self, wait: bool = True) -> None:
        if self._pool is not None:
            pool, self._pool = self._pool, None
            procs = list((getattr(pool, "_processes", None) or {}).values())
            pool.shutdown(wait=wait, cancel_futures=True)
            if not wait:
                for proc in procs:  # the running trials: killed, as a crash would
                    proc.kill()
                for proc in procs:
                    proc.join()


def _import_ray() -> Any:
    try:
        import ray
    except ImportError:
        raise ImportError("the Ray backend needs Ray: pip install 'samdp[ray]' (or "
                          "pip install 'ray[default]'); or use --backend local") from None
    return ray


def _ray_execute(payload: dict[str, Any]) -> dict[str, Any]:
    limit_threads()
    return execute_trial(payload)


class RayBackend(Backend):
    """Ray core tasks with ``num_cpus=1``.

    Parameters
    ----------
    address : str or None
        ``ray.init(address=...)``: ``"auto"`` or ``"ray://host:10001"`` for an existing cluster;
        None starts a local Ray with ``num_cpus=workers``.
    workers : int
        CPUs of the local Ray (ignored with ``address``; the cluster's CPUs bound concurrency).
    """

    name = "ray"

    def __init__(self, address: str | None, workers: int) -> None:
        self.ray = _import_ray()
        self.address = address
        self.workers = max(1, workers)
        self._started = False
        self._remote = None

    def _ensure(self) -> Any:
        ray = self.ray
        if not ray.is_initialized():
            kw: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False,
                                  "runtime_env": {"env_vars": dict(THREAD_ENV)}}
            if self.address:
                ray.init(address=self.address, **kw)
            else:
                ray.init(num_cpus=self.workers, **kw)
            self._started = True
        if self._remote is None:
            self._remote = ray.remote(num_cpus=1, max_retries=0)(_ray_execute)
        return self._remote

    def run(self, payloads: Iterable[dict[str, Any]]) -> Iterator[dict[str, Any]]:
        remote = self._ensure()
        ray = self.ray
        refs = {remote.remote(p): p for p in payloads}
        pending = list(refs)
        while pending:
            finished, pending = ray.wait(pending, num_returns=1)
            for r in finished:
                try:
                    yield ray.get(r)
                except Exception as e:  # noqa: BLE001 - a worker died, a task was cancelled
                    yield {"id": refs[r]["id"], "status": "error",
                           "error": f"ray task failed: {type(e).__name__}: {e}"}

    def close(self, wait: bool = True) -> None:
        if self._started and self.ray.is_initialized():
            self.ray.shutdown()
        self._started = False
        self._remote = None


def make_backend(name: str, workers: int, address: str | None = None) -> Backend:
    """``local`` (``workers == 0``: inline) or ``ray``; ``ValueError`` for another name."""
    if name == "local":
        return InlineBackend() if workers == 0 else LocalBackend(workers)
    if name == "ray":
        return RayBackend(address, workers)
    raise ValueError(f"unknown backend {name!r}; choose one of {', '.join(BACKENDS)}")

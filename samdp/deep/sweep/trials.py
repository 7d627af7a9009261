"""The trial function: one pure function of a trial's spec, run by every sweep backend.

:func:`execute_trial` runs one trial in its own directory ``OUT/trials/<id>/``::

    spec.json       the resolved parameters (written by the driver before submission)
    attempts.jsonl  one "start" and (if it got there) one "end" line per execution attempt
    log.txt         the trial's stdout/stderr (line-buffered: ``tail -f`` shows a long trial's progress)
    ...             its outputs (a training run in run/, an attack's result files)
    error.json      the traceback of a failed attempt (removed by the next attempt)
    done.json       the result, written atomically (temporary file + os.replace) as the LAST step,
                    with the attempt number and a digest of the library code that ran it

A directory with ``done.json`` is finished and is never executed again; any other directory is
cleared (except spec.json and attempts.jsonl) and run from scratch, so a trial killed half-way
leaves no partial state behind and its result does not depend on where it was killed. Local
processes and Ray workers run this same function, so both give identical results.

What a trial computes is its kind's business (:mod:`samdp.deep.sweep.kinds`; the package's
``deep`` kind trains and attacks with the library, :mod:`samdp.deep.sweep.deep_trials`).
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import json
import os
import platform
import shutil
import sys
import time
import traceback
from pathlib import Path
from typing import Any

import numpy as np

from .kinds import load_kind

__all__ = ["execute_trial", "read_done", "write_json_atomic", "attempts", "THREAD_ENV",
           "limit_threads"]

#: Environment variables that pin BLAS/OpenMP pools to one thread per worker.
THREAD_ENV = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
              "NUMEXPR_NUM_THREADS": "1", "VECLIB_MAXIMUM_THREADS": "1"}
KEEP = ("spec.json", "attempts.jsonl")


@functools.lru_cache(maxsize=1)
def code_digest() -> str:
    """SHA-256 (12 hex) of the ``samdp`` package's Python sources, recorded in every done.json:
    trial ids hash parameters, not code, so this is how a summary notices mixed code versions."""
    root = Path(__file__).resolve().parents[2]
    h = hashlib.sha256()
    for p in sorted(root.rglob("*.py")):
        h.update(str(p.relative_to(root)).encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:12]


def limit_threads() -> None:
    """One thread per worker: set the BLAS/OpenMP variables; torch too if it is loaded."""
    for k, v in THREAD_ENV.items():
        os.environ[k] = v
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)


def write_json_atomic(path: Path, obj: Any, fsync: bool = False) -> None:
    """Write JSON to ``path`` via a temporary file in the same directory and ``os.replace``.

    A reader (or a killed writer) never sees a partial file; ``fsync`` also survives a power
    loss (used for ``done.json``).
    """
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "w") as f:
        json.dump(obj, f, indent=1, sort_keys=True)
        f.write("\n")
        if fsync:
            f.flush()
            os.fsync(f.fileno())
    os.replace(tmp, path)


def read_done(trial_dir: Path) -> dict[str, Any] | None:
    """The ``done.json`` record of a finished trial, or None."""
    p = Path(trial_dir) / "done.json"
    if not p.exists():
        return None
    return json.loads(p.read_text())


def attempts(trial_dir: Path) -> list[dict[str, Any]]:
    """The attempt log of a trial (list of ``{"event": "start"|"end", ...}``)."""
    p = Path(trial_dir) / "attempts.jsonl"
    if not p.exists():
        return []
    return [json.loads(line) for line in p.read_text().splitlines() if line.strip()]


def _log_attempt(trial_dir: Path, event: dict[str, Any]) -> None:
    line = json.dumps({**event, "pid": os.getpid(), "host": platform.node(),
                       "time": time.time()}) + "\n"
    fd = os.open(trial_dir / "attempts.jsonl", os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        os.write(fd, line.encode())  # one small O_APPEND write: lines never interleave
    finally:
        os.close(fd)


def _clear(trial_dir: Path) -> None:
    for p in trial_dir.iterdir():
        if p.name in KEEP:
            continue
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p)
        else:
            p.unlink()


def execute_trial(payload: dict[str, Any]) -> dict[str, Any]:
    """Run one trial (idempotent: a finished trial returns its ``done.json`` unchanged).

    Parameters
    ----------
    payload : dict
        ``{"id": str, "dir": absolute trial directory, "params": dict, "deps": {id: dir},
        "kind_module": module of the trial's kind}`` (:func:`samdp.deep.sweep.kinds.load_kind`).

    Returns
    -------
    dict
        The ``done.json`` record ``{"id", "status": "ok", "params", "result", "elapsed_s",
        "attempt"}``, or ``{"id", "status": "error", "error": message}`` if the trial raised
        (its traceback is in ``error.json``; it has no ``done.json`` and a re-run retries it).
    """
    limit_threads()
    d = Path(payload["dir"])
    done = read_done(d)
    if done is not None:
        return done
    d.mkdir(parents=True, exist_ok=True)
    n = sum(1 for a in attempts(d) if a["event"] == "start") + 1
    _log_attempt(d, {"event": "start", "attempt": n})
    _clear(d)
    t0 = time.time()
    params = payload["params"]
    try:
        with open(d / "log.txt", "w", buffering=1) as log, contextlib.redirect_stdout(log), \
                contextlib.redirect_stderr(log):
            kind = load_kind(params["kind"], payload.get("kind_module"))
            result = getattr(kind, params["type"])(params, d, payload.get("deps", {}))
    except Exception as e:  # noqa: BLE001 - a trial's failure is data, the sweep goes on
        msg = f"{type(e).__name__}: {e}"
        tail = [x for x in (d / "log.txt").read_text(errors="replace").splitlines()
                if x.strip()][-3:] if (d / "log.txt").exists() else []
        if tail:
            msg += " | log: " + " / ".join(tail)
        write_json_atomic(d / "error.json", {"id": payload["id"], "error": msg, "attempt": n,
                                             "traceback": traceback.format_exc()})
        _log_attempt(d, {"event": "end", "attempt": n, "status": "error"})
        return {"id": payload["id"], "status": "error", "error": msg}
    record = {"id": payload["id"], "status": "ok", "params": params, "result": result,
              "elapsed_s": round(time.time() - t0, 3), "attempt": n, "code": code_digest()}
    write_json_atomic(d / "done.json", record, fsync=True)
    _log_attempt(d, {"event": "end", "attempt": n, "status": "ok"})
    return record


# ---------------------------------------------------------------------------------------------
# statistics shared by all kinds


def episode_stats(returns: list[float] | np.ndarray) -> dict[str, Any]:
    """``{"mean", "std", "min", "max", "episodes", "returns"}`` of episode returns (float64)."""
    r = np.asarray(returns, dtype=np.float64)
    return {"mean": float(r.mean()), "std": float(r.std()), "min": float(r.min()),
            "max": float(r.max()), "episodes": int(r.size), "returns": [float(x) for x in r]}

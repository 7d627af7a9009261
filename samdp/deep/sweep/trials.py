"""The trial function: one pure function of a trial's spec, run by every sweep backend.

:func:`execute_trial` runs one trial in its own directory ``OUT/trials/<id>/``::

    spec.json       the resolved parameters (written by the driver before submission)
    attempts.jsonl  one "start" and (if it got there) one "end" line per execution attempt; the
                    start line records the kind's package versions (its ``versions()``) and the
                    CPU (:func:`cpu_description`)
    log.txt         the trial's stdout/stderr (line-buffered: ``tail -f`` shows a long trial's progress)
    ...             its outputs (a training run in run/, an attack's result files)
    error.json      the traceback of a failed attempt (removed by the next attempt)
    done.json       the result, written atomically (temporary file + fsync + os.replace) as the
                    LAST step, with the attempt number and a digest of the library code that ran it
    .lock           held (``flock``) by the process running the trial: a trial never runs twice
                    at once; the kernel releases it when that process dies
    superseded-*/   a result set aside because it was measured under other package versions
                    (:mod:`samdp.deep.sweep.remeasure`); the trial then runs again

A directory with ``done.json`` is finished and is never executed again; any other directory is
cleared (except spec.json, attempts.jsonl, set-aside records and the parts its kind keeps
between attempts) and run again, so a trial killed half-way leaves no partial state behind and
its result does not depend on where it was killed. A kind may keep a part that continues
exactly where it stopped (``keep_between_attempts(params)``: the ``deep`` kind keeps a training
trial's ``run/``, whose checkpoint resumes bit-identically). A damaged ``done.json`` is named
in a warning, set aside as ``done.json.damaged-<UTC time>`` and the trial run again. Local
processes and Ray workers run this same function, so both give identical results on the same
CPU model; on another CPU, vector kernels may round differently in the last bit, and chaotic
MuJoCo episodes then diverge (the statistics of 50 episodes agree, single episodes do not).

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

from samdp.deep.atomic_io import DamagedFileError, read_json_checked, write_json_atomic
from samdp.deep.sweep.kinds import load_kind

__all__ = ["execute_trial", "is_finished_record", "read_done", "write_json_atomic", "attempts", "THREAD_ENV",
           "limit_threads", "trial_lock", "TrialBusy", "SUPERSEDED_PREFIX", "attempt_outputs",
           "result_versions", "set_trial_aside", "AGENT_ABSENT", "agent_absent",
           "absent_agent_message"]

#: Environment variables that pin BLAS/OpenMP pools to one thread per worker.
THREAD_ENV = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
              "NUMEXPR_NUM_THREADS": "1", "VECLIB_MAXIMUM_THREADS": "1"}
LOCK = ".lock"
DAMAGED_PREFIX = "done.json.damaged-"
SUPERSEDED_PREFIX = "superseded-"
KEEP = ("spec.json", "attempts.jsonl", LOCK)
#: seconds a trial waits for another process that holds its lock
LOCK_WAIT_S = 10.0
#: The result field of a training trial adopted as a record without its agent file
#: (``python -m samdp.deep.sweep.adopt --records-only``): its natural return and attacks are
#: recorded, its agent is not there, and no trial that needs the agent may run.
AGENT_ABSENT = "agent_absent"


def source_digest(root: Path) -> str:
    """SHA-256 (12 hex) of the ``*.py`` files under ``root``, their relative paths included."""
    h = hashlib.sha256()
    for p in sorted(Path(root).rglob("*.py")):
        h.update(str(p.relative_to(root)).encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:12]


#: the sources as they were when this process imported the sweep code (a worker's trials run
#: the code it imported then, even if the files change on disk while it runs)
_DIGEST_AT_IMPORT = source_digest(Path(__file__).resolve().parents[2])


def code_digest() -> str:
    """SHA-256 (12 hex) of the Python sources of the ``samdp`` checkout this process runs, read
    when it imported the sweep code, recorded in every done.json: trial ids hash parameters, not
    code, so this is how a summary notices mixed code versions."""
    return _DIGEST_AT_IMPORT


def limit_threads() -> None:
    """One thread per worker: set the BLAS/OpenMP variables (for pools started later and for
    child processes) and limit the pools already loaded (:func:`samdp.deep.engine.threads.set_threads`
    where torch is loaded, else the BLAS/OpenMP pools only)."""
    for k, v in THREAD_ENV.items():
        os.environ[k] = v
    if "torch" in sys.modules:
        from samdp.deep.engine.threads import set_threads

        set_threads(1)
    else:
        from threadpoolctl import threadpool_limits

        threadpool_limits(limits=1)


def is_finished_record(rec: Any) -> bool:
    """Whether ``rec`` (a parsed ``done.json``) records a finished trial: ``status`` ok and a
    result."""
    return isinstance(rec, dict) and rec.get("status") == "ok" and "result" in rec


def read_done(trial_dir: Path) -> dict[str, Any] | None:
    """The ``done.json`` record of a finished trial, or None.

    A damaged record (not JSON, cut short, or without ``status: ok`` and a result) is named in
    a warning on stderr and set aside as ``done.json.damaged-<UTC time>``, and None is
    returned: the trial is run again.
    """
    p = Path(trial_dir) / "done.json"
    if not p.exists():
        return None
    try:
        rec = read_json_checked(p, what="trial record", remedy="")
        if not is_finished_record(rec):
            raise DamagedFileError(p, "not a finished-trial record (no status 'ok' and result)",
                                   "")
    except DamagedFileError as e:
        stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
        aside = p.with_name(f"{DAMAGED_PREFIX}{stamp}")
        with contextlib.suppress(FileNotFoundError):  # another reader set it aside first
            os.replace(p, aside)
        print(f"warning: trial {p.parent.name}: {str(e).rstrip('. ')}; set aside as {aside}, "
              f"the trial is run again", file=sys.stderr)
        return None
    return rec


def agent_absent(rec: dict[str, Any] | None) -> bool:
    """Whether the finished training record ``rec`` has no agent file (adopted as a record only,
    :data:`AGENT_ABSENT`)."""
    return bool(rec) and bool(rec.get("result", {}).get(AGENT_ABSENT))


def absent_agent_message(rec: dict[str, Any], out: Path | str | None = None,
                         needed_by: str | None = None) -> str:
    """Why a trial that needs the agent of the records-only training record ``rec`` is not run,
    and how to supply the agent (``needed_by``: the trial that needs it, in words)."""
    p = rec.get("params", {})
    target = f" --out {out}" if out is not None else ""
    return ((f"{needed_by} needs the agent of " if needed_by else "the agent of ")
            + f"training trial {rec.get('id')} ({p.get('setup')} seed {p.get('seed')}), which "
            f"was adopted as a record without its agent file (adopt --records-only). Supply "
            f"the agent (a run whose agent.pt is the recorded one, agent_digest "
            f"{rec.get('result', {}).get('agent_digest')}): python -m samdp.deep.sweep.adopt "
            f"SPEC{target} --run {p.get('method')}:{p.get('seed')}=RUN_DIR")


def attempts(trial_dir: Path) -> list[dict[str, Any]]:
    """The attempt log of a trial (list of ``{"event": "start"|"end", ...}``); a line that a
    kill cut short is skipped."""
    p = Path(trial_dir) / "attempts.jsonl"
    if not p.exists():
        return []
    out = []
    for line in p.read_text(errors="replace").splitlines():
        try:
            ev = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(ev, dict) and "event" in ev:
            out.append(ev)
    return out


class TrialBusy(RuntimeError):
    """The trial is being run by another process (its lock is held)."""


@contextlib.contextmanager
def trial_lock(trial_dir: Path, wait_s: float | None = None):
    """Hold ``trial_dir/.lock`` (an exclusive ``flock``) while the trial runs, so that no trial
    runs twice at once (the kernel releases it when its holder dies, however it dies).

    Waits up to ``wait_s`` seconds (default :data:`LOCK_WAIT_S`) for another holder; then
    raises :class:`TrialBusy` naming the holder's pid. A no-op where ``fcntl`` is missing
    (Windows).
    """
    try:
        import fcntl
    except ImportError:
        yield
        return
    path = Path(trial_dir) / LOCK
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        deadline = time.monotonic() + (LOCK_WAIT_S if wait_s is None else wait_s)
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.monotonic() >= deadline:
                    holder = os.pread(fd, 100, 0).decode(errors="replace").strip() or "?"
                    raise TrialBusy(f"trial {Path(trial_dir).name} is being run by another "
                                    f"process ({holder}); it is not run twice at once: re-run "
                                    f"the sweep when that one has finished") from None
                time.sleep(0.1)
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"pid {os.getpid()} on {platform.node()}\n".encode(), 0)
        yield
    finally:
        os.close(fd)  # releases the lock


def trial_running(trial_dir: Path) -> bool:
    """Whether a live process holds ``trial_dir``'s :func:`trial_lock` now (a process of this
    machine, or of another one sharing the folder where the file system passes ``flock`` on;
    False where ``fcntl`` is missing). Takes no lock itself beyond an instant's shared test."""
    try:
        import fcntl
    except ImportError:
        return False
    path = Path(trial_dir) / LOCK
    if not path.exists():
        return False
    fd = os.open(path, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    finally:
        os.close(fd)  # releases the test's shared lock
    return False


@functools.cache
def cpu_description() -> str:
    """The CPU's model name and its widest vector extensions, e.g. ``"AMD EPYC; avx2 fma"``
    (from ``/proc/cpuinfo`` where there is one, else :func:`platform.processor`). Results are
    bit-identical only between machines with the same description."""
    model, flags = "", set()
    try:
        for line in Path("/proc/cpuinfo").read_text(errors="replace").splitlines():
            key, _, value = line.partition(":")
            if key.strip() == "model name" and not model:
                model = value.strip()
            elif key.strip() == "flags" and not flags:
                flags = set(value.split())
            if model and flags:
                break
    except OSError:
        pass
    model = model or platform.processor() or platform.machine() or "unknown"
    ext = [f for f in ("avx512f", "avx2", "fma") if f in flags]
    return f"{model}; {' '.join(ext)}" if ext else model


def _log_attempt(trial_dir: Path, event: dict[str, Any]) -> None:
    line = json.dumps({**event, "pid": os.getpid(), "host": platform.node(),
                       "time": time.time()}) + "\n"
    fd = os.open(trial_dir / "attempts.jsonl", os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        os.write(fd, line.encode())  # one small O_APPEND write: lines never interleave
    finally:
        os.close(fd)


def attempt_outputs(trial_dir: Path, keep: tuple[str, ...] = ()) -> list[Path]:
    """What an attempt of the trial in ``trial_dir`` wrote: every entry but spec.json, the
    attempt log, the lock, set-aside records and the kind's ``keep`` parts."""
    return [p for p in Path(trial_dir).iterdir()
            if not (p.name in KEEP or p.name in keep
                    or p.name.startswith((DAMAGED_PREFIX, SUPERSEDED_PREFIX)))]


def _clear(trial_dir: Path, keep: tuple[str, ...] = ()) -> None:
    for p in attempt_outputs(trial_dir, keep):
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p)
        else:
            p.unlink()


def _kind_hooks(payload: dict[str, Any]) -> tuple[tuple[str, ...], dict[str, Any]]:
    """The parts of a trial directory its kind keeps between attempts and the start event's
    package versions (neither if the kind cannot be loaded: the attempt then fails and records
    why)."""
    params = payload["params"]
    try:
        kind = load_kind(params["kind"], payload.get("kind_module"))
    except Exception:  # noqa: BLE001 - reported by the attempt itself
        return (), {}
    keep = getattr(kind, "keep_between_attempts", None)
    versions = getattr(kind, "versions", None)
    return (tuple(keep(params)) if keep is not None else (),
            {"versions": versions()} if versions is not None else {})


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
    d.mkdir(parents=True, exist_ok=True)
    try:
        with trial_lock(d):
            return _execute_locked(payload, d)
    except TrialBusy as e:
        return {"id": payload["id"], "status": "error", "error": str(e)}


def _execute_locked(payload: dict[str, Any], d: Path) -> dict[str, Any]:
    done = read_done(d)
    if done is not None:
        return done
    n = sum(1 for a in attempts(d) if a["event"] == "start") + 1
    keep, versions = _kind_hooks(payload)
    _log_attempt(d, {"event": "start", "attempt": n, **versions, "cpu": cpu_description()})
    params = payload["params"]
    _clear(d, keep)
    t0 = time.time()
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


def result_versions(kind: Any, versions: dict[str, str] | None) -> dict[str, str] | None:
    """The part of ``versions`` that decides a result of ``kind`` (its ``RESULT_PACKAGES``;
    every package when it declares none), or None when nothing was recorded."""
    if not versions:
        return None
    pkgs = getattr(kind, "RESULT_PACKAGES", None)
    return dict(versions) if pkgs is None else {k: versions.get(k, "absent") for k in pkgs}


def set_trial_aside(d: Path) -> Path:
    """Move ``done.json`` and the outputs of trial ``d`` into ``d/superseded-<UTC time>/`` (the
    next run of the sweep runs the trial again; nothing is deleted); returns that folder."""
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    dest, k = d / f"{SUPERSEDED_PREFIX}{stamp}", 1
    while dest.exists():
        k += 1
        dest = d / f"{SUPERSEDED_PREFIX}{stamp}-{k}"
    outputs = sorted(attempt_outputs(d), key=lambda p: p.name == "done.json")  # done.json last
    dest.mkdir()
    for p in outputs:
        shutil.move(str(p), str(dest / p.name))
    return dest

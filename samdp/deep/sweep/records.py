"""A sweep folder's records: ``sweep.json`` (the resolved spec), each trial's directory and
``trial.json``, ``results.jsonl`` (one line per finished trial, appended as trials finish,
rewritten in a fixed order at the end), a damaged dependency's message, and redoing trials."""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from samdp.deep.atomic_io import DamagedFileError, read_json_checked, write_text_atomic
from samdp.deep.sweep.kinds import KIND_MODULES
from samdp.deep.sweep.plan import (
    SWEEP_FORMAT,
    Trial,
)
from samdp.deep.sweep.spec import SpecError, SweepSpec
from samdp.deep.sweep.trials import is_finished_record, read_done, write_json_atomic

__all__ = ["sweep_record", "trial_payload", "prepare_trial_dir", "JsonLines", "result_line",
           "damaged_dependency", "redo_trials", "read_results", "finished_records", "rewrite_results"]


def sweep_record(spec: SweepSpec) -> dict[str, Any]:
    """What a sweep folder's ``sweep.json`` holds for ``spec``: its format and resolved spec, as
    JSON reads it back (tuples as lists)."""
    return json.loads(json.dumps({"format": SWEEP_FORMAT, "spec": spec.to_dict()}))


def trial_payload(out: Path, t: Trial) -> dict[str, Any]:
    return {"id": t.id, "dir": str((out / "trials" / t.id).resolve()), "params": t.params,
            "deps": {dep: str((out / "trials" / dep).resolve()) for dep in t.deps},
            "kind_module": KIND_MODULES.get(t.params["kind"], None)}


def prepare_trial_dir(out: Path, t: Trial) -> None:
    d = out / "trials" / t.id
    d.mkdir(parents=True, exist_ok=True)
    spec = {"id": t.id, "stage": t.stage, "deps": list(t.deps), "params": t.params}
    p = d / "spec.json"
    if p.exists():
        try:
            old = read_json_checked(p, what="trial spec", remedy="")
        except DamagedFileError as e:  # written atomically: damaged from outside; rewrite it
            print(f"warning: {str(e).rstrip('. ')}; written again", file=sys.stderr)
            write_json_atomic(p, spec)
            return
        if not isinstance(old, dict):
            old = {}
        if old.get("params") != t.params:  # a hash collision or a hand-edited directory
            raise RuntimeError(f"{p} holds other parameters than trial {t.id}; remove {d}")
        return
    write_json_atomic(p, spec)


class JsonLines:
    """Append-safe JSON lines: one ``write`` per line; a line a kill cut short is ended first
    (``results.jsonl`` is rewritten whole, atomically, at the end of every sweep)."""

    def __init__(self, path: Path) -> None:
        self.fd = os.open(path, os.O_RDWR | os.O_APPEND | os.O_CREAT, 0o644)
        size = os.fstat(self.fd).st_size
        if size and os.pread(self.fd, 1, size - 1) != b"\n":
            os.write(self.fd, b"\n")

    def write(self, obj: dict[str, Any]) -> None:
        os.write(self.fd, (json.dumps(obj, sort_keys=True) + "\n").encode())

    def close(self) -> None:
        os.close(self.fd)


def result_line(t: Trial, rec: dict[str, Any]) -> dict[str, Any]:
    return {"id": t.id, "stage": t.stage, "setup": t.params["setup"], "params": t.params,
            "result": rec["result"], "elapsed_s": rec.get("elapsed_s")}


def damaged_dependency(out: Path, t: Trial, error: str) -> str | None:
    """The id of the trial among ``t``'s dependencies whose damaged file (a
    :class:`~samdp.deep.atomic_io.DamagedFileError` named in ``error``) made ``t`` fail, or
    None. Such a dependency is finished, so running the sweep again fails the same way until it
    is run again (``--redo``)."""
    if "DamagedFileError" not in error:
        return None
    for dep in t.deps:
        d = out / "trials" / dep
        if any(f"{x}/" in error for x in {str(d), str(d.resolve())}):
            return dep
    return None


def redo_trials(out: Path, ids: Sequence[str], log: Any = None) -> list[Path]:
    """Set the finished trials ``ids`` of the sweep in ``out`` aside
    (:func:`~samdp.deep.sweep.trials.set_trial_aside`), so that the sweep runs them again;
    returns the folders their files went to.

    Raises
    ------
    SpecError
        An id names no trial folder under ``out/trials/``; checked for every id before anything
        is moved.
    """
    from samdp.deep.sweep.trials import set_trial_aside

    unknown = [i for i in ids if not (out / "trials" / i).is_dir()]
    if unknown:
        raise SpecError(f"--redo {', '.join(unknown)}: no such trial in {out / 'trials'} (the "
                        "trial ids are its folder names, as the failure messages name them)")
    moved = []
    for i in ids:
        moved.append(set_trial_aside(out / "trials" / i))
        print(f"trial {i}: its files set aside into {moved[-1]}; it runs again", file=log)
    return moved


def read_results(out: str | Path) -> dict[str, dict[str, Any]]:
    """The finished trials recorded in ``out/results.jsonl``, by trial id: each a record
    ``{"id", "status": "ok", "params", "result", "elapsed_s"}`` as a trial's ``done.json``
    holds it (``elapsed_s``: the trial's wall-clock seconds, None where not recorded).

    Raises
    ------
    FileNotFoundError
        Without ``results.jsonl``.
    ValueError
        On a line that is not a JSON object with ``id``, ``params`` and ``result``.
    """
    path = Path(out) / "results.jsonl"
    records = {}
    for n, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip():
            continue
        try:
            x = json.loads(line)
            rec = {"id": x["id"], "status": "ok", "params": x["params"], "result": x["result"],
                   "elapsed_s": x.get("elapsed_s")}
        except (json.JSONDecodeError, KeyError, TypeError) as e:
            raise ValueError(f"{path}:{n}: not a trial result ({e})") from e
        records[rec["id"]] = rec
    return records


def trial_folder_records(out: str | Path) -> dict[str, dict[str, Any]]:
    """The ``done.json`` records of the finished trials in ``out/trials/``, by trial id, read
    without changing anything (an unreadable or unfinished record is skipped, not set aside);
    ``{}`` for a folder without trial directories (a shipped one)."""
    records = {}
    for p in sorted(Path(out).glob("trials/*/done.json")):
        try:
            rec = json.loads(p.read_text())
        except (OSError, ValueError):
            continue
        if is_finished_record(rec):
            records[rec.get("id", p.parent.name)] = rec
    return records


def finished_records(out: Path, trials: list[Trial]) -> dict[str, dict[str, Any]]:
    """The ``done.json`` records of the finished ones of ``trials``."""
    return {t.id: r for t in trials if (r := read_done(out / "trials" / t.id)) is not None}


def rewrite_results(out: Path, trials: list[Trial], records: dict[str, Any]) -> None:
    """One line per finished trial, in plan order (identical for every backend and every run)."""
    write_text_atomic(out / "results.jsonl",
                      "".join(json.dumps(result_line(t, records[t.id]), sort_keys=True) + "\n"
                              for t in trials if t.id in records))

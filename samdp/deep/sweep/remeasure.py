"""Measure again the finished trials of a sweep that ran under other package versions.

``python -m samdp.deep.sweep.remeasure OUT [--dry-run]``

A trial's numbers depend on the versions of the packages that simulate and compute them (for the
``deep`` kind: MuJoCo, Gymnasium, torch; :data:`samdp.deep.sweep.deep_trials.RESULT_PACKAGES`):
another MuJoCo release simulates other trajectories, so a natural return measured under one
version and attacked returns measured under another do not belong in one table row. A sweep
continued on an installation with other versions (a new machine, an upgrade) therefore mixes
versions; the summary names such setups (``mixed_versions``) and this command puts them right:

- a finished **training** trial measured under other versions than the installed ones keeps its
  agent (training under other versions gives another agent, not a wrong one) and has its natural
  return measured again, exactly as the trial measures it; ``done.json`` is rewritten with the
  new ``natural`` and ``versions``, the earlier ones kept in ``result["superseded"]``, and the
  versions the agent was trained under (as far as the attempt log tells) in
  ``result["trained_under"]``;
- a finished **attack** trial (suite or learned) measured under other versions is set aside: its
  ``done.json`` and outputs move into ``trials/<id>/superseded-<UTC time>/`` and the next run of
  the sweep runs it again. An attack result that records no versions (written by an older
  version of the package) counts as measured under its agent's training versions: it is run
  again when those differ, even if it was in fact measured under the installed versions (a
  repeated attack costs minutes; a mixed row is wrong).

Nothing is deleted. The sweep's lock is held meanwhile (no sweep runs in OUT at the same time).
Afterwards run the sweep again (``python -m samdp.deep.sweep SPEC --out OUT --resume``): it
re-runs the set-aside trials, the selection and the summary.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from samdp.deep.cli_args import plain_text
from samdp.deep.sweep.kinds import load_kind
from samdp.deep.sweep.trials import (
    absent_agent_message,
    agent_absent,
    attempts,
    code_digest,
    read_done,
    result_versions,
    set_trial_aside,
    write_json_atomic,
)

__all__ = ["RemeasureReport", "remeasure_sweep", "result_versions", "set_trial_aside", "main"]


@dataclass(frozen=True)
class RemeasureReport:
    """What :func:`remeasure_sweep` did (or, with ``dry_run``, would do).

    Attributes
    ----------
    installed : dict
        Kind name -> the installed versions of its result packages.
    remeasured : list of dict
        Training trials measured again: ``{"id", "setup", "seed", "was": {"mean", "versions"},
        "now": {"mean", "versions"}}`` (``now`` is None in a dry run).
    set_aside : list of dict
        Attack trials set aside: ``{"id", "setup", "attack", "versions", "into"}``.
    current : int
        Finished trials already measured under the installed versions.
    """

    installed: dict[str, dict[str, str]]
    remeasured: list[dict[str, Any]] = field(default_factory=list)
    set_aside: list[dict[str, Any]] = field(default_factory=list)
    current: int = 0


def _trained_under(d: Path, rec: dict[str, Any]) -> list[dict[str, str]] | None:
    """The versions of the attempts that trained the agent, as far as the attempt log tells: the
    logged versions of each attempt, and the result's for attempts that logged none (the
    evaluation ran in the last attempt); None for an adopted run (trained elsewhere)."""
    res = rec["result"]
    if "trained_under" in res:
        return res["trained_under"]
    if "adopted_from" in res:
        return None
    out: list[dict[str, str]] = []
    for ev in attempts(d):
        v = (ev.get("versions") or res.get("versions")) if ev["event"] == "start" else None
        if v and v not in out:
            out.append(v)
    return out or ([res["versions"]] if res.get("versions") else None)


def remeasure_sweep(out_dir: str | Path, dry_run: bool = False,
                    log: Callable[[str], Any] = print) -> RemeasureReport:
    """Measure again the finished trials of sweep directory ``out_dir`` that ran under other
    versions of their kind's result packages than the installed ones (see the module
    docstring).

    Raises
    ------
    FileNotFoundError
        When ``out_dir`` has no ``trials/`` directory.
    RuntimeError
        When a sweep is running in ``out_dir`` (its lock is held).
    ValueError
        When a training trial's kind cannot measure its natural return again (no ``natural``).
    """
    out = Path(out_dir)
    from samdp.deep.sweep.lock import SweepLock

    out = Path(out)
    if not (out / "trials").is_dir():
        raise FileNotFoundError(f"{out} is not a sweep directory (no trials/ in it)")
    with SweepLock(out):
        recs = {d.name: (d, r) for d in sorted((out / "trials").iterdir())
                if d.is_dir() and (r := read_done(d)) is not None}
        kinds: dict[str, Any] = {}
        installed: dict[str, dict[str, str]] = {}
        for _, r in recs.values():
            name = r["params"]["kind"]
            if name not in kinds:
                kinds[name] = load_kind(name)
                vfn = getattr(kinds[name], "versions", None)
                installed[name] = result_versions(kinds[name], vfn()) if vfn else None
        trains, attacks_, current = [], [], 0
        for tid, (d, r) in recs.items():
            kind, p = kinds[r["params"]["kind"]], r["params"]
            now = installed[p["kind"]]
            if now is None:
                continue  # a kind without versions(): nothing to compare
            was = result_versions(kind, r["result"].get("versions"))
            if was is None and p["type"] != "train" and p.get("agent") in recs:
                was = result_versions(kind, recs[p["agent"]][1]["result"].get("versions"))
            if was == now:
                current += 1
                continue
            (trains if p["type"] == "train" else attacks_).append((tid, d, r, kind, was))
        _refuse_absent_agents(out, recs, trains, attacks_)
        report = RemeasureReport(installed=installed, current=current)
        for tid, d, r, kind, was in trains:
            p = r["params"]
            entry = {"id": tid, "setup": p["setup"], "seed": p["seed"],
                     "was": {"mean": r["result"]["natural"]["mean"], "versions": was},
                     "now": None}
            report.remeasured.append(entry)
            if dry_run:
                log(f"would measure again: {tid} ({p['setup']} seed {p['seed']}), measured "
                    f"under {was}")
                continue
            if getattr(kind, "natural", None) is None:
                raise ValueError(f"trial kind {p['kind']!r} cannot measure a natural return "
                                 f"again (it has no natural(params, trial_dir))")
            t0 = time.time()
            natural = kind.natural(p, d)
            res = dict(r["result"])
            res["trained_under"] = _trained_under(d, r)
            res["superseded"] = [*res.get("superseded", []), {
                "natural": res["natural"], "versions": res.get("versions"),
                "replaced_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                "replaced_by_code": code_digest(), "remeasure_s": round(time.time() - t0, 3)}]
            res["natural"], res["versions"] = natural, kind.versions()
            write_json_atomic(d / "done.json", {**r, "result": res}, fsync=True)
            entry["now"] = {"mean": natural["mean"], "versions": installed[p["kind"]]}
            log(f"measured again: {tid} ({p['setup']} seed {p['seed']}): natural "
                f"{entry['was']['mean']:.1f} -> {natural['mean']:.1f} "
                f"({time.time() - t0:.0f} s)")
        for tid, d, r, _kind, was in attacks_:
            p = r["params"]
            entry = {"id": tid, "setup": p["setup"], "attack": p["attack"], "versions": was,
                     "into": None}
            report.set_aside.append(entry)
            if dry_run:
                log(f"would set aside: {tid} ({p['setup']} {p['attack']}), measured under {was}")
                continue
            entry["into"] = str(set_trial_aside(d))
            log(f"set aside: {tid} ({p['setup']} {p['attack']}) into {entry['into']}")
    return report


def _refuse_absent_agents(out: Path, recs: dict[str, Any], trains: list[Any],
                         attacks_: list[Any]) -> None:
    """ValueError, before anything is changed, when a trial to measure again is a training
    trial adopted without its agent file (``adopt --records-only``), or an attack on such an
    agent (set aside, it could not run again): the agent must be supplied first."""
    absent = {tid: r for tid, _d, r, _k, _w in trains if agent_absent(r)}
    for tid, _d, r, _k, _w in attacks_:
        agent = recs.get(r["params"].get("agent"), (None, None))[1]
        if agent_absent(agent):
            absent.setdefault(agent["id"], agent)
    if absent:
        raise ValueError(f"{out}: results measured under other package versions belong to "
                         f"{len(absent)} agent(s) adopted without their agent files; nothing "
                         f"is measured again or set aside until they are supplied: "
                         + "; ".join(absent_agent_message(r, out) for r in absent.values()))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m samdp.deep.sweep.remeasure",
                                description=plain_text(__doc__),
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("out", help="the sweep's output directory")
    p.add_argument("--dry-run", action="store_true", help="say what would be done, change nothing")
    args = p.parse_args(argv)
    try:
        rep = remeasure_sweep(args.out, dry_run=args.dry_run)
    except (FileNotFoundError, RuntimeError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    print(json.dumps({"installed": rep.installed, "current": rep.current,
                      "remeasured": len(rep.remeasured), "set_aside": len(rep.set_aside)}))
    if (rep.remeasured or rep.set_aside) and not args.dry_run:
        print(f"now run the sweep again to re-run the {len(rep.set_aside)} set-aside trial(s): "
              f"python -m samdp.deep.sweep SPEC --out {args.out} --resume")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""``summary.json``: per setup, every agent's natural return and attack results, the selected agent,
its strongest attack; written from the finished trials (:func:`sweep_summary`) or from
``results.jsonl`` alone (:func:`summary_from_results`); and its text table."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from samdp.deep.atomic_io import read_json_checked
from samdp.deep.sweep.plan import (
    SWEEP_FORMAT,
    Trial,
    skipped_attacks,
)
from samdp.deep.sweep.records import read_results, trial_folder_records
from samdp.deep.sweep.selection import AgentScore, rank_scores, score_entry, select_median
from samdp.deep.sweep.setups import (
    group_by_setup,
    learned_of_selected,
    n_planned,
    plan_trials,
    possible_learned,
    select_agents,
)
from samdp.deep.sweep.spec import SpecError, SweepSpec

__all__ = ["summary_from_results", "sweep_summary", "summarize", "full_suite_ranking",
           "config_differences", "format_table"]


def summary_from_results(spec: SweepSpec, out_dir: str | Path) -> dict[str, Any]:
    """The summary of the sweep of ``spec`` in ``out_dir`` rebuilt from its ``results.jsonl`` (a
    shipped sweep folder keeps its results, not its trial directories) and the ``done.json`` of
    each finished trial still in its folder that ``results.jsonl`` lacks (a sweep rewrites it
    whole only when it ends: an interrupted one, or trials copied in, leave it short), with the
    selection computed again: what :func:`run_sweep` would write, by the current code. Two things are not
    in the results and are kept from the folder's earlier ``summary.json`` where it has them:
    each agent's ``train_time_s`` (read from training logs) and ``code_versions``.

    Raises
    ------
    FileNotFoundError
        Without ``results.jsonl``.
    SpecError
        When a result is not a trial of ``spec`` (the folder holds another sweep).
    """
    out = Path(out_dir)
    records = {**trial_folder_records(out), **read_results(out)}
    old: dict[str, Any] = {}
    if (out / "summary.json").exists():
        old = read_json_checked(out / "summary.json", what="sweep summary", remedy="")
    times = {a["id"]: a.get("train_time_s") for st in old.get("setups", []) for a in
             st.get("agents", [])}
    trains, attacks = plan_trials(spec)
    train_recs = {t.id: {**records[t.id], "train_time_s": times.get(t.id)} for t in trains
                  if t.id in records}
    attack_now = [a for a in attacks if a.params["agent"] in train_recs]
    attack_recs = {a.id: records[a.id] for a in attack_now if a.id in records}
    selection = select_agents(spec, trains, train_recs, attack_now, attack_recs)
    learned = learned_of_selected(spec, [t for t in trains if t.id in train_recs], selection,
                              records)
    used = {**train_recs, **attack_recs, **{a.id: records[a.id] for a in learned
                                            if a.id in records}}
    possible = {t.id for t in trains + attacks + possible_learned(spec, trains)}
    stray = sorted(set(records) - possible)
    if stray:
        raise SpecError(f"{out}/results.jsonl holds {len(stray)} result(s) that are not trials "
                        f"of sweep {spec.name!r} (e.g. {stray[0]}): the folder holds another "
                        f"sweep, or the spec changed")
    summary = sweep_summary(spec, trains, attacks, learned, used, selection, [])
    summary["code_versions"] = old.get("code_versions", [])
    return summary


def sweep_summary(spec: SweepSpec, trains: list[Trial], attacks: list[Trial], learned: list[Trial],
             records: dict[str, dict[str, Any]], selection: dict[str, Any],
             failed: list[str]) -> dict[str, Any]:
    """:func:`summarize` with the sweep's trial counts and the code digests of its records."""
    summary = summarize(spec, trains, attacks + learned, records, selection)
    whole = n_planned(spec, trains, attacks, learned)
    summary["trials"] = {"total": whole, "done": len(records),
                         "failed": sorted(set(failed)), "missing": whole - len(records)}
    summary["code_versions"] = sorted({str(r.get("code")) for r in records.values()})
    return summary


def _stats(s: dict[str, Any]) -> dict[str, Any]:
    return {k: s[k] for k in ("mean", "std", "min", "max", "episodes")}


def summarize(spec: SweepSpec, trains: list[Trial], attacks: list[Trial],
              records: dict[str, dict[str, Any]], selection: dict[str, Any]) -> dict[str, Any]:
    """The ``summary.json`` content: per setup, agents, the selected agent, its attacks.

    The selected agent is the median by the selection attacks (``selection``); in a sweep that
    runs the learned attacks on every agent (``learned_on: all``), once every agent of a setup
    has finished every attack, it is the median by the worst case over the full suite, and
    ``selection["full_suite"]`` holds that ranking (:func:`full_suite_ranking`, partial while
    trials run).

    An attack's entry on an agent is its strongest grid point (lowest mean return), with the
    point's parameters; ``best_attack`` is the strongest over all attacks (paper, Table 2).
    Run times: per agent, ``train_time_s`` (the seconds of training in its run's log, all the
    parts of a resumed or adopted run) and ``train_elapsed_s`` (its trial's last attempt, with
    the natural evaluation; for an adopted run only the evaluation) and, per attack,
    ``elapsed_s`` summed over its trials (grid points). ``missing`` lists what is not there
    yet, in words; ``skipped`` the learned attacks not run on the setup's agents, and why
    (:func:`samdp.deep.sweep.plan.skipped_attacks`); ``mixed_versions`` the distinct versions
    of the kind's ``RESULT_PACKAGES`` that the setup's results were measured under, when there
    are several (else empty; :mod:`samdp.deep.sweep.remeasure` puts them right);
    ``mixed_configs``, present only where the setup's agents were trained under different
    resolved configs (their records' ``config``: e.g. a preset changed between trainings),
    :func:`config_differences`, also named in ``missing``.
    """
    from samdp.deep.sweep.kinds import load_kind
    from samdp.deep.sweep.trials import result_versions

    kind = load_kind(spec.kind)
    by_agent: dict[str, list[Trial]] = {}
    for a in attacks:
        by_agent.setdefault(a.params["agent"], []).append(a)
    setups = []
    for key, agents in group_by_setup(trains).items():
        p0 = agents[0].params
        missing: list[str] = []
        rows = []
        measured: list[dict[str, str]] = []  # the versions each of the setup's results records
        incomplete: set[str] = set()  # agents with a trial of theirs not finished
        for ag in agents:
            rec = records.get(ag.id)
            if rec is None:
                missing.append(f"agent seed {ag.params['seed']} not trained ({ag.id})")
                incomplete.add(ag.id)
                continue
            att: dict[str, Any] = {}
            n_missing = {"attack": 0, "learned": 0}
            for a in by_agent.get(ag.id, []):
                r = records.get(a.id)
                if r is None:
                    n_missing[a.stage] = n_missing.get(a.stage, 0) + 1
                    continue
                s = r["result"]["attack"]
                name = a.params["attack"]
                measured.append(result_versions(kind, r["result"].get("versions")))
                cur = att.get(name)
                if cur is None or s["mean"] < cur["mean"]:
                    att[name] = {**_stats(s), "params": a.params["params"], "id": a.id,
                                 "settings": (cur or {}).get("settings", 0),
                                 "elapsed_s": (cur or {}).get("elapsed_s", 0.0)}
                att[name]["settings"] = att[name].get("settings", 0) + 1
                att[name]["elapsed_s"] = att[name]["elapsed_s"] + (r.get("elapsed_s") or 0.0)
            for stage, n in n_missing.items():
                if n:
                    incomplete.add(ag.id)
                    missing.append(f"agent seed {ag.params['seed']}: {n} {stage} trial(s) "
                                   f"not finished")
            measured.append(result_versions(kind, rec["result"].get("versions")))
            rows.append({"id": ag.id, "seed": ag.params["seed"],
                         "natural": _stats(rec["result"]["natural"]), "attacks": att,
                         "train_time_s": rec.get("train_time_s"),
                         "train_elapsed_s": rec.get("elapsed_s"),
                         "obs_dim": rec["result"].get("obs_dim"),
                         "versions": rec["result"].get("versions")})
        mixed_configs = config_differences(
            {ag.params["seed"]: records[ag.id]["result"].get("config")
             for ag in agents if ag.id in records})
        if mixed_configs:
            missing.append("agents trained under different configs (" + "; ".join(
                f"{k}: " + ", ".join(f"{v} for seeds {seeds}" for v, seeds in vals.items())
                for k, vals in mixed_configs.items()) + "): train them again under one")
        sel = selection.get(key, {}).get("selected")
        full = full_suite_ranking(rows, incomplete) if spec.learned_on == "all" else None
        if full is not None and full["median"] is not None:
            sel = full["median"]  # every agent under every attack: rank by the full suite
        chosen = next((r for r in rows if sel and r["id"] == sel["id"]), None)
        if chosen is None and rows and (spec.suite or spec.learned):
            missing.append("no agent selected yet (selection attacks unfinished)")
        skipped = skipped_attacks(spec, agents[0], spec.learned) if agents else {}
        for a in spec.learned:
            if chosen is not None and a.name not in chosen["attacks"] and a.name not in skipped:
                missing.append(f"learned attack {a.name} not finished on the selected agent")
        if chosen is None and rows and not (spec.suite or spec.learned):
            chosen = sorted(rows, key=lambda r: (r["natural"]["mean"], r["seed"]))[
                (len(rows) - 1) // 2]  # no attacks: the median by natural return
        best = None
        if chosen is not None and chosen["attacks"]:
            name = min(chosen["attacks"], key=lambda n: (chosen["attacks"][n]["mean"], n))
            best = {"attack": name, **{k: chosen["attacks"][name][k] for k in ("mean", "std")}}
        setups.append({
            "setup": key, "env": p0["env"], "method": p0["method"],
            "grid_point": p0["grid_point"], "eps": spec.eps_for(p0["env"])
            if (spec.suite or spec.learned) else None,
            "agents": rows, "n_agents": len(agents),
            "selected": None if chosen is None else {"id": chosen["id"], "seed": chosen["seed"]},
            "selection": selection.get(key) if full is None else {**selection.get(key, {}),
                                                                   "full_suite": full},
            "natural": None if chosen is None else chosen["natural"],
            "attacks": {} if chosen is None else chosen["attacks"],
            "best_attack": best, "obs_dim": next((r["obs_dim"] for r in rows), None),
            "versions": next((r["versions"] for r in rows if r["versions"]), None),
            "mixed_versions": _distinct(v for v in measured if v is not None),
            **({"mixed_configs": mixed_configs} if mixed_configs else {}),
            "skipped": skipped, "missing": missing})
    return {"format": SWEEP_FORMAT, "name": spec.name, "kind": spec.kind,
            "attack_order": list(dict.fromkeys(a.name for a in (*spec.suite, *spec.learned))),
            "setups": setups}


def config_differences(configs: dict[int, dict[str, Any] | None]
                       ) -> dict[str, dict[str, list[int]]]:
    """The training-config keys on which a setup's agents differ, beside their seed.

    Parameters
    ----------
    configs : dict of int -> dict or None
        Each agent's resolved training config by training seed (a training record's
        ``result["config"]``; None where the record has none: not compared).

    Returns
    -------
    dict
        ``{key: {value as JSON: [seeds]}}`` for every key other than ``seed`` whose value is not
        the same for all the compared agents; {} when they agree (or fewer than two have one).
    """
    known = {s: c for s, c in configs.items() if isinstance(c, dict)}
    out: dict[str, dict[str, list[int]]] = {}
    for k in sorted({k for c in known.values() for k in c} - {"seed"}):
        vals: dict[str, list[int]] = {}
        for s in sorted(known):
            vals.setdefault(json.dumps(known[s].get(k), sort_keys=True), []).append(s)
        if len(vals) > 1:
            out[k] = vals
    return out


def full_suite_ranking(rows: list[dict[str, Any]], incomplete: set[str]) -> dict[str, Any]:
    """The agents of a setup whose every attack has finished (``rows`` of :func:`summarize`,
    less the ``incomplete`` ids), ranked by their worst case over all of them, the learned
    attacks included (the authors' rule for 21 agents): ``{"ranked", "ranking", "median"}``,
    ``median`` the median agent (:func:`~samdp.deep.sweep.selection.select_median`) once every
    agent of the setup is ranked, else None."""
    scores = []
    for r in rows:
        if r["id"] not in incomplete and r["attacks"]:
            mean, name = min((a["mean"], n) for n, a in r["attacks"].items())
            scores.append(AgentScore(r["id"], int(r["seed"]), float(mean), name))
    ranked = rank_scores(scores)
    med = select_median(scores) if scores and not incomplete else None
    return {"ranked": len(ranked), "ranking": [score_entry(s) for s in ranked],
            "median": None if med is None else {**score_entry(med), "rank": ranked.index(med)}}


def _distinct(versions: Any) -> list[dict[str, str]]:
    """The distinct version dicts of ``versions`` when there are several, else ``[]``."""
    out: list[dict[str, str]] = []
    for v in versions:
        if v not in out:
            out.append(v)
    return out if len(out) > 1 else []


def format_table(summary: dict[str, Any]) -> str:
    """Plain-text table of a summary (:func:`samdp.deep.workflows.table.to_text`): one row per setup (its
    selected agent), the natural return, each attack, and the strongest attack."""
    from samdp.deep.workflows.table import Table, cell, to_text

    def stat(a: dict[str, Any] | None) -> dict[str, Any]:
        return cell("-") if a is None else cell(value=(a["mean"], a["std"]))

    names = summary.get("attack_order", [])
    head = ("setup", "agents", "seed", "natural", *names, "best attack")
    rows = []
    for s in summary["setups"]:
        b = s["best_attack"]
        rows.append((cell(s["setup"]), cell(f"{len(s['agents'])}/{s['n_agents']}"),
                     cell("-" if s["selected"] is None else str(s["selected"]["seed"])),
                     stat(s["natural"]), *[stat(s["attacks"].get(n)) for n in names],
                     cell("-" if b is None else f"{b['mean']:.0f} ({b['attack']})")))
    return to_text(Table(head, tuple(rows)))

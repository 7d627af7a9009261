"""A sweep's setups (env, method, grid point): which ones ``--only`` selects, the trials planned
for them, how many there are, their agents' mean returns and the median agents picked for the
learned attacks."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from samdp.checks import did_you_mean
from samdp.deep.sweep.plan import (
    Trial,
    attack_trials,
    learned_trials,
    setup_key,
    train_trials,
)
from samdp.deep.sweep.selection import rank_scores, score_agents, score_entry, select_median
from samdp.deep.sweep.spec import SpecError, SweepSpec

__all__ = ["of_setups", "select_setups", "n_planned", "is_extra", "n_learned", "plan_trials", "setup_means",
           "select_agents", "group_by_setup", "learned_of_selected", "possible_learned"]


def of_setups(trials: list[Trial], wanted: frozenset[str] | None) -> list[Trial]:
    """The trials of the ``wanted`` setups (all when None)."""
    return trials if wanted is None else [t for t in trials if t.params["setup"] in wanted]


def select_setups(spec: SweepSpec, only: Sequence[str] | None) -> frozenset[str] | None:
    """The setup keys matched by ``only`` (methods, environments or setup keys; see the module
    docstring), or None for every setup.

    Raises
    ------
    SpecError
        When an entry matches no setup of ``spec`` (with the closest names).
    """
    if only is None:
        return None
    setups = {key: agents[0].params for key, agents in group_by_setup(train_trials(spec)).items()}
    wanted: set[str] = set()
    for name in only:
        hit = {k for k, p in setups.items() if name in (k, p["method"], p["env"])}
        if not hit:
            names = sorted({*setups, *(p["method"] for p in setups.values()),
                            *(p["env"] for p in setups.values())})
            raise SpecError(f"--only {name!r} matches no setup of sweep {spec.name!r} (setups: "
                            f"{', '.join(setups)}){did_you_mean(name, names)}")
        wanted |= hit
    return frozenset(wanted)


def n_planned(spec: SweepSpec, trains: list[Trial], attacks: list[Trial],
               learned: list[Trial]) -> int:
    """Trials of ``trains``, their suite ``attacks`` and their learned attacks (with the
    ``more_seeds`` values among ``learned``, the learned trials called for so far)."""
    return len(trains) + len(attacks) + n_learned(spec, trains) + sum(
        1 for t in learned if is_extra(spec, t))


def is_extra(spec: SweepSpec, t: Trial) -> bool:
    """Whether learned trial ``t`` runs a value of its attack's ``more_seeds`` rule."""
    rule = next((a.more_seeds for a in spec.learned if a.name == t.params["attack"]), None)
    return rule is not None and t.params["params"].get(rule.key) in rule.values


def n_learned(spec: SweepSpec, trains: list[Trial]) -> int:
    """Learned-attack trials the sweep will run: per setup's selected agent (or every agent);
    the attacks skipped on an agent depend on its setup only. The values of a ``more_seeds``
    rule are not counted: whether they run depends on results."""
    on = trains if spec.learned_on == "all" else [g[0] for g in group_by_setup(trains).values()]
    return sum(len(attack_trials(spec, t, spec.learned, "learned")) for t in on)


def plan_trials(spec: SweepSpec) -> tuple[list[Trial], list[Trial]]:
    trains = train_trials(spec)
    attacks = [a for t in trains for a in attack_trials(spec, t, spec.suite, "attack")]
    return trains, attacks


def setup_means(records: dict[str, dict[str, Any]], trials: list[Trial]
           ) -> dict[str, list[tuple[Trial, float]]]:
    out: dict[str, list[tuple[Trial, float]]] = {}
    for t in trials:
        rec = records.get(t.id)
        if rec is not None:
            out.setdefault(t.params["agent"], []).append((t, rec["result"]["attack"]["mean"]))
    return out


def select_agents(spec: SweepSpec, trains: list[Trial], train_recs: dict[str, Any],
            attack_tr: list[Trial], attack_recs: dict[str, Any]) -> dict[str, Any]:
    """Per setup: the median-robustness agent among the finished ones (``selection.json``)."""
    means = setup_means(attack_recs, attack_tr)
    by = tuple(n for n in spec.select_by if n in {a.name for a in spec.suite})
    expected: dict[str, int] = {}  # selection-attack trials planned per agent
    for t in attack_tr:
        if t.params["attack"] in by:
            expected[t.params["agent"]] = expected.get(t.params["agent"], 0) + 1
    selection: dict[str, Any] = {}
    for key, agents in group_by_setup(trains).items():
        ok = [a for a in agents if a.id in train_recs]
        # an agent is ranked only once every selection attack setting on it has finished
        complete = [a for a in ok if sum(1 for t, _ in means.get(a.id, [])
                                         if t.params["attack"] in by) == expected.get(a.id, 0)]
        scores = score_agents(complete, means, by)
        entry: dict[str, Any] = {"agents": len(agents), "ranked": len(scores),
                                 "by": list(by), "selected": None}
        if scores:
            sel = select_median(scores)
            ranked = rank_scores(scores)
            entry["selected"] = {**score_entry(sel), "rank": ranked.index(sel)}
            entry["ranking"] = [score_entry(s) for s in ranked]
        selection[key] = entry
    return selection


def group_by_setup(trains: list[Trial]) -> dict[str, list[Trial]]:
    groups: dict[str, list[Trial]] = {}
    for t in trains:
        groups.setdefault(setup_key(t.params), []).append(t)
    return groups


def learned_of_selected(spec: SweepSpec, ready: list[Trial], selection: dict[str, Any],
                    records: dict[str, dict[str, Any]]) -> list[Trial]:
    """The learned-attack trials on the trained agents ``ready``: on every one, or on each
    setup's selected agent (``selection``), with the extra values of the ``more_seeds`` rules
    that the finished ``records`` call for (:func:`samdp.deep.sweep.plan.learned_trials`)."""
    if not spec.learned:
        return []
    chosen = ready if spec.learned_on == "all" else [
        t for t in ready if (selection[setup_key(t.params)]["selected"] or {}).get("id") == t.id]
    return [a for t in chosen for a in learned_trials(spec, t, records)]


def possible_learned(spec: SweepSpec, agents: list[Trial]) -> list[Trial]:
    """Every learned-attack trial the spec could run on ``agents`` (all ``more_seeds`` values)."""
    return [a for t in agents for a in learned_trials(spec, t, None, every_extra=True)]

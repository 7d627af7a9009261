"""How far a sweep has come: finished and remaining trials per stage, without running anything."""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from samdp.deep.sweep.plan import (
    Trial,
    attack_trials,
    learned_trials,
)
from samdp.deep.sweep.records import finished_records
from samdp.deep.sweep.setups import (
    group_by_setup,
    is_extra,
    n_learned,
    of_setups,
    plan_trials,
    possible_learned,
    select_setups,
)
from samdp.deep.sweep.spec import SweepSpec

__all__ = ["has_done", "sweep_progress", "called_extras", "remaining_trials"]


def has_done(out: Path, t: Trial) -> bool:
    """Whether trial ``t`` of the sweep in ``out`` has finished (its ``done.json`` is there)."""
    return (out / "trials" / t.id / "done.json").exists()


def sweep_progress(spec: SweepSpec, out_dir: str | Path, only: Sequence[str] | None = None
                   ) -> dict[str, tuple[int, int]]:
    """``{stage: (planned, finished)}`` of the sweep in ``out_dir`` (of the setups matched by
    ``only``, :func:`select_setups`), read from the trial directories without running
    anything. ``learned`` counts the trials planned on the selected agents and the learned-attack
    trials finished on any agent."""
    out = Path(out_dir)
    out, wanted = Path(out), select_setups(spec, only)
    trains, attacks = (of_setups(x, wanted) for x in plan_trials(spec))

    def n_done(trials: list[Trial]) -> int:
        return sum(1 for t in trials if has_done(out, t))

    return {"train": (len(trains), n_done(trains)), "attack": (len(attacks), n_done(attacks)),
            "learned": (n_learned(spec, trains) + len(called_extras(spec, out, trains)),
                        n_done(possible_learned(spec, trains)))}


def called_extras(spec: SweepSpec, out: Path, agents: list[Trial],
                   recorded: Mapping[str, dict[str, Any]] | None = None) -> list[Trial]:
    """The trials of the ``more_seeds`` values that the finished trials in ``out`` (and those
    in ``recorded``, by id) call for on ``agents`` (finished or not), read without running
    anything."""
    extras = []
    for t in agents:
        of_t = [t, *learned_trials(spec, t, None, every_extra=True)]
        recs = {**{x.id: recorded[x.id] for x in of_t if x.id in (recorded or {})},
                **finished_records(out, of_t)}
        extras += [a for a in learned_trials(spec, t, recs) if is_extra(spec, a)]
    return extras


def remaining_trials(spec: SweepSpec, out_dir: str | Path, only: Sequence[str] | None = None,
                     recorded: Mapping[str, dict[str, Any]] | None = None) -> list[Trial]:
    """The trials of the sweep in ``out_dir`` (setups matched by ``only``) that have no
    ``done.json`` yet, read without running anything: training, suite and learned-attack trials
    (for estimating the work left). ``recorded`` (trial id -> record, as :func:`read_results`
    returns them): trials finished elsewhere that count as finished here, e.g. the records a
    sweep is about to adopt (:mod:`samdp.deep.sweep.adopt`).

    The learned attacks run on the agent a setup's selection picks, known only once its suite
    is done: they are returned as stand-ins planned on the setup's first agent (same
    environment, method, attacks and parameters; another trial id where another agent is
    picked), less as many of each attack and parameters as are finished on any of its agents;
    with ``learned_on: all`` they run on every agent and are each agent's own unfinished ones;
    the values of a ``more_seeds`` rule once the finished trials call for them.
    """
    out = Path(out_dir)
    out, wanted = Path(out), select_setups(spec, only)
    trains, attacks = (of_setups(x, wanted) for x in plan_trials(spec))
    recorded = recorded or {}

    def done(t: Trial) -> bool:
        return t.id in recorded or has_done(out, t)

    left = [t for t in (*trains, *attacks) if not done(t)]
    if spec.learned_on == "all":
        left += [a for t in trains for a in attack_trials(spec, t, spec.learned, "learned")
                 if not done(a)]
    else:
        left += _learned_stand_ins(spec, trains, done)
    left += [a for a in called_extras(spec, out, trains, recorded) if not done(a)]
    return left


def _learned_stand_ins(spec: SweepSpec, trains: list[Trial],
                       done: Callable[[Trial], bool]) -> list[Trial]:
    """The unfinished learned trials of each setup, planned on its first agent (the selected
    one is not known yet), less as many of each attack and parameters as ``done`` finds
    finished on any of the setup's agents."""
    def what(a: Trial) -> str:  # a learned trial less its agent
        return json.dumps([a.params["attack"], a.params.get("params")], sort_keys=True)

    left = []
    for agent in (g[0] for g in group_by_setup(trains).values()):
        finished = [what(a) for t in trains if t.params["setup"] == agent.params["setup"]
                    for a in attack_trials(spec, t, spec.learned, "learned") if done(a)]
        for a in attack_trials(spec, agent, spec.learned, "learned"):
            key = what(a)
            if key in finished:
                finished.remove(key)
            else:
                left.append(a)
    return left

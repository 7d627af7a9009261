"""The trials of a sweep spec: their parameters, ids and dependencies.

Trial ids are the first 16 hex digits of the SHA-256 of the canonical JSON of the trial's resolved
parameters (:func:`trial_id`): the same spec always names the same trials, so re-running a sweep
finds the finished ones, and adding seeds or attacks to a spec reuses everything already run.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from typing import Any

from samdp.deep.sweep.kinds import load_kind
from samdp.deep.sweep.spec import GRID_KEY, AttackSpec, OutsideAgent, SweepSpec, product

__all__ = ["SWEEP_FORMAT", "Trial", "canonical_json", "trial_id", "setup_key", "train_trials",
           "outside_trial", "attack_trials", "learned_trials", "more_seed_values", "skipped_attacks"]

#: Version of the trial parameter layout; part of every trial id (bump on a layout change).
SWEEP_FORMAT = "samdp-sweep-1"


def canonical_json(obj: Any) -> str:
    """JSON with sorted keys and no whitespace: the text that trial ids hash."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


def trial_id(params: dict[str, Any]) -> str:
    """Deterministic id of a trial: 16 hex digits of SHA-256 of its canonical parameters."""
    return hashlib.sha256(canonical_json(params).encode()).hexdigest()[:16]



@dataclass(frozen=True)
class Trial:
    """One unit of work.

    Attributes
    ----------
    id : str
        :func:`trial_id` of ``params``.
    stage : str
        ``"train"``, ``"attack"`` (suite on every agent) or ``"learned"`` (selected agents).
    params : dict
        The resolved, JSON-able parameters; the trial's output is a pure function of them (and of
        its dependency's outputs).
    deps : tuple of str
        Ids of trials whose outputs this one reads (an attack reads its agent's trial).
    """

    id: str
    stage: str
    params: dict[str, Any]
    deps: tuple[str, ...] = ()


def setup_key(params: dict[str, Any]) -> str:
    """``"env/method"`` plus ``[k=v,...]`` for a training grid point: one row of the tables."""
    g = params.get("grid_point") or {}
    tail = "[" + ",".join(f"{k}={g[k]}" for k in sorted(g)) + "]" if g else ""
    return f"{params['env']}/{params['method']}{tail}"


def train_trials(spec: SweepSpec) -> list[Trial]:
    """Every training trial of ``spec``, in a deterministic order (env, method, grid, seed)."""
    t = spec.train
    out = []
    for env in t.envs:
        for method in t.methods:
            for point in product(t.grid):
                ovr = {**t.overrides, **t.per_env.get(env, {}), **t.per_method.get(method, {}),
                       **point}
                for seed in t.seeds_for(method):
                    params = {"format": SWEEP_FORMAT, "type": "train", "kind": spec.kind,
                              "env": env, "method": method, "seed": seed,
                              "steps": t.steps_for(method),
                              "overrides": ovr, "grid_point": point,
                              "eval_episodes": t.eval_episodes, "eval_seed": t.eval_seed}
                    params["setup"] = setup_key(params)
                    out.append(Trial(trial_id(params), "train", params))
    return out + [outside_trial(spec, a) for a in t.agents]


def outside_trial(spec: SweepSpec, agent: OutsideAgent) -> Trial:
    """The "training" trial of an agent trained elsewhere: it loads the agent, saves it in the
    trial and measures its natural return. Its id hashes the agent's label, environment and
    parameter digest, not where the file lies (``params["agent_path"]``, left out of the id)."""
    t = spec.train
    params = {"format": SWEEP_FORMAT, "type": "train", "kind": spec.kind, "env": agent.env,
              "method": agent.label, "seed": 0, "steps": 0, "overrides": {}, "grid_point": {},
              "eval_episodes": t.eval_episodes, "eval_seed": t.eval_seed,
              "outside": {"label": agent.label, "digest": agent.digest,
                          "network": agent.network}}
    params["setup"] = setup_key(params)
    return Trial(trial_id(params), "train", {**params, "agent_path": agent.agent})


def attack_trials(spec: SweepSpec, agent: Trial, attacks: tuple[AttackSpec, ...],
                  stage: str, extra: dict[str, tuple[Any, ...]] | None = None) -> list[Trial]:
    """The trials of ``attacks`` on the trained ``agent`` (one per grid point), less those
    :func:`skipped_attacks` names; ``extra``: ``{attack name: values}`` of its ``more_seeds``
    rule to run beside its grid's."""
    env = agent.params["env"]
    skip = skipped_attacks(spec, agent, attacks)
    out = []
    for a in attacks:
        if a.name in skip:
            continue
        points = a.points((extra or {}).get(a.name, ())) if a.split or not a.grid else [
            {**a.params, GRID_KEY: product(a.grid)}]
        for point in points:
            params = {"format": SWEEP_FORMAT, "type": "attack", "kind": spec.kind,
                      "agent": agent.id, "setup": agent.params["setup"], "env": env,
                      "attack": a.name,
                      "eps": spec.eps_for(env), "params": point, "episodes": a.episodes,
                      "steps": a.steps, "seed": spec.attack_seed}
            out.append(Trial(trial_id(params), stage, params, deps=(agent.id,)))
    return out


def more_seed_values(attack: AttackSpec, means: dict[str, float], natural: float | None,
                     trials_of: Any) -> tuple[Any, ...]:
    """The values of ``attack.more_seeds`` that its rule calls for, given the finished trials.

    Values are added one at a time: the next one once every trial planned so far has finished
    and, of the per-value results (each value's lowest mean return over the attack's other grid
    keys), fewer than two are there or the two lowest differ by more than ``gap * |natural|``.

    Parameters
    ----------
    attack : AttackSpec
    means : dict of str -> float
        Mean return of each finished trial, by trial id.
    natural : float or None
        The attacked agent's natural mean return; None (not measured yet): no extra values.
    trials_of : callable
        ``trials_of(extra) -> list[Trial]``: the attack's trials with the extra values
        ``extra`` (a tuple) beside its grid's.
    """
    rule = attack.more_seeds
    if rule is None or natural is None:
        return ()
    chosen: tuple[Any, ...] = ()
    for value in rule.values:
        trials = trials_of(chosen)
        if any(t.id not in means for t in trials):
            break
        per_value: dict[str, float] = {}
        for t in trials:
            k = canonical_json(t.params["params"][rule.key])
            per_value[k] = min(means[t.id], per_value.get(k, means[t.id]))
        low = sorted(per_value.values())
        if len(low) >= 2 and low[1] - low[0] <= rule.gap * abs(natural):
            break
        chosen = (*chosen, value)
    return chosen


def learned_trials(spec: SweepSpec, agent: Trial, records: dict[str, dict[str, Any]] | None,
                   every_extra: bool = False) -> list[Trial]:
    """The learned-attack trials on ``agent``: each attack's grid, plus the values of its
    ``more_seeds`` rule that :func:`more_seed_values` calls for given ``records`` (finished
    trials by id, as ``done.json`` holds them; None: none finished), or all of them with
    ``every_extra`` (every trial the spec could run on ``agent``)."""
    records = records or {}
    means = {k: float(r["result"]["attack"]["mean"]) for k, r in records.items()
             if r.get("params", {}).get("type") == "attack"}
    nat = records.get(agent.id)
    natural = None if nat is None else float(nat["result"]["natural"]["mean"])
    extra: dict[str, tuple[Any, ...]] = {}
    skip = skipped_attacks(spec, agent, spec.learned)
    for a in spec.learned:
        if a.more_seeds is None or a.name in skip:
            continue
        extra[a.name] = a.more_seeds.values if every_extra else more_seed_values(
            a, means, natural, lambda ex, a=a: attack_trials(spec, agent, (a,), "learned",
                                                              {a.name: ex}))
    return attack_trials(spec, agent, spec.learned, "learned", extra)


def skipped_attacks(spec: SweepSpec, agent: Trial,
                    attacks: tuple[AttackSpec, ...]) -> dict[str, str]:
    """``{attack name: why}`` for the attacks of ``attacks`` that would only repeat another of
    them on ``agent`` (the kind's optional ``redundant_attack(train_params, name, names)``; the
    deep kind: a memory-aware attack on an agent without memory, beside its memoryless
    equivalent)."""
    redundant = getattr(load_kind(spec.kind), "redundant_attack", None)
    if redundant is None:
        return {}
    names = tuple(a.name for a in attacks)
    out = {}
    for n in dict.fromkeys(names):
        why = redundant(agent.params, n, names)
        if why:
            out[n] = why
    return out

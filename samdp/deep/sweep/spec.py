"""Sweep specifications: parse and validate a YAML spec, expand it into trials, pick median agents.

A sweep is ``envs x methods x (training grid) x seeds`` agents, each then attacked by a suite of
attacks (each attack possibly over a grid of its hyperparameters); the paper's protocol then picks,
per setup, the agent of median robustness (21 agents per setup in the paper) and attacks it with
the learned attacks. This module is plain Python: a ``kind: deep`` spec's checks import torch only
to compare its config overrides with the trainers' config classes (:mod:`samdp.deep.sweep.kinds`).

Spec format (YAML; every key but ``train.envs/methods/seeds`` optional; with ``train.agents``,
those three may be left out)::

    extends: hopper_v5.yaml       # optional: a base spec (path relative to this file) whose
                                  # keys this one's override (mappings merged key by key, lists
                                  # and values replaced; the base's name and out not inherited)
    name: tiny                    # used for the default output dir runs/sweeps/<name>
    kind: deep                    # "deep" (the library's training and attacks) or a registered kind
    train:
      envs: [Pendulum-v1]
      methods: [ppo, ppo-lstm]
      seeds: [0, 1]               # or {count: 21, start: 0}, or per method:
                                  #   {ppo: [0, 1, 2], default: [0]}
      steps: 512                  # environment steps per agent, or {ppo: 2000000, default: 5000000}
      overrides: {num_steps: 256} # PPOConfig fields, for every agent
      per_method: {ppo-lstm: {bptt_len: 32}}
      per_env: {Hopper-v5: {}}
      grid: {kappa: [0.01, 0.1]}  # product of values; each point is its own setup
      eval_episodes: 5            # natural-return episodes after training
      eval_seed: 0                # episode k starts from reset(seed=eval_seed + k)
      agents:                     # agents trained elsewhere, attacked as they are (no training):
        - published:../agents/model-ppo-hopper.model    # paths relative to the spec's folder
        - {agent: pretrained:hopper-ppo, env: Hopper-v5} # env: default the agent's own
    attacks:
      episodes: 10                # episodes per (agent, attack setting)
      seed: 0                     # attack seed; episode k starts from reset(seed=seed + k)
      eps: 0.075                  # or {Hopper-v5: 0.075, default: 0.05}
      suite:                      # run on every agent
        - random
        - {name: rs, params: {iterations: 30}, grid: {sarsa_eps: [0.02, 0.05], reg: [0.1, 1]}}
        - {name: rs, split: false, grid: {reg: [0.1, 1]}}   # whole grid in one trial
      learned:                    # run only on the selected (median) agent of each setup
        - {name: optimal, steps: 1000000, grid: {policy_lr: [1.0e-4, 3.0e-4]}}
        - {name: paad, steps: 300000, grid: {train_seed: [1, 2]},
           more_seeds: {train_seed: [3, 4], gap: 0.1}}   # seed 3, then 4, each only while
                                  # the two strongest seeds so far differ by more than
                                  # 0.1 x the agent's natural return (MoreSeeds)
    selection:
      by: [random, critic, mad, rs]   # worst mean over these ranks the agents
      learned_on: median              # or "all"

The trials a spec names are expanded by :mod:`samdp.deep.sweep.plan`.
"""

from __future__ import annotations

import itertools
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from samdp.checks import did_you_mean
from samdp.deep.cli_args import load_yaml
from samdp.deep.sweep.kinds import KIND_MODULES, load_kind

__all__ = [
    "OutsideAgent",
    "SpecError",
    "SweepSpec",
    "TrainSpec",
    "AttackSpec",
    "MoreSeeds",
    "load_spec",
    "parse_spec",
]

#: Key of an attack's params that carries a whole grid into one trial (``split: false``).
GRID_KEY = "grid_in_trial"


class SpecError(ValueError):
    """A sweep spec that cannot be run; the message names the file and the key."""


# ---------------------------------------------------------------------------------------------
# spec dataclasses


@dataclass(frozen=True)
class MoreSeeds:
    """Extra values of a seed-like grid key of an attack, run one at a time while the attack's
    results disagree: the learned attacks' return varies a lot with the adversary's training
    seed, so the best of two seeds is a loose bound where the two differ.

    Attributes
    ----------
    key : str
        The attack's grid key the values extend (``train_seed``: the adversary's training seed).
    values : tuple
        The extra values, in the order they are added.
    gap : float
        Add the next value while the two lowest per-value mean returns so far (each the lowest
        over the attack's other grid keys) differ by more than ``gap`` times the absolute
        natural mean return of the attacked agent; stop once they agree, or at the last value.
    """

    key: str
    values: tuple[Any, ...]
    gap: float


@dataclass(frozen=True)
class AttackSpec:
    """One attack of the suite.

    Attributes
    ----------
    name : str
        Attack name (``random``, ``critic``, ``mad``, ``rs``, ``snooping``, ``optimal``, ``paad``).
    params : dict
        Fixed hyperparameters passed to the attack.
    grid : dict of str -> list
        Hyperparameters swept as a product; each point is one trial; the attack's reported
        result on an agent is its strongest (lowest mean return) point, as in the paper.
    episodes : int
        Evaluation episodes per trial.
    steps : int or None
        Adversary training budget in environment steps (learned attacks only).
    learned : bool
        Run only on selected agents (stage "learned") rather than on every agent.
    split : bool
        One trial per grid point (default: parallel, resumable point by point), or the whole grid
        in one trial (``split: false``; lets Robust Sarsa collect its data once for all points).
    more_seeds : MoreSeeds or None
        Values of a grid key added only while the results of the values run so far disagree
        (:func:`samdp.deep.sweep.plan.more_seed_values`).
    """

    name: str
    params: dict[str, Any] = field(default_factory=dict)
    grid: dict[str, list[Any]] = field(default_factory=dict)
    episodes: int = 10
    steps: int | None = None
    learned: bool = False
    split: bool = True
    more_seeds: MoreSeeds | None = None

    def points(self, extra: tuple[Any, ...] = ()) -> list[dict[str, Any]]:
        """The grid's points, each merged over ``params`` (sorted keys, deterministic order);
        with ``extra`` values of ``more_seeds.key`` appended to the grid's."""
        return [{**self.params, **p} for p in product(self.grid_with(extra))]

    def grid_with(self, extra: tuple[Any, ...] = ()) -> dict[str, list[Any]]:
        """The grid, with ``extra`` values of ``more_seeds.key`` appended."""
        if not extra:
            return self.grid
        if self.more_seeds is None or not set(extra) <= set(self.more_seeds.values):
            raise ValueError(f"attack {self.name}: {list(extra)} are not values of its "
                             f"more_seeds rule")
        k = self.more_seeds.key
        return {**self.grid, k: [*self.grid[k], *extra]}


#: the attacks whose worst mean ranks a setup's agents by default (the paper's: random, critic,
#: MAD, Robust Sarsa)
SELECT_BY = ("random", "critic", "mad", "rs")


@dataclass(frozen=True)
class OutsideAgent:
    """An agent of ``train.agents``: trained elsewhere, attacked in the sweep as it is.

    Attributes
    ----------
    agent : str
        What loads it (an ``--agent`` spec: a run folder, ``pretrained:NAME``,
        ``published:PATH``), paths resolved against the spec's folder.
    label : str
        Its name in the sweep's setups (``published:`` + the file's path under
        ``released-agents/`` for the authors' released files; else the spec as written).
    env : str
        The environment its episodes run on.
    network : str
        ``"mlp"`` or ``"lstm"`` (memory-aware attacks run on ``"lstm"`` agents only).
    digest : str
        :func:`samdp.deep.agents.agent.agent_digest` of the loaded agent: with ``label`` and ``env``
        its trials' identity (a moved file keeps its trials, a changed one gets new ones).
    """

    agent: str
    label: str
    env: str
    network: str
    digest: str


@dataclass(frozen=True)
class TrainSpec:
    """Which agents to train.

    Attributes
    ----------
    envs, methods : tuple of str
        Gymnasium ids and training methods (``python -m samdp.deep.train --method``).
    seeds : tuple of int or dict
        Training seeds; one agent per (env, method, grid point, seed). Or per method,
        ``{method: seeds, "default": seeds}`` (the paper's tables run some methods on one seed).
    steps : int or dict
        Environment steps per agent; or per method, ``{method: steps, "default": steps}``
        (the paper trains ATLA longer: 5M agent steps against PPO's 2M).
    overrides, per_method, per_env : dict
        Config overrides: for all agents, per method, per env (later wins: all < env < method <
        grid point).
    grid : dict of str -> list
        Config fields swept as a product; each point is its own setup (e.g. SA-PPO's kappa).
    eval_episodes : int
        Deterministic episodes of the natural (unattacked) evaluation after training.
    eval_seed : int
        Episode ``k`` of the natural evaluation starts from ``reset(seed=eval_seed + k)``; the
        attack evaluations use ``attacks.seed`` the same way (both 0 by default: same states).
    agents : tuple of OutsideAgent
        Agents trained elsewhere (``train.agents``), each attacked as it is, one setup each.
    """

    envs: tuple[str, ...]
    methods: tuple[str, ...]
    seeds: tuple[int, ...] | dict[str, tuple[int, ...]]
    steps: int | dict[str, int] = 2_000_000
    overrides: dict[str, Any] = field(default_factory=dict)
    per_method: dict[str, dict[str, Any]] = field(default_factory=dict)
    per_env: dict[str, dict[str, Any]] = field(default_factory=dict)
    grid: dict[str, list[Any]] = field(default_factory=dict)
    eval_episodes: int = 10
    eval_seed: int = 0
    agents: tuple[OutsideAgent, ...] = ()

    def all_envs(self) -> tuple[str, ...]:
        """``envs`` and the environments of ``agents``, in order, each once."""
        return tuple(dict.fromkeys((*self.envs, *(a.env for a in self.agents))))

    def steps_for(self, method: str) -> int:
        """Training steps of ``method``."""
        if isinstance(self.steps, int):
            return self.steps
        return self.steps.get(method, self.steps.get("default", 2_000_000))

    def seeds_for(self, method: str) -> tuple[int, ...]:
        """Training seeds of ``method``."""
        if isinstance(self.seeds, tuple):
            return self.seeds
        return self.seeds.get(method, self.seeds.get("default", ()))


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep.

    Attributes
    ----------
    name : str
        Sweep name; the default output directory is ``runs/sweeps/<name>``.
    kind : str
        ``"deep"`` (real training and attacks) or a kind registered with
        :func:`samdp.deep.sweep.kinds.register_kind`.
    train : TrainSpec
    suite : tuple of AttackSpec
        Attacks run on every trained agent.
    learned : tuple of AttackSpec
        Attacks run on the selected agents only.
    eps : dict of str -> float
        l_inf radius per env id (normalised units); key ``"default"`` for the others.
    attack_seed : int
        Seed of the attack evaluations.
    select_by : tuple of str
        Attacks whose worst mean ranks the agents (paper: random, critic, MAD, RS).
    learned_on : str
        ``"median"`` (paper) or ``"all"``.
    out : str or None
        Output directory from the spec (the CLI's ``--out`` wins).
    source : str
        Where the spec came from (for messages).
    """

    name: str
    kind: str
    train: TrainSpec
    suite: tuple[AttackSpec, ...] = ()
    learned: tuple[AttackSpec, ...] = ()
    eps: dict[str, float] = field(default_factory=dict)
    attack_seed: int = 0
    select_by: tuple[str, ...] = SELECT_BY
    learned_on: str = "median"
    out: str | None = None
    source: str = "<spec>"

    def eps_for(self, env_id: str) -> float:
        """The attack radius for ``env_id`` (normalised units)."""
        if env_id in self.eps:
            return self.eps[env_id]
        if "default" in self.eps:
            return self.eps["default"]
        raise SpecError(f"{self.source}: attacks.eps has no radius for {env_id}")

    def to_dict(self) -> dict[str, Any]:
        import dataclasses

        d = dataclasses.asdict(self)
        d.pop("source")
        return d


# ---------------------------------------------------------------------------------------------
# parsing


def product(grid: dict[str, list[Any]]) -> list[dict[str, Any]]:
    keys = sorted(grid)
    return [dict(zip(keys, vals, strict=True))
            for vals in itertools.product(*(grid[k] for k in keys))]


def _check_keys(d: dict, allowed: list[str], where: str) -> None:
    for k in d:
        if k not in allowed:
            raise SpecError(f"{where}: unknown key {k!r}{did_you_mean(k, allowed, 2)} "
                            f"(allowed: {', '.join(allowed)})")


_FLOAT_LIKE = re.compile(r"^[-+]?(\d+\.?\d*|\.\d+)[eE][-+]?\d+$")


def _no_float_strings(v: Any, where: str) -> None:
    """A number in quotes (``"1e-4"``) is a string, which an attack's setting would refuse only in
    a worker: catch it here. (Unquoted, :func:`load_spec` reads ``1e-4`` as a number.)"""
    if isinstance(v, str) and _FLOAT_LIKE.match(v):
        raise SpecError(f"{where}: {v!r} is a string; write the number without quotes")
    if isinstance(v, dict):
        for k, x in v.items():
            _no_float_strings(x, f"{where}.{k}")
    if isinstance(v, list):
        for x in v:
            _no_float_strings(x, where)


def _mapping(v: Any, where: str) -> dict:
    if v is None:
        return {}
    if not isinstance(v, dict):
        raise SpecError(f"{where} must be a mapping (key: value), got {type(v).__name__}")
    _no_float_strings(v, where)
    return dict(v)


def _str_list(v: Any, where: str) -> tuple[str, ...]:
    if isinstance(v, str):
        v = [v]
    if not isinstance(v, list) or not v or not all(isinstance(x, str) for x in v):
        raise SpecError(f"{where} must be a non-empty list of names, got {v!r}")
    if len(set(v)) != len(v):
        raise SpecError(f"{where} lists a name twice: {v}")
    return tuple(v)


def _pos_int(v: Any, where: str) -> int:
    if isinstance(v, float) and v.is_integer():
        v = int(v)
    if isinstance(v, bool) or not isinstance(v, int) or v < 1:
        raise SpecError(f"{where} must be a positive integer, got {v!r}")
    return v


def _per_method(v: dict, methods: tuple[str, ...], where: str, what: str,
                parse: Any) -> dict[str, Any]:
    """``{method: value, "default": value}``, every method covered, each value by ``parse``."""
    for k in v:
        if k != "default" and k not in methods:
            raise SpecError(f"{where}.{k}: not one of train.methods {list(methods)} "
                            f"(or 'default')")
    missing = [m for m in methods if m not in v]
    if missing and "default" not in v:
        raise SpecError(f"{where} has no {what} for {missing} (add them or 'default')")
    return {k: parse(x, f"{where}.{k}") for k, x in v.items()}


def _steps(v: Any, methods: tuple[str, ...], where: str) -> int | dict[str, int]:
    if not isinstance(v, dict):
        return _pos_int(v, where)
    return _per_method(v, methods, where, "steps", _pos_int)


def _int(v: Any, where: str) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise SpecError(f"{where} must be an integer, got {v!r}")
    return v


def _grid(v: Any, where: str) -> dict[str, list[Any]]:
    g = _mapping(v, where)
    for k, vals in g.items():
        if not isinstance(vals, list) or not vals:
            raise SpecError(f"{where}.{k} must be a non-empty list of values, got {vals!r}")
    return g


def _method_seeds(v: Any, methods: tuple[str, ...],
                  where: str) -> tuple[int, ...] | dict[str, tuple[int, ...]]:
    """``train.seeds``: one seed list for every method, or ``{method: seeds, "default": seeds}``
    (a mapping whose keys are not ``count``/``start``)."""
    if not isinstance(v, dict) or set(v) <= {"count", "start"}:
        return _seeds(v, where)
    return _per_method(v, methods, where, "seeds", _seeds)


def _seeds(v: Any, where: str) -> tuple[int, ...]:
    if isinstance(v, dict):
        _check_keys(v, ["count", "start"], where)
        start = v.get("start", 0)
        if isinstance(start, bool) or not isinstance(start, int):
            raise SpecError(f"{where}.start must be an integer, got {start!r}")
        return tuple(range(start, start + _pos_int(v.get("count"), f"{where}.count")))
    if isinstance(v, int) and not isinstance(v, bool):
        v = [v]
    if not isinstance(v, list) or not v or not all(
            isinstance(s, int) and not isinstance(s, bool) for s in v):
        raise SpecError(f"{where} must be a list of integers or {{count: N, start: S}}, got {v!r}")
    if len(set(v)) != len(v):
        raise SpecError(f"{where} lists a seed twice: {v}")
    return tuple(v)


def _attack(entry: Any, where: str, known: tuple[str, ...], default_episodes: int,
            learned: bool) -> AttackSpec:
    if isinstance(entry, str):
        entry = {"name": entry}
    if not isinstance(entry, dict):
        raise SpecError(f"{where} must be an attack name or a mapping with 'name', got {entry!r}")
    _check_keys(entry, ["name", "params", "grid", "episodes", "steps", "split", "more_seeds"],
                where)
    split = entry.get("split", True)
    if not isinstance(split, bool):
        raise SpecError(f"{where}.split must be true or false, got {split!r}")
    grid = _grid(entry.get("grid"), f"{where}.grid")
    name = entry.get("name")
    if name not in known:
        raise SpecError(f"{where}: unknown attack {name!r}{did_you_mean(name, known, 2)} "
                        f"(known: {', '.join(known)})")
    steps = entry.get("steps")
    more = entry.get("more_seeds")
    return AttackSpec(name=name, params=_mapping(entry.get("params"), f"{where}.params"),
                      grid=grid,
                      episodes=_pos_int(entry.get("episodes", default_episodes),
                                        f"{where}.episodes"),
                      steps=None if steps is None else _pos_int(steps, f"{where}.steps"),
                      learned=learned, split=split,
                      more_seeds=None if more is None else _more_seeds(
                          more, grid, split, f"{where}.more_seeds"))


def _more_seeds(v: Any, grid: dict[str, list[Any]], split: bool, where: str) -> MoreSeeds:
    """``more_seeds: {KEY: [values], gap: G}``: KEY one of the attack's grid keys."""
    m = _mapping(v, where)
    keys = [k for k in m if k != "gap"]
    if len(keys) != 1 or "gap" not in m:
        raise SpecError(f"{where} must be {{KEY: [values], gap: G}} with KEY one of the "
                        f"attack's grid keys {sorted(grid)}, got {v!r}")
    key = keys[0]
    if key not in grid:
        raise SpecError(f"{where}: {key!r} is not a key of the attack's grid {sorted(grid)}")
    if not split:
        raise SpecError(f"{where}: needs one trial per grid point (split: true)")
    values = _grid({key: m[key]}, where)[key]
    if len(set(map(repr, values))) != len(values) or set(map(repr, values)) & set(
            map(repr, grid[key])):
        raise SpecError(f"{where}.{key}: {values} repeats a value (the grid has {grid[key]})")
    gap = m["gap"]
    if isinstance(gap, bool) or not isinstance(gap, int | float) or not math.isfinite(gap) \
            or gap <= 0:
        raise SpecError(f"{where}.gap must be a positive number (a fraction of the natural "
                        f"return), got {gap!r}")
    return MoreSeeds(key=key, values=tuple(values), gap=float(gap))


def parse_spec(d: Any, source: str = "<spec>") -> SweepSpec:
    """Validate a spec mapping (as loaded from YAML) into a :class:`SweepSpec`.

    Raises
    ------
    SpecError
        Naming ``source`` and the offending key: unknown keys (with close matches), unknown
        methods, environments or attacks, non-positive counts, malformed grids.
    """
    w = source
    if not isinstance(d, dict):
        raise SpecError(f"{w}: a sweep spec must be a mapping with at least 'train', "
                        f"got {type(d).__name__}")
    _check_keys(d, ["name", "kind", "out", "train", "attacks", "selection"], w)
    kind = d.get("kind", "deep")
    if kind not in KIND_MODULES:
        raise SpecError(f"{w}: kind must be one of {', '.join(sorted(KIND_MODULES))}, "
                        f"got {kind!r}")
    kind_mod = load_kind(kind)
    name = d.get("name", Path(source).stem if source != "<spec>" else "sweep")
    if not isinstance(name, str) or not name or "/" in name:
        raise SpecError(f"{w}: name must be a non-empty string without '/', got {name!r}")

    t = _mapping(d.get("train"), f"{w}: train")
    if not t:
        raise SpecError(f"{w}: 'train' is required (envs, methods, seeds)")
    _check_keys(t, ["envs", "methods", "seeds", "steps", "overrides", "per_method", "per_env",
                    "grid", "eval_episodes", "eval_seed", "agents"], f"{w}: train")
    agents = _outside_agents(t.get("agents"), kind_mod, Path(source).parent
                             if source != "<spec>" else Path.cwd(), f"{w}: train.agents")
    if not agents or any(k in t for k in ("envs", "methods", "seeds")):
        for req in ("envs", "methods", "seeds"):
            if req not in t:
                raise SpecError(f"{w}: train.{req} is required"
                                + (" (with train.methods)" if agents else ""))
    envs = _str_list(t["envs"], f"{w}: train.envs") if "envs" in t else ()
    methods = _str_list(t["methods"], f"{w}: train.methods") if "methods" in t else ()
    kind_mod.check_envs(envs, f"{w}: train.envs")
    known_m = kind_mod.known_methods()
    if known_m is not None:
        for m in methods:
            if m not in known_m:
                raise SpecError(f"{w}: train.methods: unknown method {m!r}"
                                f"{did_you_mean(m, known_m, 2)} "
                                f"(known: {', '.join(known_m)})")
    per_method = _mapping(t.get("per_method"), f"{w}: train.per_method")
    per_env = _mapping(t.get("per_env"), f"{w}: train.per_env")
    for k, v in per_method.items():
        if k not in methods:
            raise SpecError(f"{w}: train.per_method.{k}: not one of train.methods {list(methods)}")
        kind_mod.check_overrides((k,), _mapping(v, f"{w}: train.per_method.{k}"),
                         f"{w}: train.per_method.{k}")
    for k, v in per_env.items():
        if k not in envs:
            raise SpecError(f"{w}: train.per_env.{k}: not one of train.envs {list(envs)}")
        kind_mod.check_overrides(methods, _mapping(v, f"{w}: train.per_env.{k}"),
                         f"{w}: train.per_env.{k}")
    overrides = _mapping(t.get("overrides"), f"{w}: train.overrides")
    grid = _grid(t.get("grid"), f"{w}: train.grid")
    kind_mod.check_overrides(methods, overrides, f"{w}: train.overrides")
    for k, values in grid.items():
        for v in values:
            kind_mod.check_overrides(methods, {k: v}, f"{w}: train.grid.{k}")
    for k in ("env_id", "method", "seed", "total_steps"):
        if k in overrides or k in grid:
            raise SpecError(f"{w}: train: set {k!r} through train.envs/methods/seeds/steps, "
                            f"not as an override")
    train = TrainSpec(envs=envs, methods=methods, agents=agents,
                      seeds=_method_seeds(t["seeds"], methods, f"{w}: train.seeds")
                      if "seeds" in t else (),
                      steps=_steps(t.get("steps", 2_000_000), methods, f"{w}: train.steps"),
                      overrides=overrides, per_method={k: dict(v) for k, v in per_method.items()},
                      per_env={k: dict(v) for k, v in per_env.items()}, grid=grid,
                      eval_episodes=_pos_int(t.get("eval_episodes", 10),
                                             f"{w}: train.eval_episodes"),
                      eval_seed=_int(t.get("eval_seed", 0), f"{w}: train.eval_seed"))

    a = _mapping(d.get("attacks"), f"{w}: attacks")
    _check_keys(a, ["episodes", "eps", "seed", "suite", "learned"], f"{w}: attacks")
    episodes = _pos_int(a.get("episodes", 10), f"{w}: attacks.episodes")
    known_a = kind_mod.known_attacks()
    suite_raw, learned_raw = a.get("suite") or [], a.get("learned") or []
    for key, raw in (("suite", suite_raw), ("learned", learned_raw)):
        if not isinstance(raw, list):
            raise SpecError(f"{w}: attacks.{key} must be a list of attacks, got {raw!r}")
    suite = tuple(_attack(e, f"{w}: attacks.suite[{i}]", known_a, episodes, False)
                  for i, e in enumerate(suite_raw))
    learned = tuple(_attack(e, f"{w}: attacks.learned[{i}]", known_a, episodes, True)
                    for i, e in enumerate(learned_raw))
    eps_raw = a.get("eps")
    if eps_raw is None:
        eps: dict[str, float] = {}
    elif isinstance(eps_raw, dict):
        eps = {}
        for k, v in eps_raw.items():
            if k != "default" and k not in train.all_envs():
                raise SpecError(f"{w}: attacks.eps.{k}: not one of the sweep's environments "
                                f"{list(train.all_envs())} (or 'default')")
            eps[k] = _eps(v, f"{w}: attacks.eps.{k}")
    else:
        eps = {"default": _eps(eps_raw, f"{w}: attacks.eps")}
    seed = _int(a.get("seed", 0), f"{w}: attacks.seed")

    s = _mapping(d.get("selection"), f"{w}: selection")
    _check_keys(s, ["by", "learned_on"], f"{w}: selection")
    by = _str_list(s.get("by", list(SELECT_BY)), f"{w}: selection.by")
    learned_on = s.get("learned_on", "median")
    if learned_on not in ("median", "all"):
        raise SpecError(f"{w}: selection.learned_on must be 'median' or 'all', got {learned_on!r}")
    suite_names = {x.name for x in suite}
    if learned and not suite_names & set(by):
        raise SpecError(f"{w}: attacks.learned needs selected agents, but none of selection.by "
                        f"{list(by)} is in attacks.suite {sorted(suite_names)}")
    out = d.get("out")
    if out is not None and not isinstance(out, str):
        raise SpecError(f"{w}: out must be a path string, got {out!r}")
    if suite or learned:
        for e in train.all_envs():
            if e not in eps and "default" not in eps:
                eps[e] = _paper_eps(kind, e, w)
    spec = SweepSpec(name=name, kind=kind, train=train, suite=suite, learned=learned, eps=eps,
                     attack_seed=seed, select_by=by, learned_on=learned_on, out=out, source=source)
    return spec


def _outside_agents(v: Any, kind_mod: Any, base: Path, where: str) -> tuple[OutsideAgent, ...]:
    """``train.agents``: each entry ``SPEC`` or ``{agent: SPEC, env: ENV_ID}``, loaded once here
    by the kind's ``outside_agent(spec, env, where)`` (which names the file at fault)."""
    if v is None:
        return ()
    if not isinstance(v, list) or not v:
        raise SpecError(f"{where} must be a non-empty list of agents, got {v!r}")
    describe = getattr(kind_mod, "outside_agent", None)
    if describe is None:
        raise SpecError(f"{where}: this sweep kind attacks only the agents it trains")
    out: list[OutsideAgent] = []
    for i, e in enumerate(v):
        w = f"{where}[{i}]"
        if isinstance(e, dict):
            _check_keys(e, ["agent", "env"], w)
            spec, env = e.get("agent"), e.get("env")
        else:
            spec, env = e, None
        if not isinstance(spec, str) or not spec:
            raise SpecError(f"{w}: an agent is a string (a run folder, pretrained:NAME, "
                            f"published:PATH), got {spec!r}")
        if env is not None and (not isinstance(env, str) or not env):
            raise SpecError(f"{w}.env must be an environment id, got {env!r}")
        a = OutsideAgent(**describe(_resolve_agent(spec, base), spec, env, w))
        if any((b.label, b.env) == (a.label, a.env) for b in out):
            raise SpecError(f"{w}: {a.label} on {a.env} is listed twice")
        out.append(a)
    return tuple(out)


def _resolve_agent(spec: str, base: Path) -> str:
    """``spec`` with a relative file path resolved against ``base`` (the spec's folder)."""
    prefix, sep, rest = spec.partition(":")
    if sep and prefix == "pretrained":
        return spec
    if sep and prefix == "published":
        return f"published:{(base / rest).resolve()}"
    return str((base / spec).resolve())


def _paper_eps(kind: str, env_id: str, where: str) -> float:
    """The kind's default radius for ``env_id`` when the spec gives none."""
    fn = getattr(load_kind(kind), "paper_eps", None)
    if fn is None:
        raise SpecError(f"{where}: attacks.eps has no radius for {env_id} (add it or 'default')")
    return fn(env_id, where)


def _eps(v: Any, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v < 0:
        raise SpecError(f"{where} must be a non-negative number (normalised units), got {v!r}")
    return float(v)


def load_spec(path: str | Path) -> SweepSpec:
    """Read and validate a YAML (or JSON) sweep spec; :class:`SpecError` on any problem.

    Numbers like ``1e-4`` are read as numbers (:func:`samdp.deep.cli_args.load_yaml`).
    """
    p = Path(path)
    return parse_spec(_load_mapping(p, ()), source=str(p))


def _load_mapping(p: Path, chain: tuple[Path, ...]) -> Any:
    """The spec in ``p`` with its ``extends`` base (recursively) merged under it."""
    if not p.exists():
        raise SpecError(f"sweep spec {p} does not exist"
                        + (f" (extended by {chain[-1]})" if chain else ""))
    try:
        d = load_yaml(p.read_text())
    except ValueError as e:
        raise SpecError(f"{p}: {e}") from None
    if not isinstance(d, dict) or "extends" not in d:
        return d
    base_file = d.pop("extends")
    if not isinstance(base_file, str) or not base_file:
        raise SpecError(f"{p}: extends must name a spec file, got {base_file!r}")
    base_path = (p.parent / base_file).resolve()
    if base_path in chain or base_path == p.resolve():
        raise SpecError(f"{p}: extends {base_file!r} makes a cycle")
    base = _load_mapping(base_path, (*chain, p.resolve()))
    if not isinstance(base, dict):
        raise SpecError(f"{base_path} (extended by {p}): not a mapping")
    base = {k: v for k, v in base.items() if k not in ("name", "out")}  # the base's own
    return _merged(base, d)


def _merged(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """``over`` on top of ``base``: mappings merge key by key, anything else replaces."""
    out = dict(base)
    for k, v in over.items():
        out[k] = (_merged(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict)
                  else v)
    return out

"""Sweep specifications: the format of a YAML spec and the frozen dataclasses it is read into.

A sweep is ``envs x methods x (training grid) x seeds`` agents, each then attacked by a suite of
attacks (each attack possibly over a grid of its hyperparameters); the paper's protocol then picks,
per setup, the agent of median robustness (21 agents per setup in the paper) and attacks it with
the learned attacks. This module is plain Python: a ``kind: deep`` spec's checks import torch only
to compare its config overrides with the trainers' config classes (:mod:`samdp.deep.sweep.kinds`).

Spec format (YAML; every key but ``train.envs/methods/seeds`` optional; with ``train.agents``,
those three may be left out)::

    extends: hopper_v5.yaml       # optional: a base spec (path relative to this file) whose
                                  # keys this one's override (mappings merged key by key, lists
                                  # and values replaced; the base's name and out not inherited),
                                  # or a list of them, each merged over the ones before it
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
      learned_on: median              # or "all": every agent under the learned attacks too,
                                      # and, once all are done, the median by the full suite
                                      # (then the suite may be empty: learned attacks only)

The trials a spec names are expanded by :mod:`samdp.deep.sweep.plan`.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import Any

__all__ = ["GRID_KEY", "SpecError", "MoreSeeds", "AttackSpec", "SELECT_BY", "OutsideAgent", "TrainSpec",
           "SweepSpec", "product"]


#: Key of an attack's params that carries a whole grid into one trial (``split: false``).
GRID_KEY = "grid_in_trial"


class SpecError(ValueError):
    """A sweep spec that cannot be run; the message names the file and the key."""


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
        ``"median"`` (paper: the learned attacks on the selected agent) or ``"all"`` (on every
        agent; the summary then selects the median by the worst case over the full suite once
        every agent has finished, :func:`samdp.deep.sweep.summary.full_suite_ranking`).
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


def product(grid: dict[str, list[Any]]) -> list[dict[str, Any]]:
    keys = sorted(grid)
    return [dict(zip(keys, vals, strict=True))
            for vals in itertools.product(*(grid[k] for k in keys))]

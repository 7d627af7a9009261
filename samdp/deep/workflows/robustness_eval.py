"""One call for a worst-case number of any policy: :func:`evaluate_robustness`.

The paper's protocol (:mod:`samdp.deep.workflows.attack_suite`): natural episodes, then every attack (the
learned ones train their adversary, imitator or Q function against this very victim), the same
initial states for every column, and the worst (lowest-mean) attack. The policy may be anything
:func:`samdp.deep.agents.adapters.as_victim` accepts: a Stable-Baselines3 model, a torch module, a plain
callable (black-box attacks only), or our own agent.

The suite is :func:`samdp.deep.workflows.attack_suite.run_attack_suite`, the attacks those of
:data:`samdp.deep.attacks.REGISTRY` (each entry's ``needs`` says what it asks of a victim).
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from samdp.deep.agents.adapters import as_victim
from samdp.deep.agents.outside import eps_sentence, victim_record
from samdp.deep.attacks.capabilities import capabilities_of, require, supported_attacks
from samdp.deep.workflows.attack_run import AttackResult
from samdp.deep.workflows.attack_suite import SuiteResult
from samdp.deep.workflows.episodes import EVAL_SEED

__all__ = ["RobustnessResult", "evaluate_robustness", "run_robustness", "plan_attacks",
           "resolve_eps", "build_named_attack"]

Log = Callable[[str], None]


@dataclass(frozen=True)
class RobustnessResult:
    """What :func:`evaluate_robustness` found: the attack suite's fields (``natural``,
    ``attacks``, ``worst``, as :class:`~samdp.deep.workflows.attack_suite.SuiteResult`), what was
    attacked and what was left out.

    Attributes
    ----------
    natural : AttackResult
        The natural episodes.
    attacks : dict
        Attack name -> :class:`~samdp.deep.workflows.attack_run.AttackResult`, in the order run.
    worst : str
        The attack of lowest mean return.
    victim : dict
        ``source``, ``eps_units`` (the units of ``eps``: ``"normalised"`` or ``"raw"``),
        ``normalization`` and ``capabilities`` of the attacked policy.
    skipped : dict
        Attack name -> why it did not run (``attacks="all"`` on a victim lacking what it needs).
    env_id : str
        Where the episodes ran.
    agent_env_id : str or None
        Where our agent was trained (None for an outside policy).
    """

    natural: AttackResult
    attacks: dict[str, AttackResult]
    worst: str
    victim: dict[str, Any] = field(default_factory=dict)
    skipped: dict[str, str] = field(default_factory=dict)
    env_id: str = ""
    agent_env_id: str | None = None

    @property
    def suite(self) -> SuiteResult:
        """The attack suite's part (what the table formatters read)."""
        return SuiteResult(self.natural, self.attacks, self.worst)

    def to_json(self) -> dict[str, Any]:
        """The JSON of ``python -m samdp.deep.evaluate --attacks ... --out``."""
        return {**self.suite.to_json(), "victim": self.victim, "skipped": self.skipped,
                "env_id": self.env_id, "agent_env_id": self.agent_env_id}

    def __repr__(self) -> str:
        return repr(self.suite).replace("SuiteResult(", "RobustnessResult(", 1)


def _stderr(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def resolve_eps(victim: Any, eps: float | None) -> float:
    """``eps`` as given, else the environment's default (normalised units, ATLA paper Table 1).

    A victim without observation normalisation has ``eps`` in raw units, where those defaults mean
    nothing: ``ValueError`` asking for an explicit ``eps``.
    """
    from samdp.deep.attacks import default_eps

    if eps is not None:
        return float(eps)
    if getattr(victim, "eps_units", "normalised") == "raw":
        raise ValueError("this victim has no observation normalisation, so eps is in raw "
                         "observation units and the per-environment defaults (normalised units) "
                         "do not apply: pass eps explicitly (or give the policy's normalisation "
                         "statistics, e.g. its VecNormalize file)")
    return default_eps(victim.meta.get("env_id", ""))


def build_named_attack(name: str, victim: Any, eps: float, seed: int = 0,
                       steps: int | None = None, log: Log | None = None) -> Any:
    """Attack ``name`` against ``victim`` (learned ones trained first, ``steps`` their budget):
    :func:`samdp.deep.workflows.attack_run.build_attack`, which refuses a victim lacking what it needs."""
    from samdp.deep.workflows.attack_run import build_attack

    return build_attack(name, victim, eps, seed=seed, steps=steps, log=log or (lambda m: None))


def plan_attacks(victim: Any, attacks: str | Sequence[str]) -> tuple[list[str], dict[str, str]]:
    """The attacks to run on ``victim`` and those skipped, ``{name: reason}``.

    ``"all"`` keeps the attacks the victim supports and skips the others, and on a victim without
    recurrent state skips the memory-aware variants that equal their base attack there
    (``AttackEntry.memoryless_equivalent``); an explicit name the victim cannot support raises
    :class:`~samdp.deep.attacks.capabilities.MissingCapability`.
    """
    from samdp.deep.attacks import get_attack, parse_attacks

    names = parse_attacks(attacks)
    skipped: dict[str, str] = {}
    if isinstance(attacks, str) and attacks.strip() == "all":
        ok = supported_attacks(victim)
        for n in names:
            if n not in ok:
                try:
                    require(victim, n)
                except ValueError as e:
                    skipped[n] = str(e)
        names = [n for n in names if n in ok]
        if not capabilities_of(victim).recurrent:
            for n in list(names):
                base = get_attack(n).memoryless_equivalent
                if base in names:
                    skipped[n] = (f"attack {n!r} equals {base!r} on a victim without memory "
                                  f"(run by name to train it anyway)")
                    names.remove(n)
    for n in names:
        require(victim, n)
    return names, skipped


def run_robustness(policy: Any, attacks: str | Sequence[str] = "all", episodes: int = 50,
                   eps: float | None = None, *, env_id: str | None = None,
                   vecnormalize: Any = None, seed: int = EVAL_SEED, steps: int | None = None,
                   grid: bool = False, out_dir: str | Path | None = None,
                   log: Log | None = _stderr, progress: bool | Callable[[dict], None] = False,
                   overrides: dict[str, dict] | None = None, allow_other_env: bool = False,
                   label: str = "the agent", overwrite: bool = False) -> RobustnessResult:
    """:func:`evaluate_robustness` with a ``progress`` bar and a ``label`` for messages: the
    shared core of the function and of ``python -m samdp.deep.evaluate``. Every value is checked
    before any work; an ``env_id`` other than the one our agent records is refused unless
    ``allow_other_env`` (:func:`samdp.deep.envs.agent_env.scoring_env`, ``label`` names the agent
    in its message)."""
    from samdp.checks import check_values
    from samdp.deep.agents.outside import AgentVictim
    from samdp.deep.envs.agent_env import recorded_env, scoring_env

    check_values({"episodes": episodes, "eps": eps, "seed": seed, "steps": steps})
    victim = as_victim(policy, env_id, vecnormalize=vecnormalize)
    trained_on = recorded_env(victim)
    env = scoring_env(victim, env_id, allow_other_env, label=label)
    if trained_on and victim.meta.get("env_id") != env:
        victim = AgentVictim(victim, env)
    log = log or (lambda m: None)
    names, skipped = plan_attacks(victim, attacks)
    e = resolve_eps(victim, eps)
    log(f"{eps_sentence(victim)}: eps = {e:g}")
    for n, why in skipped.items():
        log(f"skipping {n}: {why}")
    from samdp.deep.workflows.attack_suite import run_attack_suite

    suite = run_attack_suite(victim, names, episodes=episodes, eps=e, seed=seed, steps=steps,
                             grid=grid, out_dir=out_dir, log=log, progress=progress,
                             overrides=overrides, overwrite=overwrite)
    return RobustnessResult(suite.natural, suite.attacks, suite.worst,
                            victim_record(victim)["victim"], skipped, env, trained_on)


def evaluate_robustness(policy: Any, env_id: str | None = None,
                        attacks: str | Sequence[str] = "all", episodes: int = 50,
                        eps: float | None = None, *, vecnormalize: Any = None,
                        seed: int = EVAL_SEED, steps: int | None = None, grid: bool = False,
                        out_dir: str | Path | None = None, log: Log | None = _stderr,
                        overrides: dict[str, dict] | None = None,
                        allow_other_env: bool = False,
                        overwrite: bool = False) -> RobustnessResult:
    """Natural and attacked returns of ``policy`` on ``env_id``, and the worst attack.

    Parameters
    ----------
    policy : Agent, SB3 model, torch.nn.Module, callable, victim or spec string
        See :func:`samdp.deep.agents.adapters.as_victim`.
    env_id : str, optional
        Gymnasium id (required for outside policies; default: our agent's).
    attacks : "all" or names
        ``"all"``: every attack the victim supports (the others are listed in ``skipped`` with
        the reason); an explicit name the victim cannot support raises ``ValueError``.
    episodes : int
        Deterministic episodes per column (paper: 50); episode ``k`` resets with ``seed + k``.
    eps : float, optional
        l_inf radius in the units the victim's attacks perturb (``result.victim["eps_units"]``):
        normalised when it standardises observations, else raw (then ``eps`` is required).
        Default: the environment's (e.g. Hopper 0.075).
    vecnormalize : VecNormalize or path, optional
        An SB3 model's observation statistics.
    seed, steps, grid, out_dir, overrides, overwrite
        As :func:`samdp.deep.workflows.attack_suite.run_attack_suite` (``steps``: training budget of the
        learned attacks; default 1M adversary steps; a non-empty ``out_dir`` is refused unless
        ``overwrite``, which sets it aside).
    allow_other_env : bool
        Score our agent on an ``env_id`` other than the one it was trained on.
    log : callable or None
        Progress lines (default: standard error); the ``eps`` units line is its first.

    Returns
    -------
    RobustnessResult
        ``natural``, ``attacks`` (name -> :class:`~samdp.deep.workflows.attack_run.AttackResult`
        with ``mean``, ``std``, ``min``, ``max``, ``episodes``, ...), ``worst``, ``victim``
        (source, ``eps_units``, capabilities) and ``skipped``; ``to_json()`` is the JSON of
        ``python -m samdp.deep.evaluate --attacks ... --out``.
    """
    return run_robustness(policy, attacks, episodes, eps, env_id=env_id,
                          vecnormalize=vecnormalize, seed=seed, steps=steps, grid=grid,
                          out_dir=out_dir, log=log, overrides=overrides,
                          allow_other_env=allow_other_env, overwrite=overwrite)

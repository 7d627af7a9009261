"""``optimal``: the paper's learned adversary (ATLA paper, Algorithm 1), trained with our PPO.

Training: :func:`train_adversary` builds an :class:`~.adversary_env.AdversaryEnv` (observation =
the victim's clean normalised state, action ``a`` with ``s_hat = s + eps * hardtanh(a)``, reward
``-r``) and runs :class:`samdp.deep.engine.ppo.PPOTrainer` on it, with the network family of the victim
(MLP victim -> MLP adversary, LSTM -> LSTM), initial std 1, and by default the base learning
rates of :func:`victim_lrs` (below). The adversary is a :class:`samdp.deep.agents.agent.Agent` (with
its own observation normaliser, which PPO fits on the adversary's inputs).

Black box and white box against a victim with memory. By default an LSTM victim's adversary sees
the clean state only and is an LSTM itself (the paper's black-box adversary: it must infer the
victim's memory from the states it has seen). With ``observe_memory=True`` (the
``optimal-memory`` attack, or ``--set observe_memory=true`` on ``optimal``) it observes the clean
state AND the victim's LSTM state (h, c) before the victim consumes this step's perturbed
observation (:func:`~.victims.memory_view`): the Markov state of the adversary's MDP for a victim
with memory (Lemma 1 applied to the victim as a finite-state controller). An MLP over that pair
is then enough, so the adversary is an MLP of two layers of the victim's LSTM width, trained with
minibatched PPO; at test time :class:`OptimalAttack` mirrors the victim's recurrent state to feed
it. Against a memoryless (MLP) victim the option changes nothing.

Test time (:class:`OptimalAttack`): the adversary's MEAN action, ``s_hat = s + eps * hardtanh(mu)``.
Difference from the reference (a flaw there): an LSTM adversary's hidden state is reset at every
episode start (``reset``); the reference never reset it between test episodes.

The paper's grid (appendix "Hyperparameter for the learning-based optimal attack"): policy and value
learning rates from 0.3x to 3x a base rate, annealing on/off, entropy 0 or 0.003, PPO clip; the
reported attack is the strongest adversary. :func:`adversary_grid` lists those settings.

The base rate ("1x", :func:`victim_lrs`). For an agent trained with an adversary (ATLA) it is that
adversary's rates, as the paper says. For any other agent the paper's text says "the victim's own
rates", but that adversary hardly learns, and the reference code's own scan (its
``configs/attack_ppo_hopper_scan.py``, not part of this package: policy and value lr in {3e-4,
1e-3, 3e-3} against a victim trained at 3e-4) reaches 10x. Our base is therefore
:data:`PLAIN_VICTIM_LR_FACTOR` (10) times the victim's own rates, so that a default learned attack
is a strong one (a weak attack over-states robustness; the measurement behind the factor is in
``bench/RESULTS.md``, "Attacks on a Hopper PPO agent"). Pass ``lr_scale=0.1`` (and
``value_lr_scale=0.1``) for the paper's literal 1x.
"""

from __future__ import annotations

import itertools
import json
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from samdp.deep.attacks.adversary_env import adversary_env_fn, env_label
from samdp.deep.attacks.attack_registry import AttackEntry, BuildContext, register_attack
from samdp.deep.attacks.capabilities import require
from samdp.deep.attacks.projection import project_linf
from samdp.deep.attacks.protocol import BaseAttack
from samdp.deep.attacks.victims import memory_view, numpy_victim, observes_memory

__all__ = ["AdversarySettings", "MemoryAdversarySettings", "MemoryPAADSettings",
           "AdversaryTrainingResult", "train_adversary", "adversary_grid", "OptimalAttack",
           "victim_lrs", "adversary_lrs", "PLAIN_VICTIM_LR_FACTOR", "build_learned_attack",
           "write_training_history", "ADVERSARY_GRID_KEYS", "ADVERSARY_GRID",
           "load_trained_adversary", "check_trained_as"]

PLAIN_VICTIM_LR_FACTOR = 10.0
"""Base adversary rates against an agent trained without an adversary, in multiples of its own
rates (the top of the reference code's Hopper scan)."""


@dataclass(frozen=True)
class AdversarySettings:
    """PPO settings of a learned adversary (state-space "optimal" attack or PA-AD director).

    Attributes
    ----------
    steps : int
        Adversary environment steps to train for (paper: ~1M for Hopper/Walker2d/HalfCheetah).
    policy_lr, value_lr : float or None
        Adam learning rates; None: :func:`victim_lrs` (an ATLA agent's training-adversary rates,
        else :data:`PLAIN_VICTIM_LR_FACTOR` times the agent's own).
    lr_scale, value_lr_scale : float
        Multipliers of those rates (the paper's grid uses 0.3x .. 3x); :func:`adversary_lrs`
        gives the rates actually used.
    entropy_coef : float
        PPO entropy bonus (paper grid: 0 or 0.003).
    clip_eps : float
        PPO ratio clip (0.2 or 0.4).
    anneal_lr : bool
        Anneal the learning rates linearly to 0.
    num_steps : int
        Steps per PPO iteration (reference: 2048).
    num_minibatches : int or None
        PPO minibatches per epoch; None: 32 for an MLP adversary, 1 (full batch, the reference's
        recurrent PPO) for an LSTM one.
    victim_deterministic : bool
        Victim acts with its mean action during training (as at test time).
    actor_steps : int
        PA-AD only: PGD steps of the actor.
    actor_objective : str
        PA-AD only: what the actor maximises, ``"projection"`` (default, the stronger on Hopper),
        ``"cos+norm"`` (the authors') or ``"memory"`` (this action and the next
        ``memory_horizon`` ones of an LSTM victim); :data:`samdp.deep.attacks.paad.ACTOR_OBJECTIVES`.
    memory_horizon : int
        PA-AD with ``actor_objective="memory"`` only: future steps the actor looks ahead.
    observe_memory : bool
        The adversary (or director) observes the victim's LSTM state besides the clean state, and
        is an MLP (white box); False: the clean state only, an LSTM adversary for an LSTM victim
        (the paper's black box). No effect on a memoryless victim.
    init_log_std : float
        Initial log-std of the adversary's Gaussian (reference: 0, i.e. std 1; with the hardtanh
        a third of the samples then sit on the ball's faces, and the mean action used at test
        time is far from what was explored).
    select_every : int
        0: return the final adversary. k > 0: every k iterations (and at the end) evaluate the
        current mean adversary on ``select_episodes`` deterministic episodes (seeds
        ``select_seed + i``, kept apart from evaluation seeds) and return the strongest snapshot
        (selection over training time, a cheap stand-in for the paper's best-of-grid).
    select_episodes, select_seed : int
        Held-out episodes per snapshot score, and the seed of the first (episode i resets with
        ``select_seed + i``).
    train_seed : int or None
        Seed of the adversary's PPO (network init, exploration, environment resets); None: the
        seed passed to :func:`train_adversary` (the attack's). Independent adversaries of one
        setting differ only here, which is how a best-of-several protocol is run.
    adversary_file : str or None
        Apply a trained adversary instead of training one: a finished attack's folder (its
        ``adversary.pt``, or ``director.pt`` for PA-AD), a training run's folder (the
        ``adversary.pt`` an ``atla-ppo`` agent trained against, for the optimal attack, or a
        ``pa-atla-ppo`` agent's director, for PA-AD), such a file itself, ``pretrained:NAME``
        (the strongest learned adversary shipped beside that agent), or, for the optimal
        attack, a released ``attack-*.model`` file (the authors' own adversary,
        :func:`samdp.deep.agents.published.load_published_adversary`). The training settings are then
        unused; a file trained for another attack, environment or eps is refused
        (:func:`check_trained_as`).
    """

    steps: int = 1_000_000
    policy_lr: float | None = None
    value_lr: float | None = None
    lr_scale: float = 1.0
    value_lr_scale: float = 1.0
    entropy_coef: float = 0.0
    clip_eps: float = 0.2
    anneal_lr: bool = True
    num_steps: int = 2048
    num_minibatches: int | None = None
    victim_deterministic: bool = True
    actor_steps: int = 10
    actor_objective: str = "projection"
    memory_horizon: int = 4
    observe_memory: bool = False
    init_log_std: float = 0.0
    select_every: int = 0
    select_episodes: int = 5
    select_seed: int = 20_000
    train_seed: int | None = None
    adversary_file: str | None = None

    def __post_init__(self) -> None:
        from samdp.deep.attacks.paad import check_actor_objective, check_memory_horizon

        check_actor_objective(self.actor_objective)
        check_memory_horizon(self.memory_horizon)
        if not isinstance(self.observe_memory, bool):
            raise ValueError(f"observe_memory must be true or false, got {self.observe_memory!r}")


@dataclass(frozen=True)
class MemoryAdversarySettings(AdversarySettings):
    """:class:`AdversarySettings` of the ``optimal-memory`` attack: ``observe_memory=True``."""

    observe_memory: bool = True


@dataclass(frozen=True)
class MemoryPAADSettings(AdversarySettings):
    """:class:`AdversarySettings` of the ``paad-memory`` attack: a director that observes the
    victim's memory (``observe_memory=True``) and the ``"memory"`` actor objective."""

    actor_objective: str = "memory"
    observe_memory: bool = True


@dataclass(frozen=True)
class AdversaryTrainingResult:
    """A trained adversary: ``adversary`` (an Agent), ``settings``, ``history`` (per-iteration
    dicts: steps, victim's mean episode return during training), ``seconds``."""

    adversary: Any
    settings: AdversarySettings
    history: tuple
    seconds: float


def adversary_ppo_config(settings: AdversarySettings, *, env_id: str, lstm: bool, seed: int,
                         lrs: tuple[float, float], hidden: Any) -> Any:
    """The :class:`~samdp.deep.engine.config.PPOConfig` that trains an adversary (or a PA-AD director)
    with ``settings``: budget, rollout, minibatches (default 32, 1 for an LSTM), the (policy,
    value) rates ``lrs``, annealing, entropy, clip, initial std and hidden widths; no value
    clipping, checkpoints or TensorBoard."""
    from samdp.deep.engine.config import PPOConfig

    s = settings
    return PPOConfig(env_id=env_id, method="ppo-lstm" if lstm else "ppo",
                     network="lstm" if lstm else "mlp", total_steps=int(s.steps),
                     seed=int(seed), num_steps=s.num_steps,
                     num_minibatches=(s.num_minibatches if s.num_minibatches is not None
                                      else 1 if lstm else 32),
                     policy_lr=lrs[0], value_lr=lrs[1], anneal_lr=s.anneal_lr,
                     entropy_coef=s.entropy_coef, clip_eps=s.clip_eps, clip_value=False,
                     init_log_std=s.init_log_std, hidden=tuple(int(h) for h in hidden),
                     checkpoint_every=0, tensorboard=False)


def victim_lrs(victim: Any) -> tuple[float, float]:
    """Base (policy, value) learning rates of an adversary against ``victim`` (the 1x of the
    0.3x-3x grid): its training adversary's for an ATLA agent (its config has ``adv_policy_lr``
    and ``adv_value_lr``), else :data:`PLAIN_VICTIM_LR_FACTOR` times its own ``policy_lr`` /
    ``value_lr`` (3e-4 / 2.5e-4 where its config does not say)."""
    cfg = (getattr(victim, "meta", None) or {}).get("config") or {}
    if "adv_policy_lr" in cfg and "adv_value_lr" in cfg:
        return float(cfg["adv_policy_lr"]), float(cfg["adv_value_lr"])
    return (PLAIN_VICTIM_LR_FACTOR * float(cfg.get("policy_lr", 3e-4)),
            PLAIN_VICTIM_LR_FACTOR * float(cfg.get("value_lr", 2.5e-4)))


def adversary_lrs(victim: Any, settings: AdversarySettings) -> tuple[float, float]:
    """The (policy, value) Adam learning rates ``settings`` train an adversary with against
    ``victim``: explicit rates or :func:`victim_lrs`, times the scales."""
    p_lr, v_lr = victim_lrs(victim)
    p_lr = settings.policy_lr if settings.policy_lr is not None else p_lr
    v_lr = settings.value_lr if settings.value_lr is not None else v_lr
    return p_lr * settings.lr_scale, v_lr * settings.value_lr_scale


def train_adversary(victim: Any, eps: float, settings: AdversarySettings | None = None,
                    mode: str = "state", env_id: str | Callable[[], Any] | None = None,
                    seed: int = 0,
                    callback: Callable[[dict], None] | None = None) -> AdversaryTrainingResult:
    """Train a learned adversary against the frozen ``victim`` with :class:`PPOTrainer`.

    Parameters
    ----------
    victim : samdp.deep.agents.agent.Agent
    eps : float
        l_inf radius, normalised units.
    settings : AdversarySettings, optional
    mode : {"state", "direction"}
        "state": the paper's optimal attack; "direction": PA-AD's director (see :mod:`.paad`).
    env_id : str or callable, optional
        The victim's environment: a Gymnasium id (default: ``victim.meta["env_id"]``) or a
        factory ``() -> gym.Env`` (snapshot selection, ``select_every``, then needs an id).
    seed : int
    callback : callable, optional
        Called with each iteration's stats dict.
    """
    from samdp.deep.engine.ppo import PPOTrainer

    require(victim, "optimal" if mode == "state" else "paad")
    s = settings or AdversarySettings()
    seed = int(s.train_seed) if s.train_seed is not None else seed
    env_id = env_id or victim.meta.get("env_id")
    if not env_id:
        raise ValueError("the victim has no meta['env_id']; pass env_id")
    if s.select_every and not isinstance(env_id, str):
        raise ValueError("select_every > 0 scores snapshots by episodes of a registered "
                         "environment: pass env_id as a Gymnasium id, or set select_every=0")
    label = env_label(env_id)
    p_lr, v_lr = adversary_lrs(victim, s)
    env_fn = adversary_env_fn(env_id, victim, eps, mode=mode,
                              victim_deterministic=s.victim_deterministic,
                              actor_steps=s.actor_steps, seed=seed,
                              actor_objective=s.actor_objective,
                              observe_memory=s.observe_memory, memory_horizon=s.memory_horizon)
    # the victim's widths (a victim without networks, e.g. a wrapped tabular controller: 64, 64)
    arch = getattr(victim, "arch", None) or {"hidden": [64, 64]}
    hidden = arch["hidden"] if isinstance(arch["hidden"], list | tuple) else [arch["hidden"]]
    # the black box needs a memory of its own; the memory view is Markov: an MLP over it
    lstm = victim.recurrent and not s.observe_memory
    if victim.recurrent and s.observe_memory:
        hidden = [hidden[0], hidden[0]]
    cfg = adversary_ppo_config(s, env_id=label, lstm=lstm, seed=seed, lrs=(p_lr, v_lr),
                               hidden=hidden)
    t0 = time.perf_counter()
    trainer = PPOTrainer(cfg, env_fn=env_fn)
    history = []
    best, best_mean = None, math.inf

    def select() -> tuple[Any, float]:
        from samdp.deep.workflows.episodes import run_episodes

        cand = trainer.agent()
        att = (OptimalAttack(victim, cand, eps) if mode == "state" else
               _paad(victim, cand, eps, s))
        return cand, run_episodes(victim, att, s.select_episodes, s.select_seed,
                                  env_id=env_id).mean

    try:
        while not trainer.done:
            st = trainer.iterate()
            rec = {"steps": int(st["steps"]),
                   "victim_return": -float(st["ep_return"])
                   if not math.isnan(st["ep_return"]) else math.nan}
            if s.select_every and (trainer.iteration % s.select_every == 0 or trainer.done):
                cand, m = select()
                rec["selection_return"] = m
                if m < best_mean:
                    best, best_mean = cand, m
                    best.meta["selected_at_steps"] = int(st["steps"])
            history.append(rec)
            if callback is not None:
                callback({**st, **rec})
        adversary = best if best is not None else trainer.agent()
    finally:
        trainer.close()
    adversary.meta.update(attack_mode=mode, eps=float(eps), victim_env_id=label,
                          adversary_settings=asdict(s), adversary_lrs=[p_lr, v_lr])
    return AdversaryTrainingResult(adversary, s, tuple(history), time.perf_counter() - t0)


def _paad(victim: Any, director: Any, eps: float, s: AdversarySettings,
          seed: int = 0) -> BaseAttack:
    from samdp.deep.attacks.paad import PAADAttack

    return PAADAttack(victim, director, eps, s.actor_steps, seed, actor_objective=s.actor_objective,
                      memory_horizon=s.memory_horizon)


#: The settings fields the paper's adversary grid varies.
ADVERSARY_GRID_KEYS = ("lr_scale", "value_lr_scale", "entropy_coef", "clip_eps", "anneal_lr")
#: The paper's 72-point adversary grid as settings overrides (shared by optimal and paad): lr and
#: value lr in {0.3, 1, 3}x, entropy in {0, 0.003}, clip in {0.2, 0.4}, annealing on/off.
ADVERSARY_GRID = tuple(dict(zip(ADVERSARY_GRID_KEYS, v, strict=True)) for v in itertools.product(
    (0.3, 1.0, 3.0), (0.3, 1.0, 3.0), (0.0, 0.003), (0.2, 0.4), (True, False)))


def adversary_grid(base: AdversarySettings | None = None) -> list[AdversarySettings]:
    """:data:`ADVERSARY_GRID` applied to ``base`` (default settings when None): 72 settings."""
    b = base or AdversarySettings()
    return [replace(b, **p) for p in ADVERSARY_GRID]


class OptimalAttack(BaseAttack):
    """Apply a trained state-space adversary: ``s_hat = s + eps * hardtanh(mu_adv(s))``.

    Parameters
    ----------
    victim : samdp.deep.agents.agent.Agent
        The attacked agent (for its observation dimension, and its memory).
    adversary : samdp.deep.agents.agent.Agent
        From :func:`train_adversary` (``mode="state"``); acts on the victim's normalised state,
        or (trained with ``observe_memory``, told apart by its input size) on
        :func:`~.victims.memory_view` of it and the victim's LSTM state, which the attack mirrors
        by stepping a copy of the victim on what it saw.
    eps : float
        l_inf radius, normalised units (the adversary's training radius is recorded in its meta).
    """

    name = "optimal"

    def __init__(self, victim: Any, adversary: Any, eps: float, seed: int = 0) -> None:
        if adversary.act_dim != victim.obs_dim:
            raise ValueError(f"the adversary outputs {adversary.act_dim} values but the victim "
                             f"observes {victim.obs_dim}: not a state-space adversary")
        self.adversary = adversary
        self.observe_memory = observes_memory(victim, adversary)
        # the victim's memory, mirrored by stepping a copy of it on what it sees
        self._victim = numpy_victim(victim) if self.observe_memory else None
        self._astate = None
        super().__init__(eps, seed, obs_dim=victim.obs_dim)

    def _reset_extra(self) -> None:
        # fixes the reference's flaw: an LSTM adversary restarts at every episode start
        self._astate = self.adversary.initial_state(self.batch)
        if self._victim is not None:
            self._victim.reset(self.batch)

    def _perturb(self, x: np.ndarray) -> np.ndarray:
        if self._victim is None:
            a, self._astate = self.adversary.act(x, self._astate, deterministic=True)
            return x + self.eps * np.clip(a, -1.0, 1.0)
        a, self._astate = self.adversary.act(memory_view(x, self._victim.memory()), self._astate,
                                             deterministic=True)
        x_hat = project_linf(x + self.eps * np.clip(a, -1.0, 1.0), x, self.eps)
        self._victim.step(x_hat)  # what the victim sees, as the projection leaves it
        return x_hat

    def settings(self) -> dict[str, Any]:
        d = dict(self.adversary.meta.get("adversary_settings", {}))
        d.update(eps=self.eps, seed=self.seed, observe_memory=self.observe_memory,
                 adversary_steps=self.adversary.meta.get("steps"),
                 adversary_lrs=self.adversary.meta.get("adversary_lrs"))
        return d


def write_training_history(res: AdversaryTrainingResult, path: str | Path) -> None:
    """Save a learned adversary's training curve as JSON: ``{"seconds", "selected_at_steps",
    "history": [{"steps", "victim_return", "selection_return"?}, ...]}`` (one entry per PPO
    iteration; ``victim_return`` is the victim's mean training-episode return, null before an
    episode ended; ``selection_return`` the held-out score where a snapshot was scored)."""
    def clean(v: Any) -> Any:
        return None if isinstance(v, float) and not math.isfinite(v) else v

    doc = {"seconds": float(res.seconds),
           "selected_at_steps": res.adversary.meta.get("selected_at_steps"),
           "history": [{k: clean(v) for k, v in rec.items()} for rec in res.history]}
    from samdp.deep.atomic_io import write_text_atomic

    write_text_atomic(path, json.dumps(doc, allow_nan=False))


def _progress_callback(ctx: BuildContext, name: str, total: int
                       ) -> tuple[Callable[[dict], None], Callable[[], None]]:
    """(callback, close) showing training: a tqdm bar with the victim's return under the
    adversary when ``ctx.progress`` is True, ``ctx.progress`` itself when it is a callable (it
    receives each training record), else a log line every 30 s."""
    if callable(ctx.progress):
        return ctx.progress, lambda: None
    if ctx.progress:
        from tqdm import tqdm

        bar = tqdm(total=total, unit="step", dynamic_ncols=True, desc=f"{name} adversary")

        def on_bar(st: dict) -> None:
            bar.update(int(st["steps"]) - bar.n)
            if not math.isnan(st["victim_return"]):
                bar.set_postfix(victim_return=f"{st['victim_return']:.0f}", refresh=False)

        return on_bar, bar.close
    last = {"t": time.perf_counter()}

    def on_log(st: dict) -> None:
        if time.perf_counter() - last["t"] > 30:
            last["t"] = time.perf_counter()
            ctx.log(f"  {name}: {st['steps']:.0f} steps, victim return during training "
                    f"{st['victim_return']:.0f}, {st['fps']:.0f} steps/s")

    return on_log, lambda: None


def load_trained_adversary(path: str | Path, victim: Any, mode: str = "state") -> Any:
    """A trained adversary (``mode="state"``) or PA-AD director (``"direction"``) from ``path``:
    an attack's output folder (its ``adversary.pt`` / ``director.pt``), a training run's folder
    (``atla-ppo``'s ``adversary.pt``, ``pa-atla-ppo``'s, a director), such a file,
    ``pretrained:NAME`` (the ``worst_adversary.pt`` shipped beside that agent), or (state mode) a
    released ``attack-*.model`` file. ``ValueError`` naming the path otherwise."""
    from samdp.deep.agents.agent import PRETRAINED_DIR, load_agent

    p = Path(str(path).removeprefix("published:"))
    if str(path).startswith("pretrained:"):  # the shipped agent's strongest learned adversary
        p = PRETRAINED_DIR / str(path).removeprefix("pretrained:") / "worst_adversary.pt"
    if p.is_dir():
        stem = "adversary.pt" if mode == "state" else "director.pt"
        if not (p / stem).exists() and (p / "adversary.pt").exists():
            stem = "adversary.pt"  # a training run's adversary: pa-atla-ppo's is a director
        p = p / stem
    if not p.exists():
        raise FileNotFoundError(f"adversary_file: no trained adversary at {p}")
    if p.suffix == ".model" or str(path).startswith("published:"):
        if mode != "state":
            raise ValueError(f"adversary_file={path}: a released file holds a state adversary "
                             "(the optimal attack), not a PA-AD director")
        from samdp.deep.agents.published import load_published_adversary

        return load_published_adversary(p, victim)
    return load_agent(p)


def check_trained_as(adversary: Any, ctx: BuildContext, name: str, mode: str) -> None:
    """``ValueError`` unless a saved adversary (or director) was trained as attack ``name`` runs
    now: the same kind (state adversary or PA-AD director), memory view, actor objective and
    actor steps (as far as they matter for ``ctx.agent``), environment and eps. A file without that record (a
    released ``.model`` file) is checked by its sizes only."""
    meta = adversary.meta or {}
    if "attack_mode" not in meta:
        return
    s, t, rec = ctx.settings, dict(meta.get("adversary_settings") or {}), ctx.agent.recurrent

    def objective(o: str) -> str:  # "memory" is "projection" on a memoryless victim
        return "projection" if o == "memory" and not rec else o

    then, wrong = objective(t.get("actor_objective", "cos+norm")), []
    if meta["attack_mode"] != mode:
        wrong.append("a state adversary" if meta["attack_mode"] == "state" else "a director")
    elif mode == "direction" and objective(s.actor_objective) != then:
        wrong.append(f"actor_objective={then}")
    if mode == "direction" and "actor_steps" in t and int(t["actor_steps"]) != s.actor_steps:
        wrong.append(f"actor_steps={int(t['actor_steps'])}")
    if rec and bool(t.get("observe_memory")) != s.observe_memory:
        wrong.append(f"observe_memory={bool(t.get('observe_memory'))}")
    if ctx.env_id and meta.get("victim_env_id") not in (None, ctx.env_id):
        wrong.append(f"env {meta['victim_env_id']}")
    if "eps" in meta and not math.isclose(meta["eps"], ctx.eps):
        wrong.append(f"eps {meta['eps']:g}")
    if wrong:
        was = ("optimal" if meta["attack_mode"] == "state" else "paad") + (
            "-memory" if rec and t.get("observe_memory") else "")
        raise ValueError(f"adversary_file={s.adversary_file} was trained as {was} "
                         f"({', '.join(wrong)}): not for {name} on {ctx.env_id} at eps "
                         f"{ctx.eps:g}; run it as it was trained")


def build_learned_attack(ctx: BuildContext, name: str, mode: str) -> BaseAttack:
    """Train an adversary (``mode="state"``, the optimal attack) or a PA-AD director
    (``"direction"``) against ``ctx.agent`` and wrap it as an attack; with ``ctx.out_dir`` the
    adversary and its training curve are saved (``adversary.pt`` / ``director.pt`` and
    ``*_history.json``)."""
    from samdp.deep.agents.agent import save_agent

    s = ctx.settings
    if s.adversary_file:
        adversary = load_trained_adversary(s.adversary_file, ctx.agent, mode)
        check_trained_as(adversary, ctx, name, mode)
        ctx.log(f"{name}: applying the adversary of {s.adversary_file} (no training)")
        if mode == "state":
            return OptimalAttack(ctx.agent, adversary, ctx.eps, ctx.seed)
        return _paad(ctx.agent, adversary, ctx.eps, s, ctx.seed)
    p_lr, v_lr = adversary_lrs(ctx.agent, s)
    ctx.log(f"{name}: training the {'adversary' if mode == 'state' else 'director'} for "
            f"{s.steps} steps (policy lr {p_lr:.3g}, value lr {v_lr:.3g}, "
            f"entropy {s.entropy_coef}, clip {s.clip_eps}, anneal {s.anneal_lr})")
    callback, close = _progress_callback(ctx, name, int(s.steps))
    try:
        res = train_adversary(ctx.agent, ctx.eps, s, mode=mode, env_id=ctx.env_id,
                              seed=ctx.seed, callback=callback)
    finally:
        close()
    if ctx.out_dir is not None:
        stem = "adversary" if mode == "state" else "director"
        save_agent(res.adversary, ctx.out_dir / f"{stem}.pt")
        write_training_history(res, ctx.out_dir / f"{stem}_history.json")
    if mode == "state":
        return OptimalAttack(ctx.agent, res.adversary, ctx.eps, ctx.seed)
    return _paad(ctx.agent, res.adversary, ctx.eps, s, ctx.seed)


register_attack(AttackEntry(
    name="optimal", label="\u201cOptimal\u201d", settings=AdversarySettings, training="rl",
    build=lambda ctx: build_learned_attack(ctx, "optimal", "state"), budget_field="steps",
    grid=ADVERSARY_GRID, column=60))
# the same attack with the white-box memory view preset (see the module docstring)
register_attack(AttackEntry(
    name="optimal-memory", label="\u201cOptimal\u201d (memory)", settings=MemoryAdversarySettings,
    training="rl", build=lambda ctx: build_learned_attack(ctx, "optimal-memory", "state"),
    budget_field="steps", grid=ADVERSARY_GRID, memoryless_equivalent="optimal", column=65))

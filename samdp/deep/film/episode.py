"""One episode to film: :func:`run_episode` records it (natural or under an attack, the episodes of
:func:`samdp.deep.workflows.episodes.run_episodes`) with the MuJoCo state of every step, so that
rendering never changes it; the attack is built by name or loaded from a finished attack run
(:func:`make_attack`, :func:`load_trained_attack`); :func:`episode_record` is its JSON."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from samdp.deep.workflows.episodes import EVAL_SEED, perturbed

__all__ = ["Log", "quiet", "Episode", "default_every", "render_fps", "video_steps", "run_episode",
           "make_attack", "load_trained_attack", "episode_record"]


Log = Callable[[str], None]


def quiet(msg: str) -> None:
    pass


@dataclass
class Episode:
    """One episode, as simulated (frames are drawn afterwards from the recorded states).

    Attributes
    ----------
    label : str
        ``"natural"`` or the attack's name.
    rewards : ndarray, shape (T,)
        True (unscaled) reward of each step.
    x : ndarray, shape (T + 1,)
        Torso (root body) x-position in metres, the initial state first.
    actions : ndarray, shape (T, A)
        Actions taken (the agent's deterministic action on what it saw).
    perturbation_linf, perturbation_l2 : ndarray, shape (T,)
        ``|s_hat - s|`` of the normalised observation (zeros without an attack).
    qpos, qvel : ndarray, shape (T + 1, nq) and (T + 1, nv)
        MuJoCo state after each step, the initial state first.
    terminated : bool
        The episode ended by the environment's termination (a fall), not its time limit.
    seed : int
        ``reset(seed=seed)``.
    frames : dict
        Step -> its drawn frame ``(H, W, 3)`` uint8, filled by :func:`draw_frames`.
    """

    label: str
    rewards: np.ndarray
    x: np.ndarray
    actions: np.ndarray
    perturbation_linf: np.ndarray
    perturbation_l2: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray
    terminated: bool
    seed: int
    frames: dict[int, np.ndarray] = field(default_factory=dict, repr=False)

    @property
    def length(self) -> int:
        """Number of steps taken."""
        return int(len(self.rewards))

    @property
    def total_return(self) -> float:
        """The episode's return, summed in step order (as :func:`run_episodes` sums it)."""
        r = 0.0
        for v in self.rewards:
            r += float(v)
        return r

    @property
    def cumulative_return(self) -> np.ndarray:
        """Return so far after each step, shape (T + 1,) (0 first)."""
        return np.concatenate([[0.0], np.cumsum(self.rewards)])


def default_every(env_id: str) -> int:
    """Steps between drawn frames so that a video plays at about real time and at most 30 frames
    per second: ``ceil(render_fps / 30)`` (Hopper/Walker2d 125 fps -> 5; HalfCheetah/Ant 20 fps
    -> 1)."""
    fps = render_fps(env_id)
    return max(1, math.ceil(fps / 30))


def render_fps(env_id: str) -> float:
    """Frames per second of real time of ``env_id`` (its ``metadata["render_fps"]``, ``1 / dt``)."""
    import gymnasium as gym

    env = gym.make(env_id)
    try:
        return float(env.metadata.get("render_fps") or 30)
    finally:
        env.close()


def video_steps(length: int, every: int) -> np.ndarray:
    """Steps a video of an episode of ``length`` steps shows: ``0, every, 2 every, ...`` and the
    last, shape (F,)."""
    if every < 1:
        raise ValueError(f"every must be >= 1, got {every}")
    return np.unique(np.append(np.arange(0, length + 1, int(every)), length)).astype(np.int64)


def run_episode(agent: Any, attack: Any = None, seed: int = EVAL_SEED, *,
                env_id: str | None = None, max_steps: int | None = None,
                label: str | None = None) -> Episode:
    """One deterministic episode of ``agent`` from ``reset(seed=seed)``, perturbed by ``attack``
    (None: natural), recording the MuJoCo state of every step.

    The loop is :func:`samdp.deep.workflows.episodes.run_episodes` with one episode: the same
    ``normalize``, ``attack.reset(1, seed=seed)``, ``attack.perturb``, ``act_normalized`` and
    ``step`` in the same order, so the return equals ``run_episodes(agent, attack, 1, seed)``'s.
    """
    import gymnasium as gym

    from samdp.deep.envs.vector import check_env_id

    env_id = env_id or agent.meta.get("env_id")
    if not env_id:
        raise ValueError("the agent has no meta['env_id']; pass env_id")
    check_env_id(env_id)
    kw = {} if max_steps is None else {"max_episode_steps": int(max_steps)}
    env = gym.make(env_id, **kw)
    eps = float(getattr(attack, "eps", 0.0))
    try:
        if env.observation_space.shape != (agent.obs_dim,):
            raise ValueError(f"{env_id} observations have shape {env.observation_space.shape}, "
                             f"the agent expects ({agent.obs_dim},)")
        data = env.unwrapped.data
        obs = env.reset(seed=seed)[0][None]
        state = agent.initial_state(1)
        if attack is not None:
            attack.reset(1, seed=seed)
        rewards, xs, acts, linf, l2 = [], [float(data.qpos[0])], [], [], []
        qpos, qvel = [data.qpos.copy()], [data.qvel.copy()]
        terminated = False
        t = 0
        while True:
            o = agent.normalize(obs)
            o_hat = o if attack is None else perturbed(attack, o, eps)
            d = np.asarray(o_hat, np.float64) - np.asarray(o, np.float64)
            a, state = agent.act_normalized(o_hat, state, deterministic=True)
            ob, r, term, trunc, _ = env.step(a[0])
            obs = np.asarray(ob)[None].astype(obs.dtype, copy=False)
            t += 1
            rewards.append(float(r))
            xs.append(float(data.qpos[0]))
            acts.append(np.asarray(a[0], np.float64))
            linf.append(float(np.abs(d).max()))
            l2.append(float(np.sqrt((d * d).sum())))
            qpos.append(data.qpos.copy())
            qvel.append(data.qvel.copy())
            if term or trunc:
                terminated = bool(term)
                break
    finally:
        env.close()
    name = label or ("natural" if attack is None else str(getattr(attack, "name", "attacked")))
    return Episode(name, np.asarray(rewards), np.asarray(xs), np.asarray(acts).reshape(t, -1),
                   np.asarray(linf), np.asarray(l2), np.stack(qpos), np.stack(qvel),
                   terminated, int(seed))


def make_attack(name: str, agent: Any, eps: float | None = None, *, adversary: str | Path | None = None,
                overrides: dict | None = None, steps: int | None = None, seed: int = 0,
                out_dir: str | Path | None = None, log: Log = quiet) -> Any:
    """The attack ``name`` against ``agent`` (None for ``"none"``).

    With ``adversary`` (a finished attack run's folder or a saved file) a trained attack is
    loaded (:func:`load_trained_attack`); otherwise it is built by
    :func:`samdp.deep.workflows.attack_run.build_attack`, which trains what the attack needs first (saved in
    ``out_dir`` when given). ``eps`` defaults to the environment's radius
    (:func:`samdp.deep.attacks.default_eps`), normalised units.
    """
    if name == "none":
        if adversary is not None or overrides:
            raise ValueError("--attack none takes no adversary and no settings")
        return None
    from samdp.deep.attacks import default_eps, get_attack
    from samdp.deep.workflows.attack_run import build_attack, check_attack

    entry = get_attack(name)
    check_attack(name, overrides, steps)
    eps = default_eps(agent.meta.get("env_id", "")) if eps is None else float(eps)
    if adversary is not None:
        if not entry.trained:
            raise ValueError(f"attack {name!r} trains nothing: it takes no adversary")
        return load_trained_attack(name, agent, eps, adversary, seed=seed, log=log)
    if entry.trained and not (overrides or {}).get("adversary_file"):
        log(f"{name}: no adversary given, training one (pass the folder of a finished attack "
            "run to reuse it)")
    return build_attack(name, agent, eps, seed=seed, steps=steps, overrides=overrides,
                        out_dir=out_dir, log=log)


#: Saved pieces of the trained attacks, by attack (a glob in the run's folder).
_PIECES = {"rs": "rs_q*.pt", "optimal": "adversary.pt", "optimal-memory": "adversary.pt",
           "paad": "director.pt", "paad-memory": "director.pt"}


def _strongest_point(folder: Path, name: str) -> Path:
    """The saved piece of ``name`` in ``folder``: the one file, or under a scan (``gridNNN/``
    with an ``attack.json`` each) the strongest (lowest mean) point's."""
    pattern = _PIECES[name]
    here = sorted(folder.glob(pattern))
    if len(here) == 1:
        return here[0]
    best: tuple[float, Path] | None = None
    for res in sorted(folder.glob("grid*/attack.json")):
        hits = sorted(res.parent.glob(pattern))
        if not hits:
            continue
        mean = json.loads(res.read_text()).get("mean")
        if mean is not None and (best is None or float(mean) < best[0]):
            best = (float(mean), hits[0])
    if best is None:
        if here:
            raise ValueError(f"{folder} holds {len(here)} {pattern} files and no scan results to "
                             "choose between them: pass the file")
        raise FileNotFoundError(f"no {pattern} of attack {name!r} in {folder} (the folder of a "
                                "finished attack run, or the file itself)")
    return best[1]


def load_trained_attack(name: str, agent: Any, eps: float, source: str | Path, *, seed: int = 0,
                        log: Log = quiet) -> Any:
    """A trained attack from what a finished run saved, without training.

    ``source`` is a file (``rs_q_eps*_reg*.pt`` for ``rs``, ``adversary.pt`` for ``optimal`` /
    ``optimal-memory``, ``director.pt`` for ``paad`` / ``paad-memory``) or the folder of a finished
    attack run holding one (under a scan, the strongest point's). Robust Sarsa attacks with the
    PGD steps it was trained with; the learned attacks with the settings in their ``meta``.
    """
    import torch

    from samdp.deep.agents.agent import load_agent

    if name not in _PIECES:
        raise ValueError(f"attack {name!r}: loading a saved adversary is supported for "
                         f"{', '.join(_PIECES)}; train it instead (no adversary)")
    path = Path(source)
    if not path.exists():
        raise FileNotFoundError(f"no adversary at {path}")
    if path.is_dir():
        path = _strongest_point(path, name)
    log(f"{name}: adversary from {path}")
    if name == "rs":
        from samdp.deep.attacks.robust_sarsa import RSAttack
        from samdp.deep.engine.networks import MLPValueNet

        d = torch.load(path, map_location="cpu", weights_only=False)
        sd, st = d["state_dict"], dict(d.get("settings") or {})
        weights = [sd[k] for k in sorted((k for k in sd if k.endswith(".weight")),
                                         key=lambda k: int(k.split(".")[1]))]
        q = MLPValueNet(int(weights[0].shape[1]), tuple(int(w.shape[0]) for w in weights[:-1]))
        q.load_state_dict(sd)
        if q.obs_dim != agent.obs_dim + agent.act_dim:
            raise ValueError(f"{path} is a Q function of {q.obs_dim} inputs, not of this agent's "
                             f"state and action ({agent.obs_dim} + {agent.act_dim})")
        return RSAttack(agent, q, eps, steps=int(st.get("attack_steps", 10)), seed=seed, meta=st)
    adv = load_agent(path)
    trained_eps = adv.meta.get("eps")
    if trained_eps is not None and not math.isclose(float(trained_eps), eps):
        log(f"{name}: the adversary was trained at eps {trained_eps:g}, attacking at eps {eps:g}")
    if name.startswith("optimal"):
        from samdp.deep.attacks.optimal import OptimalAttack

        return OptimalAttack(agent, adv, eps, seed)
    from samdp.deep.attacks.paad import PAADAttack

    att = PAADAttack(agent, adv, eps, seed=seed)
    att.name = name
    return att


def _rounded(a: np.ndarray, digits: int = 6) -> list:
    return np.round(np.asarray(a, np.float64), digits).tolist()


def episode_record(ep: Episode) -> dict[str, Any]:
    """``{"label", "seed", "return", "length", "terminated", "rewards" (T,), "x" (T+1, m),
    "actions" (T, A), "perturbation_linf" (T,), "perturbation_l2" (T,)}``;
    ``return`` is exact, the arrays rounded to 6 decimals."""
    return {"label": ep.label, "seed": ep.seed, "return": ep.total_return, "length": ep.length,
            "terminated": ep.terminated, "rewards": _rounded(ep.rewards),
            "x": _rounded(ep.x), "actions": _rounded(ep.actions),
            "perturbation_linf": _rounded(ep.perturbation_linf),
            "perturbation_l2": _rounded(ep.perturbation_l2)}

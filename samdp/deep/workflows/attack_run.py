"""One attack on one agent, by name: build (train) it, run the protocol, summarise.

``run_attack(agent, "mad")`` returns the :class:`AttackResult` that ``python -m samdp.deep.attack``
writes as ``attack.json``. The attack comes from the registry
(:data:`samdp.deep.attacks.REGISTRY`); its episodes from :func:`samdp.deep.workflows.episodes.run_episodes`
(episode ``k`` starts from ``reset(seed=seed + k)`` for every attack and for the natural run). For
parameterised attacks (``rs``, ``optimal``, ``paad``) ``grid=True`` trains every setting of the
attack's scan and keeps the strongest (lowest mean). With ``out_dir``, each evaluated point's
result is saved as ``attack.json`` beside its trained pieces, with the request that produced it;
``resume=True`` loads a point whose saved request equals the current one instead of training it
again (a long scan or suite stopped part-way continues where it stopped).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from samdp.checks import check_progress, check_values
from samdp.deep.atomic_io import write_text_atomic
from samdp.deep.attacks import Attack, BuildContext, default_eps, get_attack
from samdp.deep.workflows.episodes import EVAL_SEED, EpisodeBatch, run_episodes
from samdp.outputs import check_dir, claim_dir

__all__ = ["AttackResult", "check_attack", "build_attack", "evaluate_attack", "run_attack",
           "grid_points", "attack_request", "RESULT_FILE"]

#: A point's saved result (:meth:`AttackResult.to_json`) inside its output folder.
RESULT_FILE = "attack.json"

Log = Callable[[str], None]


def _quiet(msg: str) -> None:
    pass


@dataclass(frozen=True)
class AttackResult:
    """One (agent, attack) evaluation; :meth:`to_json` gives the ``attack.json`` fields.

    Attributes: ``attack`` name ("natural" for none); ``eps``; ``episodes`` returns; ``mean``,
    ``std`` (population), ``min``, ``max``; ``natural_mean`` (NaN if not run); ``settings`` of the
    attack (of the strongest grid point under a grid); ``env_id``; ``lengths``; ``steps_per_s``
    (evaluation speed); ``grid`` ((settings, mean) of every grid point, empty without a grid);
    ``agent`` (where the agent was loaded from, when known); ``request`` (what was asked:
    :func:`attack_request`, empty when not recorded); ``seconds`` (wall seconds to build (train)
    and evaluate it, summed over the grid points under a grid, the points' own times where they
    were resumed; NaN when not measured).
    """

    attack: str
    eps: float
    episodes: tuple[float, ...]
    mean: float
    std: float
    min: float
    max: float
    natural_mean: float
    settings: dict
    env_id: str = ""
    lengths: tuple[int, ...] = ()
    steps_per_s: float = math.nan
    grid: tuple = field(default=())
    agent: str = ""
    request: dict = field(default_factory=dict)
    seconds: float = math.nan

    @classmethod
    def from_batch(cls, attack: str, eps: float, b: EpisodeBatch, settings: dict,
                   natural_mean: float = math.nan, env_id: str = "") -> AttackResult:
        return cls(attack, float(eps), b.returns, b.mean, b.std, b.min, b.max,
                   float(natural_mean), dict(settings), env_id or b.env_id, b.lengths,
                   b.steps_per_s)

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["episodes"] = list(self.episodes)
        d["lengths"] = list(self.lengths)
        d["grid"] = [{"settings": s, "mean": m} for s, m in self.grid]
        return jsonable(d)

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> AttackResult:
        """The inverse of :meth:`to_json` (NaN where the JSON has null)."""
        def num(x: Any) -> float:
            return math.nan if x is None else float(x)

        return cls(str(d["attack"]), float(d["eps"]), tuple(num(x) for x in d["episodes"]),
                   num(d["mean"]), num(d["std"]), num(d["min"]), num(d["max"]),
                   num(d.get("natural_mean")), dict(d.get("settings") or {}),
                   str(d.get("env_id", "")), tuple(int(x) for x in d.get("lengths", ())),
                   num(d.get("steps_per_s")),
                   tuple((g["settings"], float(g["mean"])) for g in d.get("grid", ())),
                   str(d.get("agent", "")), dict(d.get("request") or {}),
                   num(d.get("seconds")))

    def summary(self) -> str:
        nat = "" if math.isnan(self.natural_mean) else f" (natural {self.natural_mean:.0f})"
        return (f"{self.attack} eps={self.eps:g} on {self.env_id}: {self.mean:.1f} +- "
                f"{self.std:.1f} over {len(self.episodes)} episodes [min {self.min:.0f}, "
                f"max {self.max:.0f}]{nat}")

    def __repr__(self) -> str:
        return f"AttackResult({self.summary()})"


def jsonable(x: Any) -> Any:
    """A JSON-able copy of ``x``: mapping keys as strings, tuples as lists, numpy scalars as
    numbers, non-finite floats as None (JSON has no NaN)."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [jsonable(v) for v in x]
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def grid_points(name: str, grid: bool | Sequence[dict] = False) -> list[dict]:
    """The override dicts of one run: ``[{}]`` without a grid, the attack's whole scan for
    ``grid=True``, or the given list (a reduced scan)."""
    if grid is True:
        return get_attack(name).grid_points()
    return [dict(p) for p in grid] if grid else [{}]


def attack_request(agent: Any, name: str, eps: float, episodes: int, seed: int,
                   steps: int | None = None, overrides: dict | None = None) -> dict[str, Any]:
    """What decides one evaluated point: the agent (its :func:`~samdp.deep.agents.agent.agent_digest`),
    the attack and its full settings, eps, the episode count and seed. Two runs with equal
    requests measure the same thing; ``resume`` relies on it. ``ValueError`` for a victim that
    cannot be fingerprinted (no torch networks)."""
    return _request(_resumable_digest(agent), name, eps, episodes, seed, steps, overrides)


def _resumable_digest(agent: Any) -> str:
    """The agent's digest; ``ValueError`` where it has none (resuming needs one)."""
    from samdp.deep.agents.agent import agent_digest

    digest = agent_digest(agent)
    if digest is None:
        raise ValueError(f"cannot resume attacks on {type(agent).__name__}: it has no networks "
                         "to fingerprint; run without resume")
    return digest


def _request(digest: str, name: str, eps: float, episodes: int, seed: int, steps: int | None,
             overrides: dict | None) -> dict[str, Any]:
    """:func:`attack_request` for an agent whose digest is known."""
    st = get_attack(name).make_settings(overrides, steps)
    return jsonable({"attack": name, "agent_digest": digest, "eps": float(eps),
                      "episodes": int(episodes), "seed": int(seed),
                      "settings": asdict(st) if st is not None else {}})


def _saved_point(folder: Path | None, request: dict, log: Log) -> AttackResult | None:
    """The result saved in ``folder`` if its request equals ``request``; else None (said)."""
    if folder is None or not (folder / RESULT_FILE).exists():
        return None
    try:
        saved = AttackResult.from_json(json.loads((folder / RESULT_FILE).read_text()))
    except (ValueError, KeyError, TypeError) as e:
        log(f"  {folder / RESULT_FILE}: unreadable ({e}); running the point again")
        return None
    if saved.request != request:
        diff = sorted(k for k in set(saved.request) | set(request)
                      if saved.request.get(k) != request.get(k))
        log(f"  {folder / RESULT_FILE}: another request (differs in {', '.join(diff)}); "
            "running the point again")
        return None
    log(f"  {saved.attack}: resumed from {folder / RESULT_FILE} ({saved.mean:.1f})")
    return saved


def _check_saved_request(folder: Path | None, request: dict) -> None:
    """``ValueError`` if ``folder`` holds a readable result saved under a request other than
    ``request`` (resuming continues the same request only)."""
    if folder is None or not (folder / RESULT_FILE).exists():
        return
    try:
        saved = AttackResult.from_json(json.loads((folder / RESULT_FILE).read_text()))
    except (ValueError, KeyError, TypeError):
        return  # unreadable: run again (said when it is reached)
    if saved.request != request:
        diff = sorted(k for k in set(saved.request) | set(request)
                      if saved.request.get(k) != request.get(k))
        raise ValueError(f"--resume: {folder / RESULT_FILE} was made by another request (it "
                         f"differs in {', '.join(diff)}); --resume continues the same request "
                         "only: use another --out, or --overwrite to set the old results aside")


def check_attack(name: str, overrides: dict | None = None, steps: int | None = None,
                 grid: bool | Sequence[dict] = False) -> list[Any]:
    """Validate an attack request before any work: the name, and the settings of every grid
    point (``overrides`` merged over each). Returns the settings objects; ``ValueError`` (with
    the closest names) on an unknown attack or settings key."""
    entry = get_attack(name)
    return [entry.make_settings({**(overrides or {}), **p}, steps) for p in grid_points(name, grid)]


def build_attack(name: str, agent: Any, eps: float, *, seed: int = 0,
                 steps: int | None = None, overrides: dict | None = None,
                 out_dir: str | Path | None = None, cache: dict | None = None,
                 log: Log = _quiet, progress: bool | Callable[[dict], None] = False) -> Attack:
    """Construct attack ``name`` against ``agent``, training what it needs first.

    Parameters
    ----------
    name : str
        A registered attack (:func:`samdp.deep.attacks.attack_names`).
    agent : samdp.deep.agents.agent.Agent
    eps : float
        l_inf radius, normalised units.
    seed : int
    steps : int, optional
        Training budget in environment steps (sets the entry's ``budget_field``: adversary steps
        for optimal/paad, Robust Sarsa iterations of 2048 transitions).
    overrides : dict, optional
        Fields of the attack's settings dataclass (win over ``steps``).
    out_dir : path, optional
        Where trained pieces are saved (``rs_q*.pt``, ``imitator.pt``, ``adversary.pt``,
        ``director.pt``).
    cache : dict, optional
        Shared between calls (Robust Sarsa's data are collected once for a whole scan).
    log : callable
        Progress messages.
    progress : bool or callable
        While an RL-trained attack trains: a progress bar (True), each training record passed
        to the callable, or nothing (False).
    """
    from samdp.deep.attacks.capabilities import require

    entry = get_attack(name)
    settings = entry.make_settings(overrides, steps)
    require(agent, name)  # the victim offers what the attack needs (entry.needs)
    out = Path(out_dir) if out_dir is not None else None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    ctx = BuildContext(agent, float(eps), settings, int(seed), out,
                       cache if cache is not None else {}, log, progress)
    return entry.build(ctx)


def evaluate_attack(agent: Any, attack: Attack | None, episodes: int = 50, seed: int = EVAL_SEED,
                    natural_mean: float = math.nan, batch: int | None = None,
                    name: str | None = None) -> AttackResult:
    """Run the protocol for one attack (None: natural) and summarise it."""
    b = run_episodes(agent, attack, episodes, seed, batch=batch)
    nm = name or (attack.name if attack is not None else "natural")
    st = attack.settings() if attack is not None else {}
    return AttackResult.from_batch(nm, getattr(attack, "eps", 0.0), b, st, natural_mean,
                                   agent.meta.get("env_id", ""))


def run_attack(agent: Any, name: str, *, eps: float | None = None, episodes: int = 50,
               seed: int = EVAL_SEED, steps: int | None = None,
               grid: bool | Sequence[dict] = False, overrides: dict | None = None,
               natural: bool = True, out_dir: str | Path | None = None,
               batch: int | None = None, cache: dict | None = None, log: Log = _quiet,
               progress: bool | Callable[[dict], None] = False, resume: bool = False,
               overwrite: bool = False) -> AttackResult:
    """Attack ``agent`` with attack ``name`` under the evaluation protocol.

    The request (name, settings of every grid point) is validated first; then the natural
    episodes run (unless ``natural=False``), then the attack is built (trained) and evaluated on
    the same initial states.

    Parameters
    ----------
    agent : samdp.deep.agents.agent.Agent, or str / path
        The agent, or where to load it from (a run dir, an ``agent.pt``, ``"pretrained:NAME"``;
        recorded as ``AttackResult.agent``).
    name : str
        A registered attack.
    eps : float, optional
        l_inf radius in normalised units (default: the environment's,
        :data:`samdp.deep.attacks.DEFAULT_EPS`).
    episodes, seed : int
        Episode ``k`` starts from ``reset(seed=seed + k)``.
    steps : int, optional
        Training budget in environment steps (see :func:`build_attack`).
    grid : bool or list of dict
        True: the attack's whole scan; a list: those override dicts; the strongest point is kept.
    overrides : dict, optional
        Settings applied to every grid point.
    natural : bool
        Also run the natural episodes (``natural_mean``; NaN when False).
    out_dir : path, optional
        Trained pieces and each point's ``attack.json`` go here (``gridNNN/`` per point under a
        grid).
    batch : int, optional
        Lockstep episodes under the attack (natural episodes always run one at a time).
    cache : dict, optional
        Shared between the grid points (and between calls, if given).
    log : callable
        Progress messages.
    progress : bool or callable
        While an RL-trained attack trains: a progress bar (True), each training record passed
        to the callable, or nothing (False).
    resume : bool
        With ``out_dir``: a point whose saved ``attack.json`` has the same request
        (:func:`attack_request`) is loaded, not trained and evaluated again; a point saved
        there under another request is refused (``ValueError`` naming what differs), before any
        work.
    overwrite : bool
        Set a non-empty ``out_dir`` aside (renamed ``NAME.replaced-<time>``) instead of refusing
        it: without ``resume`` or ``overwrite`` a non-empty ``out_dir`` is refused
        (:mod:`samdp.outputs`), before any work.

    Returns
    -------
    AttackResult
        ``to_json()`` is the ``attack.json`` of the attack CLI.
    """
    from samdp.deep.agents.agent import agent_digest

    check_values({"episodes": episodes, "eps": eps, "seed": seed, "steps": steps,
                  "batch": batch})
    check_progress(progress)
    points = grid_points(name, grid)
    check_attack(name, overrides, steps, points)
    if resume and out_dir is None:
        raise ValueError("resume needs out_dir (where the finished points were saved)")
    if out_dir is not None:
        check_dir(out_dir, overwrite=overwrite, resume=resume, what="attack's output folder")
    label = ""
    if isinstance(agent, str | Path):
        from samdp.deep.agents.agent import load_agent

        label = str(agent)
        agent = load_agent(agent, seed=seed)
    eps = default_eps(agent.meta.get("env_id", "")) if eps is None else float(eps)
    digest = (_resumable_digest(agent) if resume else
              agent_digest(agent) if out_dir is not None else None)
    subs = [None if out_dir is None else
            Path(out_dir) / (f"grid{i:03d}" if len(points) > 1 else "") for i in range(len(points))]
    if resume:
        for sub, ov in zip(subs, points, strict=True):
            _check_saved_request(sub, _request(digest, name, eps, episodes, seed, steps,
                                               {**(overrides or {}), **ov}))
    if out_dir is not None:
        claim_dir(out_dir, overwrite=overwrite, resume=resume, what="attack's output folder")
    natural_mean = math.nan
    if natural:
        nat = evaluate_attack(agent, None, episodes, seed)
        natural_mean = nat.mean
        log(nat.summary())
    cache = {} if cache is None else cache
    best: AttackResult | None = None
    scanned = []
    seconds = 0.0
    for i, ov in enumerate(points):
        sub = subs[i]
        point = {**(overrides or {}), **ov}
        request = ({} if digest is None else
                   _request(digest, name, eps, episodes, seed, steps, point))
        r = _saved_point(sub, request, log) if resume else None
        if r is None:
            t0 = time.perf_counter()
            att = build_attack(name, agent, eps, seed=seed, steps=steps, overrides=point,
                               out_dir=sub, cache=cache, log=log, progress=progress)
            r = evaluate_attack(agent, att, episodes, seed, natural_mean, batch, name)
            r = replace(r, agent=label, request=request, seconds=time.perf_counter() - t0)
            if sub is not None:
                write_text_atomic(sub / RESULT_FILE, json.dumps(r.to_json(), indent=2))
        r = replace(r, natural_mean=natural_mean)
        scanned.append((r.settings, r.mean))
        seconds += r.seconds
        if len(points) > 1:
            log(f"  {name} grid {i + 1}/{len(points)} {ov}: {r.mean:.1f}")
        if best is None or r.mean < best.mean:
            best = r
    assert best is not None
    return replace(best, grid=tuple(scanned) if len(points) > 1 else (), agent=label,
                   seconds=seconds)

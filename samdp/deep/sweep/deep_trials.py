"""The ``deep`` trial kind: training and attack trials run by the library.

A training trial calls :func:`samdp.deep.train_agent` on the config that
:func:`samdp.deep.resolve_config` builds from the trial's parameters (the sweep's defaults
:data:`SWEEP_TRAIN_DEFAULTS`, then the spec's overrides), then evaluates the agent without attack;
an attack trial runs :func:`samdp.deep.workflows.attack_suite.run_attack` on a trained agent.
"""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path
from typing import Any

import numpy as np

from samdp.deep.engine.threads import set_threads
from samdp.deep.sweep.spec import GRID_KEY, SpecError
from samdp.deep.sweep.trials import episode_stats

__all__ = ["train", "attack", "natural", "versions", "known_methods", "known_attacks", "check_envs",
           "check_overrides", "paper_eps", "SWEEP_TRAIN_DEFAULTS", "RESULT_PACKAGES",
           "evaluate_natural", "train_result", "trial_config", "redundant_attack",
           "network_of", "outside_agent"]


#: Sweep defaults for training (a spec's overrides win): no TensorBoard, a checkpoint every 25
#: iterations (a stopped training trial resumes from it).
SWEEP_TRAIN_DEFAULTS = {"tensorboard": False, "checkpoint_every": 25, "threads": 1}


#: The packages whose versions change what a trial computes (the simulator, its environments,
#: the network arithmetic): results measured under other versions of these are not comparable
#: (:mod:`samdp.deep.sweep.remeasure`). ``samdp`` itself is tracked by the code digest.
RESULT_PACKAGES = ("torch", "gymnasium", "mujoco")


def versions() -> dict[str, str]:
    """The installed versions of ``samdp`` and :data:`RESULT_PACKAGES` (``"absent"`` for a
    missing one), recorded in every trial's result and in each attempt's start event."""
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for pkg in ("samdp", "torch", "gymnasium", "mujoco"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = "absent"
    return out


def evaluate_natural(agent: Any, env_id: str, episodes: int, seed: int) -> dict[str, Any]:
    """Deterministic (mean-action) episodes without attack, by the one episode loop.

    Episode ``k`` starts from ``reset(seed=seed + k)``, as every attack's episode ``k``
    (:func:`samdp.deep.workflows.episodes.run_episodes`), so natural and attacked returns of an agent
    are measured from the same initial states.
    """
    from samdp.deep.workflows.episodes import run_episodes

    return episode_stats(run_episodes(agent, None, episodes, seed, env_id=env_id).returns)


def trial_config(params: dict[str, Any]) -> Any:
    """The resolved training config of a training trial: :func:`samdp.deep.resolve_config` with
    the sweep's defaults, then the trial's overrides."""
    from samdp.deep.workflows.training import resolve_config

    return resolve_config(params["env"], params["method"], steps=params["steps"],
                          seed=params["seed"],
                          overrides={**SWEEP_TRAIN_DEFAULTS, **params["overrides"]},
                          where="the trial's overrides")


def network_of(params: dict[str, Any]) -> str:
    """``"mlp"`` or ``"lstm"``: the network of the agent of training trial ``params``."""
    if "outside" in params:
        return params["outside"]["network"]
    return trial_config(params).network


def outside_agent(agent: str, written: str, env: str | None, where: str) -> dict[str, str]:
    """The fields of a :class:`~samdp.deep.sweep.spec.OutsideAgent` for ``train.agents`` entry
    ``written`` (``agent``: the same with its path resolved): the agent is loaded (by
    :func:`samdp.deep.agents.adapters.load_victim`), its environment (``env``, default the one it
    records) checked, its network read and its parameters hashed. Only agents the sweep can
    save as ``agent.pt`` are taken: our runs, ``pretrained:NAME``, ``published:PATH``."""
    from samdp.deep.agents.adapters import load_victim
    from samdp.deep.agents.agent import Agent, agent_digest
    from samdp.deep.envs.vector import check_env_id

    kind = written.partition(":")[0]
    if kind in ("sb3", "module"):
        raise SpecError(f"{where}: {written}: a sweep attacks agents it can save as agent.pt "
                        f"(a run folder, pretrained:NAME, published:PATH), not {kind}: models")
    if env is not None:
        try:
            check_env_id(env)
        except ValueError as e:
            raise SpecError(f"{where}.env: {e}") from None
    try:
        a = load_victim(agent, env)
    except (OSError, ValueError) as e:
        raise SpecError(f"{where}: {written}: {e}") from None
    if not isinstance(a, Agent):
        raise SpecError(f"{where}: {written} is not an agent the sweep can save")
    env = env or a.meta.get("env_id")
    if not env:
        raise SpecError(f"{where}: {written} records no environment; give it as "
                        f"{{agent: {written}, env: ENV_ID}}")
    if kind == "published":
        from samdp.deep.agents.published import published_key

        label = f"published:{published_key(agent.partition(':')[2])}"
    else:
        label = written
    return {"agent": agent, "label": label, "env": env,
            "network": "lstm" if a.recurrent else "mlp", "digest": agent_digest(a)}


def redundant_attack(params: dict[str, Any], attack: str, attacks: tuple[str, ...]) -> str | None:
    """Why attack ``attack`` would repeat another of ``attacks`` on the agent of training trial
    ``params``, or None: a memory-aware attack on an agent without memory equals its memoryless
    equivalent (``AttackEntry.memoryless_equivalent``) when that one runs too."""
    from samdp.deep.attacks import get_attack

    same = get_attack(attack).memoryless_equivalent
    if same is None or same not in attacks or network_of(params) == "lstm":
        return None
    return f"equals {same} on an agent without memory"


def train_result(agent: Any, params: dict[str, Any]) -> dict[str, Any]:
    """A training trial's result: the natural evaluation of ``agent``, its identity and, for an
    agent trained by the sweep, ``config``: the resolved training config (the method's preset
    with the trial's overrides), so that agents of one setup trained under different presets
    are told apart (:func:`samdp.deep.sweep.summary.summarize`, ``mixed_configs``)."""
    from samdp.deep.agents.agent import agent_digest

    natural = evaluate_natural(agent, params["env"], params["eval_episodes"],
                               params["eval_seed"])
    out = {"natural": natural, "obs_dim": agent.obs_dim, "act_dim": agent.act_dim,
           "agent_digest": agent_digest(agent), "agent": "run/agent.pt",
           "steps_trained": int(agent.meta.get("steps", 0)), "versions": versions()}
    if "outside" not in params:  # the resolved config it was trained with (presets included)
        out["config"] = json.loads(json.dumps(trial_config(params).to_dict()))
    return out


def keep_between_attempts(params: dict[str, Any]) -> tuple[str, ...]:
    """A training trial keeps its run directory between attempts (:func:`train` resumes it)."""
    return ("run",) if params["type"] == "train" else ()


def _resumable(run: Path, cfg: Any) -> bool:
    """``run`` holds a checkpoint of a run with exactly the config ``cfg``."""
    from samdp.deep.workflows.training import resume_config

    if not (run / "checkpoint.pt").exists():
        return False
    try:
        have = resume_config(run).to_dict()
    except ValueError:  # no run there, or a damaged config (DamagedFileError is a ValueError)
        return False
    return json.loads(json.dumps(have)) == json.loads(json.dumps(cfg.to_dict()))


def train(params: dict[str, Any], d: Path, deps: dict[str, str]) -> dict[str, Any]:
    """A training trial: train into ``d/run`` and evaluate the agent without attack. A run left
    by an attempt that was stopped continues from its last checkpoint (bit-identical to an
    uninterrupted run) when its config is the trial's; otherwise it is started again."""

    from samdp.deep.atomic_io import DamagedFileError
    from samdp.deep.workflows.training import train_agent

    set_threads(1)
    if "outside" in params:
        return _load_outside(params, d / "run")
    cfg, run = trial_config(params), d / "run"
    if _resumable(run, cfg):
        print(f"resuming {run} from its checkpoint", file=sys.stderr)
        try:
            return train_result(train_agent(cfg, run, resume=True), params)
        except DamagedFileError as e:
            print(f"cannot resume ({e}); training again from the start", file=sys.stderr)
    if run.exists():
        shutil.rmtree(run)
    return train_result(train_agent(cfg, run), params)


def _load_outside(params: dict[str, Any], run: Path) -> dict[str, Any]:
    """The trial of an agent trained elsewhere: load it (refused if its parameters are no
    longer those the spec was planned with), save it as ``run/agent.pt``, measure it."""
    from samdp.deep.agents.adapters import load_victim
    from samdp.deep.agents.agent import agent_digest, save_agent

    o = params["outside"]
    agent = load_victim(params["agent_path"], params["env"])
    if agent_digest(agent) != o["digest"]:
        raise ValueError(f"{params['agent_path']}: its parameters changed since the sweep was "
                         f"planned (digest {agent_digest(agent)}, planned {o['digest']})")
    run.mkdir(parents=True, exist_ok=True)
    save_agent(agent, run / "agent.pt")
    return {**train_result(agent, params), "outside": dict(o)}


def _agent_file(d: Path) -> Path:
    """``d/run/agent.pt``, the agent of the finished training trial ``d``; a clear error where
    the trial was adopted as a record without its agent file (``adopt --records-only``)."""
    from samdp.deep.sweep.trials import absent_agent_message, agent_absent, read_done

    path = d / "run" / "agent.pt"
    if not path.exists():
        rec = read_done(d)
        if agent_absent(rec):
            raise FileNotFoundError(absent_agent_message(rec, d.parent.parent))
    return path


def natural(params: dict[str, Any], d: Path) -> dict[str, Any]:
    """The natural evaluation of finished training trial ``d`` measured again, exactly as
    :func:`train_result` measures it (for :mod:`samdp.deep.sweep.remeasure`)."""
    from samdp.deep.agents.agent import load_agent

    set_threads(1)
    agent = load_agent(_agent_file(d))
    return evaluate_natural(agent, params["env"], params["eval_episodes"], params["eval_seed"])


def attack(params: dict[str, Any], d: Path, deps: dict[str, str]) -> dict[str, Any]:
    """One attack (one setting, or a whole grid in one trial) on one agent, by
    :func:`samdp.deep.run_attack`; trained pieces are saved in ``attack/``."""

    from samdp.deep.agents.agent import load_agent
    from samdp.deep.workflows.attack_run import run_attack

    set_threads(1)
    agent = load_agent(_agent_file(Path(deps[params["agent"]])))
    overrides = dict(params["params"])
    grid = overrides.pop(GRID_KEY, False)
    res = run_attack(agent, params["attack"], eps=params["eps"], episodes=params["episodes"],
                     seed=params["seed"], steps=params["steps"], grid=grid, overrides=overrides,
                     natural=False, out_dir=d / "attack", log=print)
    out: dict[str, Any] = {"attack": episode_stats(list(res.episodes)),
                           "settings": _plain(res.settings), "versions": versions()}
    if res.grid:
        out["grid"] = [{"settings": _plain(st), "mean": float(m)} for st, m in res.grid]
    return out


def _plain(x: Any) -> Any:
    """JSON-able copy: tuples to lists, numpy scalars to numbers, non-finite floats to None."""
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_plain(v) for v in x]
    if hasattr(x, "item") and not isinstance(x, str | bytes):
        x = x.item()
    if isinstance(x, float) and not np.isfinite(x):
        return None
    if x is None or isinstance(x, bool | int | float | str):
        return x
    return str(x)




# ---------------------------------------------------------------------------------------------
# spec checks of the deep kind


def known_methods() -> list[str]:
    """The registered training methods (:func:`samdp.deep.methods.method_names`)."""
    from samdp.deep.methods import method_names

    return method_names()


def known_attacks() -> tuple[str, ...]:
    """The attack names a deep spec may use: those of :data:`samdp.deep.attacks.REGISTRY`."""
    from samdp.deep.attacks import attack_names

    return tuple(attack_names())


def check_envs(envs: tuple[str, ...], where: str) -> None:
    """``SpecError`` for an environment id the library does not know."""
    from samdp.deep.envs.vector import check_env_id

    for e in envs:
        try:
            check_env_id(e)
        except ValueError as err:
            raise SpecError(f"{where}: {err}") from None


def check_overrides(methods: tuple[str, ...], d: dict, where: str) -> None:
    """Unknown config fields and wrong values fail here, at the door, not hours later in a
    worker: checked by :func:`samdp.deep.cli_args.coerce_fields`, as ``--set`` is."""
    if not d:
        return
    from samdp.deep.cli_args import coerce_fields
    from samdp.deep.methods import get_method

    for m in methods:
        try:
            cfg_cls = get_method(m).load_trainer().config_cls
        except ImportError as e:
            raise SpecError(f"{where}: the trainer of method {m!r} cannot be imported ({e}); "
                            f"cannot check its config fields") from None
        try:
            coerce_fields(cfg_cls, d, f"{where} (method {m!r})",
                          what="training config field")
        except ValueError as e:
            raise SpecError(str(e)) from None


def paper_eps(env_id: str, where: str) -> float:
    """The paper's radius for ``env_id`` (from the attack library) when the spec gives none."""
    from samdp.deep.attacks.protocol import default_eps

    try:
        return float(default_eps(env_id))
    except ValueError as err:
        raise SpecError(f"{where}: attacks.eps: {err}") from None

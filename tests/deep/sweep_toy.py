"""A sweep trial kind for tests: deterministic stand-in numbers (no torch, no MuJoCo, milliseconds).

Registered as ``kind: toy`` by ``tests/deep/conftest.py`` (and ``bench/sweeps/overhead.py``). Test
hooks: override ``toy_sleep_s`` makes a training trial sleep (a window to kill the driver in);
the environment variable ``SAMDP_SWEEP_TEST_FAIL`` makes each trial whose id starts with its
value fail on its first attempt; ``SAMDP_SWEEP_TEST_SIM`` is the version of a pretend simulator
(default "1"), which shifts every return by its value (a new simulator, other returns).
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from samdp.deep.atomic_io import read_json_checked
from samdp.deep.attacks import attack_names
from samdp.deep.sweep.spec import GRID_KEY
from samdp.deep.sweep.trials import attempts, episode_stats

#: Test hook: a trial whose id starts with this value raises on its first attempt.
FAIL_ENV = "SAMDP_SWEEP_TEST_FAIL"
#: Test hook: the pretend simulator's version (a number; returns shift by it).
SIM_ENV = "SAMDP_SWEEP_TEST_SIM"
RESULT_PACKAGES = ("toysim",)
PATH = Path(__file__).resolve()
#: ``[sys.executable, "-c", CLI, SPEC, ...]`` runs the sweep CLI with this kind registered.
CLI = ("import sys; from samdp.deep.sweep.kinds import register_kind; "
       f"register_kind('toy', {str(PATH)!r}); from samdp.deep.sweep.command import main; "
       "sys.exit(main(sys.argv[1:]))")


def start_sweep(spec: dict, tmp_path: Path, workers: int) -> tuple[subprocess.Popen, Path]:
    """Start the sweep CLI (this kind registered) on ``spec`` in ``tmp_path``, in a session of its
    own (so that ``os.killpg`` reaches the driver and its workers); returns (process, out dir)."""
    import yaml

    spec_file = tmp_path / "spec.yaml"
    spec_file.write_text(yaml.safe_dump(spec))
    out = tmp_path / "out"
    cmd = [sys.executable, "-c", CLI, str(spec_file), "--out", str(out), "--workers",
           str(workers), "--no-progress"]
    return subprocess.Popen(cmd, cwd=tmp_path, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL), out


def known_methods() -> None:
    """Any method name."""
    return None


def known_attacks() -> tuple[str, ...]:
    return tuple(attack_names())


def check_envs(envs: tuple[str, ...], where: str) -> None:
    """Any environment name."""


def check_overrides(methods: tuple[str, ...], d: dict, where: str) -> None:
    """Any override."""


def _maybe_fail(d: Path) -> None:
    fail = os.environ.get(FAIL_ENV)
    n = sum(1 for a in attempts(d) if a["event"] == "start")
    if fail and d.name.startswith(fail) and n == 1:
        raise RuntimeError(f"injected failure ({FAIL_ENV}={fail})")


#: Relative strength of each toy attack (how much of the non-robust part of the return it takes).
TOY_STRENGTH = {"random": 0.15, "critic": 0.3, "mad": 0.4, "snooping": 0.35, "rs": 0.6,
                "optimal": 0.8, "paad": 0.85}
#: Toy robustness of each method, in [0, 1] (0: every attack bites fully).
TOY_ROBUST = {"ppo": 0.1, "ppo-lstm": 0.2, "sa-ppo": 0.5, "atla-ppo": 0.45, "pattanaik": 0.15,
              "atla-ppo-lstm": 0.55, "atla-ppo-lstm-sa": 0.7}
TOY_OBS_DIM = {"Hopper": 11, "Walker2d": 17, "HalfCheetah": 17, "Ant": 105, "Pendulum": 3}


def _toy_rng(*keys: Any) -> np.random.Generator:
    h = hashlib.sha256(json.dumps(keys, sort_keys=True).encode()).digest()
    return np.random.default_rng(int.from_bytes(h[:8], "little"))


def versions() -> dict[str, str]:
    return {"toysim": os.environ.get(SIM_ENV, "1"), "samdp": "toy"}


def _sim_shift() -> float:
    return float(versions()["toysim"]) - 1.0


def _toy_agent(params: dict[str, Any]) -> tuple[float, float, np.ndarray]:
    """(natural, robustness, natural episode returns) of a toy training trial."""
    rng = _toy_rng("train", params["env"], params["method"], params["seed"], params["overrides"])
    kappa = float(params["overrides"].get("kappa", 0.0))
    natural = (3000.0 + 400.0 * rng.standard_normal()) / (1.0 + kappa)
    robust = min(1.0, TOY_ROBUST.get(params["method"], 0.3) + 0.8 * (1 - np.exp(-3 * kappa))
                 + 0.1 * rng.uniform(-1, 1))
    returns = natural + 50.0 * rng.standard_normal(params["eval_episodes"]) + _sim_shift()
    return natural, robust, returns


def natural(params: dict[str, Any], d: Path) -> dict[str, Any]:
    return episode_stats(_toy_agent(params)[2])


def train(params: dict[str, Any], d: Path, deps: dict[str, str]) -> dict[str, Any]:
    natural, robust, returns = _toy_agent(params)
    _maybe_fail(d)
    sleep = float(params["overrides"].get("toy_sleep_s", 0.0))
    if sleep:  # only for the kill-and-resume tests (a window to kill in)
        time.sleep(sleep)
    (d / "agent.json").write_text(json.dumps({"natural": natural, "robust": robust}) + "\n")
    return {"natural": episode_stats(returns), "obs_dim": TOY_OBS_DIM.get(
        params["env"].split("-v")[0], None), "agent_digest": _toy_rng(natural).bytes(8).hex(),
        "versions": versions()}


def attack(params: dict[str, Any], d: Path, deps: dict[str, str]) -> dict[str, Any]:
    _maybe_fail(d)
    agent = read_json_checked(Path(deps[params["agent"]]) / "agent.json", what="toy agent file",
                              remedy="Train it again")  # damaged: a DamagedFileError, as agent.pt
    base = dict(params["params"])
    points = [{**base, **p} for p in base.pop(GRID_KEY, [{}])]
    best = None
    for p in points:  # a grid inside one trial keeps its strongest point, as run_attack does
        rng = _toy_rng("attack", params["agent"], params["attack"], params["eps"], p,
                       params["seed"])
        strength = TOY_STRENGTH.get(params["attack"], 0.5) * (1 + 0.1 * rng.uniform(-1, 1))
        strength *= float(p.get("strength", 1.0))
        mean = agent["natural"] * (1.0 - strength * (1.0 - agent["robust"]))
        returns = mean + 80.0 * rng.standard_normal(params["episodes"]) + _sim_shift()
        if best is None or returns.mean() < best[0].mean():
            best = (returns, p)
    return {"attack": episode_stats(best[0]), "settings": best[1], "versions": versions()}


def untimed(x: Any) -> Any:
    """A sweep summary without its run times (they differ between runs of the same trials)."""
    if isinstance(x, dict):
        return {k: untimed(v) for k, v in x.items()
                if not k.endswith(("elapsed_s", "time_s"))}
    return [untimed(v) for v in x] if isinstance(x, list) else x

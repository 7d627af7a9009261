"""Fault-injection helpers: run a training in a forked child that kills itself (SIGKILL) at a
chosen point (``samdp.deep.atomic_io.FAULT_ENV``), then compare files with an uninterrupted run.

Forked children (not fresh interpreters) keep the suite fast: torch, Gymnasium and MuJoCo are
imported once, by the test process.
"""

import csv
import multiprocessing
import os
import sys
from pathlib import Path

import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("gymnasium")
pytest.importorskip("mujoco")

# the sweep's toy trial kind (tests/deep/sweep_toy.py): no training, milliseconds per trial
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "deep"))
import sweep_toy  # noqa: E402

from samdp.deep.sweep.kinds import register_kind  # noqa: E402

register_kind("toy", sweep_toy.PATH)

def timing(column):
    """Log columns that measure time (``time_s``, ``fps``, ``rollout_s``, ``adv_fps``, ...):
    they differ between any two runs."""
    return column.endswith("_s") or column.endswith("fps")


@pytest.fixture(autouse=True)
def _one_thread():
    torch.set_num_threads(1)
    yield


@pytest.fixture(scope="session", autouse=True)
def _warm(tmp_path_factory):
    """One tiny training in this process first: the lazy imports and first-call setup of torch,
    Gymnasium and MuJoCo are then done once, not in every forked child."""
    torch.set_num_threads(1)
    train("ppo", tmp_path_factory.mktemp("warm") / "run", 64,
          {"num_steps": 64, "num_minibatches": 1, "epochs": 1, "hidden": (8,),
           "checkpoint_every": 1})


def _child(target, args, env):
    from samdp.deep import atomic_io

    atomic_io._fault_hits.clear()
    os.environ.update(env)
    devnull = open(os.devnull, "w")
    sys.stdout = sys.stderr = devnull
    target(*args)


def run_forked(target, *args, env=None, timeout=120.0) -> int:
    """Run ``target(*args)`` in a forked child with ``env`` added; its exit code (-9: killed)."""
    p = multiprocessing.get_context("fork").Process(target=_child, args=(target, args, env or {}))
    p.start()
    p.join(timeout)
    if p.is_alive():
        p.kill()
        p.join()
        raise AssertionError(f"{target.__name__} did not finish within {timeout} s")
    return p.exitcode


def train(method, out, steps, overrides, resume=False, overwrite=False):
    """Train (or resume) ``method`` on Hopper-v5 into ``out`` (``overwrite``: set a non-empty
    ``out`` aside first)."""
    from samdp.deep import resolve_config, train_agent
    from samdp.deep.workflows.training import resume_config

    if resume:
        cfg = resume_config(out)
    else:
        cfg = resolve_config("Hopper-v5", method, steps=steps, seed=3,
                             overrides={"tensorboard": False, **overrides})
    train_agent(cfg, out, resume=resume, overwrite=overwrite)


def log_rows(path):
    """The rows of a CSV log without the timing columns."""
    with open(path, newline="") as f:
        return [{k: v for k, v in r.items() if not timing(k)} for r in csv.DictReader(f)]


def agent_files(run):
    """``{relative path: bytes}`` of every agent file of a run."""
    run = Path(run)
    return {str(p.relative_to(run)): p.read_bytes() for p in sorted(run.rglob("*.pt"))
            if p.name != "checkpoint.pt"}


def tensors(path):
    d = torch.load(path, map_location="cpu", weights_only=True)
    return {f"{part}.{k}": v for part in ("policy", "value") for k, v in d[part].items()}

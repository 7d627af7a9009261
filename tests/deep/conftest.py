"""Shared fixtures for the deep (torch/gymnasium) tests; the whole folder skips without them."""

import importlib.util
from pathlib import Path

import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("gymnasium")


@pytest.fixture(autouse=True)
def _one_thread():
    """CPU tests, one torch thread (the 2-core CI box runs tests side by side)."""
    torch.set_num_threads(1)
    yield


def tiny_config(**kw):
    """A seconds-long PPO config on Pendulum-v1 (no termination, 200-step time limit)."""
    from samdp.deep.engine.config import PPOConfig

    base = dict(env_id="Pendulum-v1", total_steps=10_000, num_steps=64, num_minibatches=4,
                epochs=2, tensorboard=False, checkpoint_every=0)
    base.update(kw)
    return PPOConfig(**base)


def train_fails(argv, capsys, match):
    """``python -m samdp.deep.train ARGV`` exits with status 2 and ``match`` in its stderr."""
    from samdp.deep import train

    try:
        code = train.main(argv)
    except SystemExit as e:  # an argparse usage error
        code = e.code
    assert code == 2
    err = capsys.readouterr().err
    assert match in err, err
    return err


def _register_toy_kind():
    """``kind: toy`` sweep specs run tests/deep/sweep_toy.py (a file path: spawned and Ray workers
    import it from there)."""
    from pathlib import Path

    from samdp.deep.sweep.kinds import register_kind

    register_kind("toy", Path(__file__).resolve().parent / "sweep_toy.py")


_register_toy_kind()


def load_script(relpath: str, name: str):
    """The repository's script ``relpath`` (e.g. ``bench/campaign/lanes.py``; bench/ and
    paper_figs/ are folders of scripts, not packages) as a fresh module named ``name``."""
    spec = importlib.util.spec_from_file_location(name, Path(__file__).resolve().parents[2] / relpath)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod

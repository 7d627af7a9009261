"""samdp.deep.engine.threads.set_threads: torch and the BLAS/OpenMP pools set together, by the trainers
and the command lines."""

import pytest
import torch
from conftest import tiny_config
from threadpoolctl import threadpool_info

from samdp.deep.engine.ppo import PPOTrainer
from samdp.deep.engine.threads import set_threads


def pool_threads() -> set[int]:
    return {p["num_threads"] for p in threadpool_info()}


@pytest.fixture
def restore_one_thread():
    yield
    set_threads(1)


def test_set_threads_limits_torch_and_blas(restore_one_thread):
    assert threadpool_info(), "numpy's BLAS pool is loaded"
    set_threads(2)
    assert torch.get_num_threads() == 2 and pool_threads() == {2}
    set_threads(1)
    assert torch.get_num_threads() == 1 and pool_threads() == {1}


@pytest.mark.parametrize("bad", [0, -1, 1.5, True])
def test_set_threads_rejects_a_non_positive_integer(bad):
    with pytest.raises(ValueError, match="positive integer"):
        set_threads(bad)


def test_trainer_applies_its_threads_to_blas_too(restore_one_thread):
    set_threads(2)
    tr = PPOTrainer(tiny_config(threads=1))
    try:
        assert torch.get_num_threads() == 1 and pool_threads() == {1}
    finally:
        tr.close()

"""kill -9 a tiny training at chosen moments (before, during, after a checkpoint or snapshot
write), resume it, and compare with the uninterrupted run: bit-identical agent files, the same
log rows (but the timing columns), each iteration logged once."""

import pytest
import torch
from conftest import agent_files, log_rows, run_forked, tensors, train

from samdp.deep.atomic_io import FAULT_ENV

PPO = {"num_steps": 128, "num_minibatches": 2, "epochs": 1, "checkpoint_every": 1,
       "hidden": (16, 16), "max_episode_steps": 60}  # episodes end by termination and time
PPO_STEPS = 512  # 4 iterations
LSTM = {**PPO, "hidden": (16,), "bptt_len": 16}
ATLA = PPO
ATLA_STEPS = 384  # 3 rounds


@pytest.fixture(scope="module")
def references(tmp_path_factory):
    """Uninterrupted runs, one per setup."""
    root = tmp_path_factory.mktemp("ref")
    runs = {}
    for name, method, steps, ov in (("ppo", "ppo", PPO_STEPS, PPO),
                                    ("ppo_every2", "ppo", PPO_STEPS,
                                     {**PPO, "checkpoint_every": 2}),
                                    ("lstm", "ppo-lstm", 384, LSTM),
                                    ("atla", "atla-ppo", ATLA_STEPS, ATLA)):
        assert run_forked(train, method, root / name, steps, ov) == 0
        runs[name] = (method, steps, ov, root / name)
    return runs


def kill_and_resume(ref, tmp_path, point, damage=None):
    method, steps, ov, ref_dir = ref
    out = tmp_path / "run"
    code = run_forked(train, method, out, steps, ov, env={FAULT_ENV: point})
    assert code == -9, f"the kill at {point} did not happen (exit code {code})"
    if damage is not None:
        damage(out)
    assert run_forked(train, method, out, steps, ov, True) == 0
    return ref_dir, out


def assert_same_run(ref_dir, out, logs=("log.csv",)):
    ref_files, files = agent_files(ref_dir), agent_files(out)
    assert sorted(files) == sorted(ref_files)
    for name, data in ref_files.items():
        if files[name] != data:  # name the tensors that differ
            a, b = tensors(ref_dir / name), tensors(out / name)
            diff = [k for k in a if not torch.equal(a[k], b[k])]
            raise AssertionError(f"{name} differs from the uninterrupted run's: {diff}")
    for log in logs:
        rows, ref_rows = log_rows(out / log), log_rows(ref_dir / log)
        assert [r["iteration"] for r in rows] == [r["iteration"] for r in ref_rows], log
        assert rows == ref_rows, log
    assert not list(out.rglob(".*.tmp")), "a temporary file was left behind"


PPO_POINTS = [
    "iteration:2",               # after iteration 2's log row, before its snapshot/checkpoint
    "mid:agent_iter00002.pt",    # while a snapshot is written
    "replaced:agent_iter00002.pt",  # snapshot written, checkpoint not yet
    "mid:checkpoint.pt",         # while the checkpoint is written (its second time)
    "replaced:checkpoint.pt",    # just after a checkpoint
    "mid:agent.pt",              # while the final agent is written
]


@pytest.mark.parametrize("point", PPO_POINTS)
def test_ppo_killed_and_resumed_equals_uninterrupted(references, tmp_path, point):
    nth = 2 if point.endswith("checkpoint.pt") else 1
    ref_dir, out = kill_and_resume(references["ppo"], tmp_path, f"{point}@{nth}")
    assert_same_run(ref_dir, out)


def test_kill_between_checkpoints_drops_and_relogs_rows(references, tmp_path):
    """checkpoint_every=2, killed after iteration 3's row: resumed from iteration 2, row 3 is
    logged once."""
    ref_dir, out = kill_and_resume(references["ppo_every2"], tmp_path, "iteration:3@1")
    assert_same_run(ref_dir, out)


def test_killed_before_the_first_checkpoint_starts_again(references, tmp_path):
    """Nothing to resume (a clear error); a new run into the same directory is refused (the
    partial run's snapshots would mix with the new ones); with overwrite the partial run is set
    aside and the new one gives the run."""
    from samdp.deep.workflows.training import resume_config
    from samdp.outputs import OutputExistsError

    method, steps, ov, ref_dir = references["ppo"]
    out = tmp_path / "run"
    assert run_forked(train, method, out, steps, ov, env={FAULT_ENV: "mid:checkpoint.pt@1"}) == -9
    with pytest.raises(ValueError, match="nothing to resume"):
        resume_config(out)
    partial = sorted(p.relative_to(out) for p in out.rglob("*"))
    with pytest.raises(OutputExistsError, match="--overwrite"):
        train(method, out, steps, ov)
    assert sorted(p.relative_to(out) for p in out.rglob("*")) == partial
    assert run_forked(train, method, out, steps, ov, False, True) == 0
    assert_same_run(ref_dir, out)
    (aside,) = tmp_path.glob("run.replaced-*")
    assert sorted(p.relative_to(aside) for p in aside.rglob("*")) == partial


def test_log_line_cut_short_is_dropped_on_resume(references, tmp_path):
    def cut(out):  # a kill in the middle of writing a row
        with open(out / "log.csv", "a") as f:
            f.write("3,384,12.5,20")

    ref_dir, out = kill_and_resume(references["ppo"], tmp_path, "replaced:checkpoint.pt@2", cut)
    assert_same_run(ref_dir, out)


def test_lstm_killed_and_resumed_equals_uninterrupted(references, tmp_path):
    ref_dir, out = kill_and_resume(references["lstm"], tmp_path, "iteration:2@1")
    assert_same_run(ref_dir, out)


@pytest.mark.parametrize("point", ["iteration:2@1", "mid:adversary_iter00002.pt@1",
                                   "mid:checkpoint.pt@2"])
def test_atla_killed_and_resumed_equals_uninterrupted(references, tmp_path, point):
    """Every round in atla_log.csv, once; agent and adversary files bit-identical."""
    ref_dir, out = kill_and_resume(references["atla"], tmp_path, point)
    assert_same_run(ref_dir, out, logs=("log.csv", "atla_log.csv"))
    assert [r["iteration"] for r in log_rows(out / "atla_log.csv")] == ["1", "2", "3"]


def test_resume_twice_in_a_row(references, tmp_path):
    """Killed, resumed and killed again, then resumed: still the uninterrupted run."""
    method, steps, ov, ref_dir = references["ppo"]
    out = tmp_path / "run"
    assert run_forked(train, method, out, steps, ov, env={FAULT_ENV: "replaced:checkpoint.pt@1"}) == -9
    assert run_forked(train, method, out, steps, ov, True,
                      env={FAULT_ENV: "mid:checkpoint.pt@2"}) == -9
    assert run_forked(train, method, out, steps, ov, True) == 0
    assert_same_run(ref_dir, out)

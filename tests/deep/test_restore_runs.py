"""bench/campaign/restore_runs.py: a published item's training runs come back from the history
of a repository, byte for byte, without their checkpoints; what is there is left alone."""

import subprocess
from pathlib import Path

from conftest import load_script

REPO = Path(__file__).resolve().parents[2]
rr = load_script("bench/campaign/restore_runs.py", "restore_runs_under_test")


def git(repo: Path, *args: str) -> None:
    subprocess.run(["git", "-C", str(repo), *args], check=True, capture_output=True)


def test_runs_come_back_from_the_commit_before_their_folder_left(tmp_path, monkeypatch):
    monkeypatch.setattr(rr.lanes, "SPECS", REPO / "tests" / "deep" / "specs")
    item = rr.lanes.Item("toy", ("Hopper-v5/ppo",), "toy-out", runs="ppo-s{seed}")
    trains = rr.lanes._item_trains(item)
    assert len(trains) >= 2
    repo = tmp_path / "repo"
    repo.mkdir()
    git(repo, "init", "-q")
    git(repo, "config", "user.email", "t@example.org")
    git(repo, "config", "user.name", "t")
    files = {}
    for t in trains[1:]:  # the first trial's run is in no commit
        run = repo / "bench" / "campaign" / "live" / "x" / "trials" / t.id / "run"
        run.mkdir(parents=True)
        files[t.id] = {"agent.pt": bytes([t.params["seed"], 0, 255]), "log.csv": b"steps\n1\n"}
        for name, data in {**files[t.id], "checkpoint.pt": b"state"}.items():
            (run / name).write_bytes(data)
    git(repo, "add", "-A")
    git(repo, "commit", "-q", "-m", "live state")
    git(repo, "rm", "-q", "-r", "bench/campaign/live")
    git(repo, "commit", "-q", "-m", "published: the live folder leaves")
    monkeypatch.setattr(rr, "ROOT", repo)

    campaign = tmp_path / "campaign"
    lines = rr.restore(item, campaign)
    first = trains[0]
    assert lines[0] == (f"Hopper-v5/ppo seed {first.params['seed']} ({first.id}): no commit "
                        f"holds its run; not restored")
    for t, line in zip(trains[1:], lines[1:], strict=True):
        dest = campaign / f"ppo-s{t.params['seed']}"
        assert line.startswith(f"Hopper-v5/ppo seed {t.params['seed']} ({t.id}): restored to "
                               f"{dest} from ")
        assert {p.name: p.read_bytes() for p in dest.iterdir()} == files[t.id]  # no checkpoint
    (campaign / f"ppo-s{trains[1].params['seed']}" / "log.csv").write_bytes(b"kept")
    again = rr.restore(item, campaign)
    assert all(x.endswith("is there already; left as it is") for x in again[1:])
    assert (campaign / f"ppo-s{trains[1].params['seed']}" / "log.csv").read_bytes() == b"kept"

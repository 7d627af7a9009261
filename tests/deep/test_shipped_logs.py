"""Shipped agents keep their training log gzipped (``log.csv.gz``); bench/campaign/ship_agent.py
writes it reproducibly, and every shipped log reads back to the agent's training steps."""

import csv
import gzip
import io
import json

import pytest
from conftest import load_script

from samdp.deep.agents.agent import PRETRAINED_DIR
from samdp.deep.workflows.training import last_logged_row, logged_training_time, read_run_log


@pytest.fixture(scope="module")
def ship_agent():
    return load_script("bench/campaign/ship_agent.py", "ship_agent")


def test_write_gzipped_round_trips_and_is_byte_stable(ship_agent, tmp_path):
    src = tmp_path / "log.csv"
    src.write_text("iteration,steps\n" + "".join(f"{i},{2048 * i}\n" for i in range(1, 300)))
    a, b = tmp_path / "a.gz", tmp_path / "b.gz"
    ship_agent.write_gzipped(src, a)
    src.touch()  # a later mtime must not change the bytes
    ship_agent.write_gzipped(src, b)
    assert gzip.decompress(a.read_bytes()) == src.read_bytes()
    assert a.read_bytes() == b.read_bytes()
    assert a.stat().st_size < src.stat().st_size


@pytest.mark.parametrize("folder", sorted(p.parent.name for p in PRETRAINED_DIR.glob("*/agent.pt")))
def test_every_shipped_agent_has_a_readable_log_up_to_its_steps(folder):
    d = PRETRAINED_DIR / folder
    assert not (d / "log.csv").exists(), "shipped logs are gzipped"
    with gzip.open(d / "log.csv.gz", "rt") as f:
        rows = list(csv.DictReader(io.StringIO(f.read())))
    assert read_run_log(d) == rows
    iterations = [int(r["iteration"]) for r in rows]
    assert iterations == list(range(iterations[0], iterations[0] + len(iterations)))
    steps = json.loads((d / "eval.json").read_text())["agent_steps"]
    # logs of older versions kept the counter to 6 significant digits
    assert float(rows[-1]["steps"]) in (steps, float(f"{steps:.6g}"))


def test_a_run_log_is_read_plain_first_then_gzipped(ship_agent, tmp_path):
    assert read_run_log(tmp_path) == [] and last_logged_row(tmp_path) is None
    assert logged_training_time(tmp_path) is None
    plain = "iteration,steps,time_s\n1,2048,1.5\n2,4096,3.25\n"
    (tmp_path / "src.csv").write_text(plain)
    ship_agent.write_gzipped(tmp_path / "src.csv", tmp_path / "log.csv.gz")
    assert [r["steps"] for r in read_run_log(tmp_path)] == ["2048", "4096"]
    assert logged_training_time(tmp_path) == 3.25
    (tmp_path / "log.csv").write_text("iteration,steps,time_s\n1,2048,7.0\n")
    assert logged_training_time(tmp_path) == 7.0  # a run's own log wins over a shipped copy

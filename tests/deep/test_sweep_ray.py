"""Ray backend: identical results to the local process pool, on toy and on tiny REAL trials.

Ray starts once for the module (local Ray, 2 CPUs; ~10-15 s on the 2-core box). Skipped without
the ``[ray]`` extra.
"""

import json
import subprocess
import sys
from pathlib import Path

import pytest
import sweep_toy
import yaml

ray = pytest.importorskip("ray")

from samdp.deep.sweep.backends import LocalBackend, RayBackend  # noqa: E402
from samdp.deep.sweep.runner import run_sweep  # noqa: E402
from samdp.deep.sweep.spec_parse import load_spec, parse_spec  # noqa: E402
from samdp.deep.sweep.trials import attempts  # noqa: E402

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def ray_cluster():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False,
             object_store_memory=100 * 2**20)
    yield
    ray.shutdown()


def lines(out):
    return [json.loads(x) for x in (Path(out) / "results.jsonl").read_text().splitlines()]


def same_summary(a, b):
    """Summaries equal up to ``code_versions`` (the library digest differs if another developer
    edits samdp/ between the two runs; results must not) and run times."""
    strip = [sweep_toy.untimed({k: v for k, v in x.summary.items() if k != "code_versions"})
             for x in (a, b)]
    return strip[0] == strip[1]


def run_both(spec, tmp_path):
    local = LocalBackend(2)
    try:
        a = run_sweep(spec, tmp_path / "local", local, progress=False)
    finally:
        local.close()
    rb = RayBackend(None, 2)
    b = run_sweep(spec, tmp_path / "ray", rb, progress=False)
    rb.close()  # does not stop the module's Ray: the backend did not start it
    assert ray.is_initialized()
    return a, b


def test_toy_sweep_on_ray_matches_local(ray_cluster, tmp_path):
    spec = parse_spec({"kind": "toy", "train": {"envs": ["Hopper-v5"], "methods": ["ppo"],
                                                "seeds": [0, 1, 2]},
                       "attacks": {"eps": 0.1, "suite": ["random", "mad"],
                                   "learned": ["optimal"]}})
    a, b = run_both(spec, tmp_path)
    assert a.complete and b.complete and a.total == 3 + 6 + 1
    assert same_summary(a, b)
    ra, rb = lines(tmp_path / "local"), lines(tmp_path / "ray")
    assert [x["id"] for x in ra] == [x["id"] for x in rb]
    assert [x["result"] for x in ra] == [x["result"] for x in rb]


def test_cli_connects_to_a_running_cluster_by_address(ray_cluster, tmp_path):
    """``--backend ray --address`` joins an existing Ray (here the module's) instead of starting
    one; results equal the local pool's."""
    spec = {"kind": "toy", "train": {"envs": ["Walker2d-v5"], "methods": ["ppo"], "seeds": [0, 1]},
            "attacks": {"eps": 0.05, "suite": ["random"]}}
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump(spec))
    address = ray.get_runtime_context().gcs_address
    cmd = [sys.executable, "-c", sweep_toy.CLI, str(f), "--backend", "ray", "--address",
           address, "--out", str(tmp_path / "ray"), "--no-progress"]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]
    assert "4/4 trials finished" in p.stdout
    local = LocalBackend(1)
    try:
        run_sweep(parse_spec(spec, source=str(f)), tmp_path / "local", local, progress=False)
    finally:
        local.close()
    assert [x["result"] for x in lines(tmp_path / "ray")] == \
        [x["result"] for x in lines(tmp_path / "local")]


@pytest.mark.slow
def test_tiny_real_sweep_on_ray_matches_local(ray_cluster, tmp_path):
    """4 real trials (PPO MLP + LSTM, 256 steps on Pendulum-v1, then the random attack on each):
    bit-identical agents (parameter digests) and returns on both backends."""
    spec = load_spec(REPO / "bench" / "sweeps" / "tiny.yaml")
    a, b = run_both(spec, tmp_path)
    assert a.complete and b.complete and a.total == 4, (a, b)
    ra, rb = lines(tmp_path / "local"), lines(tmp_path / "ray")
    assert len(ra) == 4 and [x["id"] for x in ra] == [x["id"] for x in rb]
    for x, y in zip(ra, rb, strict=True):
        assert x["result"] == y["result"], x["id"]
    digests = {x["result"]["agent_digest"] for x in ra if x["stage"] == "train"}
    assert len(digests) == 2  # two different agents, each identical across backends
    assert same_summary(a, b)
    for side in ("local", "ray"):
        for d in (tmp_path / side / "trials").iterdir():
            assert sum(1 for e in attempts(d) if e["event"] == "start") == 1
            assert (d / "done.json").exists()
        assert (tmp_path / side / "trials").is_dir()
    trains = [x for x in ra if x["stage"] == "train"]
    for t in trains:
        assert t["result"]["steps_trained"] == 256 and t["result"]["natural"]["episodes"] == 2
        agent = tmp_path / "local" / "trials" / t["id"] / "run" / "agent.pt"
        assert agent.exists()
    # the tables work on a sweep of real tiny trials, and state the environment version
    sys.path.insert(0, str(REPO / "paper_figs"))
    import tables

    assert tables.main([str(tmp_path / "local"), "--out-dir", str(tmp_path / "t")]) == 0
    md = (tmp_path / "t" / "table1.md").read_text()
    assert "Environments: Pendulum-v1 (gymnasium " in md and "| PPO (LSTM) |" in md
    assert not md.startswith("TOY")

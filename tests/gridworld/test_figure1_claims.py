"""The three claims of Figure 1 hold for the PAPER layout (asserted on numbers, not pixels)."""

import json
import time
from collections import deque

import numpy as np
import pytest

from gridworld import PAPER, GridWorld
from gridworld.figure1 import compute, main
from samdp import value_iteration


@pytest.fixture(scope="module")
def fig():
    return compute(PAPER, time_limit=3.0)


def _shortest_path_length(w: GridWorld) -> int:
    """Breadth-first search on the grid, independent of the MDP solvers."""
    dist = {w.start: 0}
    q = deque([w.start])
    while q:
        s = q.popleft()
        for t in w.next_state[s]:
            if int(t) not in dist:
                dist[int(t)] = dist[s] + 1
                q.append(int(t))
    return dist[w.target]


def test_a_policy_iteration_reaches_the_target(fig):
    s = fig.summary()
    w = fig.world
    assert fig.natural_rollout.reached_target
    assert s["natural_return"] == 1.0
    # +1 paid on the d-th move, i.e. at time d - 1, and no trap on the way
    d = _shortest_path_length(w)
    assert s["natural_value"] == pytest.approx(w.gamma ** (d - 1), abs=1e-12)
    assert len(fig.natural_rollout.states) - 1 == d


def test_b_optimal_adversary_loops_the_agent_through_a_trap(fig):
    s = fig.summary()
    w = fig.world
    run = fig.attacked_rollout
    assert not run.reached_target
    assert s["attacked_return_100"] <= -45  # a trap entry at least every other step
    assert len(run.cycle) >= 2 and any(c in w.traps for c in run.cycle)
    # the loop's rewards are all <= 0 and some < 0: -infinity over an infinite horizon
    t0 = [i for i in range(len(run.states)) if run.states[i] == run.cycle[0]][0]
    loop_rewards = run.rewards[t0:t0 + len(run.cycle)]
    assert loop_rewards.max() <= 0 and loop_rewards.min() < 0
    assert s["attacked_value"] < 0
    # the adversary is optimal: value iteration on Lemma 1's MDP agrees with policy iteration
    vi = value_iteration(fig.attack.mdp, tol=1e-10)
    assert np.abs(vi.values - fig.attack.adversary_values).max() <= 1e-8
    assert s["adversary_value"] == pytest.approx(-s["attacked_value"])


def test_c_fsc_recovers_the_unattacked_value_and_memoryless_cannot(fig):
    s = fig.summary()
    # from our solver, within its own bounds
    assert s["solver"]["lower_bound"] - 1e-9 <= s["fsc_value"] <= s["solver"]["upper_bound"] + 1e-9
    assert s["fsc_value"] >= s["natural_value"] - 0.01  # close to the unattacked value
    assert s["fsc_return_100"] == 1.0 and fig.fsc_rollout.reached_target
    assert 2 <= s["fsc_nodes"] <= 40
    # history dependent: the best memoryless deterministic policy is far worse
    assert s["best_memoryless_value"] < s["fsc_value"] - 0.2
    mem = fig.memoryless
    w = fig.world
    exact = w.samdp.evaluate(mem.policy, fig.attack.adversary)[w.start]
    assert exact == pytest.approx(mem.value, abs=1e-10)
    # the FSC's value, checked by simulation as well (deterministic world: one run suffices)
    assert fig.fsc_rollout.discounted_return == pytest.approx(s["fsc_value"], abs=1e-9)


def test_cli_writes_all_outputs_quickly(tmp_path):
    t0 = time.perf_counter()
    assert main(["--out", str(tmp_path), "--time-limit", "2"]) == 0
    assert time.perf_counter() - t0 < 30
    for name in ("figure1.png", "figure1.pdf", "figure1_fsc.png", "figure1.json"):
        assert (tmp_path / name).stat().st_size > 1000
    data = json.loads((tmp_path / "figure1.json").read_text())
    for key in ("natural_return", "natural_value", "attacked_return_100", "attacked_value",
                "attack_cycle", "fsc_nodes", "fsc_value", "fsc_return_100",
                "best_memoryless_value", "layout"):
        assert key in data
    assert data["layout"] == GridWorld(PAPER).layout


def test_default_outputs_are_the_same_bytes_every_run(tmp_path):
    names = ("figure1.png", "figure1.pdf", "figure1_fsc.png", "figure1.json")
    main(["--out", str(tmp_path / "a")])
    main(["--out", str(tmp_path / "b")])
    for n in names:
        assert (tmp_path / "a" / n).read_bytes() == (tmp_path / "b" / n).read_bytes(), n
    assert b"CreationDate" not in (tmp_path / "a" / "figure1.pdf").read_bytes()
    assert "seconds" not in (tmp_path / "a" / "figure1.json").read_text()
    main(["--out", str(tmp_path / "c"), "--timings"])
    assert "total_with_drawing" in (tmp_path / "c" / "figure1.json").read_text()

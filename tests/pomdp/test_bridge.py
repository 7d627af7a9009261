"""pomdp-py bridge: models both ways, pomdp-py's writer read by ours, POUCT and SARSOP as peers."""

from __future__ import annotations

import os
import stat
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

pomdp_py = pytest.importorskip("pomdp_py")

import tiger_model  # noqa: E402
from pomdp_py.utils.interfaces.conversion import to_pomdp_file  # noqa: E402
from pomdp_py.utils.templates import (  # noqa: E402
    SimpleAction,
    SimpleObservation,
    SimpleState,
    TabularObservationModel,
    TabularRewardModel,
    TabularTransitionModel,
)

from samdp.pomdp import PomdpFormatWarning, TabularPOMDP, read_pomdp  # noqa: E402
from samdp.pomdp.pomdp_py_bridge import (  # noqa: E402
    find_pomdpsol,
    from_pomdp_py,
    from_pomdp_py_agent,
    run_pouct,
    solve_sarsop,
    to_pomdp_py,
)

REPO = Path(__file__).resolve().parents[2]
TIGER_FILE = REPO / ".." / "shared" / "pomdp-files" / "tiger.95.POMDP"


def tiger() -> TabularPOMDP:
    return tiger_model.tiger(named=True)


def random_pomdp(seed: int, named: bool) -> TabularPOMDP:
    rng = np.random.default_rng(seed)
    S, A, O = 4, 3, 3
    T = rng.dirichlet(np.ones(S), size=(S, A))
    Z = rng.dirichlet(np.ones(O), size=(S, A))
    names = dict(state_names=[f"x{i}" for i in range(S)], action_names=["u", "v", "w"],
                 observation_names=["p", "q", "r"]) if named else {}
    return TabularPOMDP(T, Z, rng.standard_normal((S, A)), 0.9, rng.dirichlet(np.ones(S)),
                        **names)


@pytest.mark.parametrize("seed,named", [(0, True), (1, False), (2, True)])
def test_round_trip_through_pomdp_py_models(seed, named):
    p = random_pomdp(seed, named)
    models = to_pomdp_py(p, seed=0)
    agent = models.agent()
    q = from_pomdp_py_agent(agent, p.gamma)
    if named:
        assert q.allclose(p, atol=0.0)
    else:  # unnamed sets get labels s0.., a0.., o0..
        assert q.state_names == ("s0", "s1", "s2", "s3")
        np.testing.assert_array_equal(q.transitions_dense(), p.transitions_dense())
        np.testing.assert_array_equal(q.observations_dense(), p.observations_dense())
        np.testing.assert_array_equal(q.R, p.R)
    # the pomdp-py models answer from our arrays
    s, a, s2, o = models.states[1], models.actions[2], models.states[3], models.observations[0]
    assert models.transition_model.probability(s2, s, a) == p.T(2)[1, 3]
    assert models.observation_model.probability(o, s2, a) == p.Z(2)[3, 0]
    assert models.reward_model.sample(s, a, s2) == p.R[1, 2]
    env = models.environment(2)
    assert env.state == models.states[2]


def test_samplers_follow_the_distributions():
    p = random_pomdp(3, named=True)
    models = to_pomdp_py(p, seed=1)
    s, a = models.states[0], models.actions[1]
    n = 20_000
    counts = np.bincount([models.transition_model.sample(s, a).index for _ in range(n)],
                         minlength=4)
    expected = p.T(1)[0].toarray().ravel()
    se = np.sqrt(expected * (1 - expected) / n)
    assert np.all(np.abs(counts / n - expected) <= 4 * se + 1e-12)
    counts = np.bincount([models.observation_model.sample(s, a).index for _ in range(n)],
                         minlength=3)
    expected = p.Z(1)[0]
    se = np.sqrt(expected * (1 - expected) / n)
    assert np.all(np.abs(counts / n - expected) <= 4 * se + 1e-12)


def test_from_pomdp_py_tabular_models_gives_tiger():
    """pomdp-py's own tabular templates (dict-based), converted back, equal our tiger."""
    S = [SimpleState("tiger-left"), SimpleState("tiger-right")]
    A = [SimpleAction("listen"), SimpleAction("open-left"), SimpleAction("open-right")]
    O = [SimpleObservation("tiger-left"), SimpleObservation("tiger-right")]
    t, z, r = {}, {}, {}
    for i, s in enumerate(S):
        for a in A:
            for j, s2 in enumerate(S):
                t[(s, a, s2)] = float(i == j) if a.name == "listen" else 0.5
                for k, o in enumerate(O):
                    z[(s2, a, o)] = (0.85 if j == k else 0.15) if a.name == "listen" else 0.5
            r[(s, a)] = {"listen": -1.0, "open-left": [-100.0, 10.0][i],
                         "open-right": [10.0, -100.0][i]}[a.name]
    q = from_pomdp_py(TabularTransitionModel(t), TabularObservationModel(z),
                      TabularRewardModel(r), S, A, O, pomdp_py.Histogram({S[0]: .5, S[1]: .5}),
                      0.95)
    assert q.allclose(tiger(), atol=0.0)


@pytest.mark.parametrize("seed", [0, 1])
def test_pomdp_py_writer_is_read_by_ours(seed, tmp_path):
    """Cross-check two independent implementations of the format: pomdp-py writes, we read."""
    p = tiger() if seed == 0 else random_pomdp(seed, named=True)
    agent = to_pomdp_py(p).agent()
    to_pomdp_file(agent, str(tmp_path / "pp.pomdp"), discount_factor=p.gamma)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PomdpFormatWarning)  # pomdp-py rounds to 9 decimals
        q = read_pomdp(tmp_path / "pp.pomdp")
    assert q.names == p.names
    assert q.allclose(p, atol=5e-9)


def test_pouct_takes_the_only_good_action():
    # one state, action 1 pays 1 and action 0 pays 0: every return is sum_{t<H} gamma^t exactly
    p = TabularPOMDP(np.ones((1, 2, 1)), np.ones((1, 2, 1)), np.array([[0.0, 1.0]]), 0.9, [1.0])
    res = run_pouct(p, n_episodes=2, horizon=8, num_sims=100, max_depth=4, exploration_const=1.0,
                    seed=0)
    np.testing.assert_array_equal(res.actions, 1)
    np.testing.assert_allclose(res.returns, (1 - 0.9**8) / (1 - 0.9))
    assert res.stderr == pytest.approx(0.0, abs=1e-12) and res.horizon == 8


def test_pouct_plans_through_partial_observability():
    # two states, identity observations, action 0 moves 0 -> 1 and pays -0.1, state 1 pays 1 for
    # any action forever; from state 0 the best is to move (exact value -0.1 + 0.9/(1 - 0.9)).
    T = np.zeros((2, 2, 2))
    T[0, 0, 1] = T[0, 1, 0] = 1.0
    T[1, :, 1] = 1.0
    R = np.array([[-0.1, 0.0], [1.0, 1.0]])
    Z = np.tile(np.eye(2)[:, None, :], (1, 2, 1))
    p = TabularPOMDP(T, Z, R, 0.9, [1.0, 0.0])
    res = run_pouct(p, n_episodes=2, horizon=6, num_sims=300, max_depth=6, exploration_const=2.0,
                    seed=1)
    assert np.all(res.actions[:, 0] == 0)
    np.testing.assert_allclose(res.returns, -0.1 + sum(0.9**t for t in range(1, 6)))
    assert res.elapsed > 0


def test_pouct_rejects_bad_arguments():
    with pytest.raises(ValueError, match="horizon"):
        run_pouct(tiger(), horizon=0)


# ---------------------------------------------------------------------- SARSOP
FAKE_POMDPSOL = """\
#!{python}
# A stand-in for SARSOP's pomdpsol, for plumbing tests only: reads the .pomdp file that
# pomdp-py's wrapper wrote (with samdp's reader), writes the blind-policy alpha vectors
# alpha_a = (I - gamma T_a)^-1 R[:, a] in SARSOP's .policy XML.
import sys
import numpy as np
sys.path.insert(0, {repo!r})
from samdp.pomdp import read_pomdp
args = sys.argv[1:]
out = args[args.index("--output") + 1]
p = read_pomdp(args[-1])
vecs = []
for a in range(p.n_actions):
    M = np.eye(p.n_states) - p.gamma * p.T(a).toarray()
    vecs.append((a, np.linalg.solve(M, p.R[:, a])))
with open(out, "w") as fh:
    fh.write('<?xml version="1.0"?>\\n<Policy>\\n<AlphaVector vectorLength="%d" '
             'numObsValue="1" numVectors="%d">\\n' % (p.n_states, len(vecs)))
    for a, v in vecs:
        fh.write('<Vector action="%d" obsValue="0">%s</Vector>\\n'
                 % (a, " ".join(repr(float(x)) for x in v)))
    fh.write("</AlphaVector>\\n</Policy>\\n")
print("fake pomdpsol done")
"""


def test_solve_sarsop_plumbing_with_a_stand_in_binary(tmp_path, monkeypatch):
    fake = tmp_path / "pomdpsol"
    fake.write_text(FAKE_POMDPSOL.format(python=sys.executable, repo=str(REPO)))
    fake.chmod(fake.stat().st_mode | stat.S_IEXEC)
    monkeypatch.chdir(tmp_path)
    res = solve_sarsop(tiger(), pomdpsol_path=str(fake), timeout=5)
    # blind "always listen" is worth -1 / (1 - 0.95) = -20 everywhere; blind opening is worse
    np.testing.assert_allclose(res.alpha_vectors[0], [-20.0, -20.0], rtol=0, atol=1e-6)
    assert list(res.actions) == [0, 1, 2]
    assert res.lower_bound == pytest.approx(-20.0, abs=1e-6)
    assert sorted(os.listdir(tmp_path)) == ["pomdpsol"]  # no files left behind


def test_solve_sarsop_without_binary_raises(monkeypatch):
    monkeypatch.setenv("PATH", "")
    monkeypatch.delenv("POMDPSOL", raising=False)
    assert find_pomdpsol() is None
    with pytest.raises(FileNotFoundError, match="pomdpsol"):
        solve_sarsop(tiger())


@pytest.mark.skipif(find_pomdpsol() is None, reason="no pomdpsol binary on PATH / $POMDPSOL")
def test_real_sarsop_on_tiger_matches_reference():
    # 19.3711 / 19.3721: SARSOP's bounds on tiger.95 in the issue (docs of issue 3)
    res = solve_sarsop(tiger(), timeout=10, precision=1e-3)
    assert res.lower_bound == pytest.approx(19.37, abs=0.02)


def test_shared_tiger_file_converts():
    if not TIGER_FILE.is_file():
        pytest.skip("shared tiger file not found")
    p = read_pomdp(TIGER_FILE)
    assert p.allclose(tiger(), atol=0.0)
    assert from_pomdp_py_agent(to_pomdp_py(p).agent(), p.gamma).allclose(p, atol=0.0)

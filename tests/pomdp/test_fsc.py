"""Tests of samdp.pomdp.fsc: exact evaluation (vs an independent dense solve, simulation and hand
calculations), pruning, graphs, and extraction from solver results."""

from __future__ import annotations

import numpy as np
import pytest

from samdp import random_models
from samdp.pomdp.fsc import FiniteStateController
from samdp.pomdp.model import TabularPOMDP
from samdp.pomdp.solvers import SOLVERS, solve


def random_pomdp(seed: int, S=4, A=3, O=3, gamma=0.9) -> TabularPOMDP:
    return random_models.random_pomdp(S, A, O, gamma=gamma, observation_power=2, seed=seed)


def random_fsc(seed: int, N: int, A: int, O: int, stochastic: bool) -> FiniteStateController:
    rng = np.random.default_rng(seed)
    if not stochastic:
        return FiniteStateController(rng.integers(A, size=N), rng.integers(N, size=(N, O)), 0)
    act = rng.dirichlet(np.ones(A), size=N)
    tr = rng.dirichlet(np.ones(N), size=(N, O))
    return FiniteStateController(act, tr, rng.dirichlet(np.ones(N)))


def dense_fsc_values(p: TabularPOMDP, fsc: FiniteStateController) -> np.ndarray:
    """Independent reference: build the (N*S, N*S) system with explicit loops, np.linalg.solve."""
    T, Z, R, g = p.transitions_dense(), p.observations_dense(), np.asarray(p.R), p.gamma
    S, A, O = T.shape[0], T.shape[1], Z.shape[2]
    N = fsc.n_nodes
    pa = np.zeros((N, A))
    eta = np.zeros((N, O, N))
    for n in range(N):
        if fsc.actions.ndim == 1:
            pa[n, fsc.actions[n]] = 1
        else:
            pa[n] = fsc.actions[n]
        for o in range(O):
            if fsc.transitions.ndim == 2:
                eta[n, o, fsc.transitions[n, o]] = 1
            else:
                eta[n, o] = fsc.transitions[n, o]
    M = np.zeros((N * S, N * S))
    r = np.zeros(N * S)
    for n in range(N):
        for s in range(S):
            r[n * S + s] = pa[n] @ R[s]
            for a in range(A):
                for s2 in range(S):
                    for o in range(O):
                        for m in range(N):
                            M[n * S + s, m * S + s2] += (
                                pa[n, a] * T[s, a, s2] * Z[s2, a, o] * eta[n, o, m]
                            )
    return np.linalg.solve(np.eye(N * S) - g * M, r).reshape(N, S)


@pytest.mark.parametrize("stochastic", [False, True])
@pytest.mark.parametrize("seed", range(4))
def test_evaluate_matches_dense_solve(seed, stochastic):
    p = random_pomdp(seed)
    fsc = random_fsc(seed, N=4, A=3, O=3, stochastic=stochastic)
    np.testing.assert_allclose(fsc.evaluate(p), dense_fsc_values(p, fsc), atol=1e-9)


@pytest.mark.parametrize("stochastic", [False, True])
@pytest.mark.parametrize("seed", range(3))
def test_evaluate_agrees_with_simulation(seed, stochastic):
    p = random_pomdp(seed, gamma=0.8)
    fsc = random_fsc(seed + 10, N=3, A=3, O=3, stochastic=stochastic)
    exact = fsc.value(p)
    sim = fsc.simulate(p, steps=120, rng=np.random.default_rng(seed), n_episodes=4000)
    # truncation bias gamma^120 * max|W| is ~1e-11 here
    assert abs(sim.mean - exact) <= 3 * sim.stderr
    assert sim.returns.shape == (4000,) and sim.stderr > 0


def switch_pomdp(gamma: float) -> TabularPOMDP:
    """Two states; action 0 stays, action 1 switches; reward 1 in state 0; perfect observations."""
    T = np.zeros((2, 2, 2))
    T[:, 0] = np.eye(2)
    T[:, 1] = [[0, 1], [1, 0]]
    Z = np.repeat(np.eye(2)[:, None, :], 2, axis=1)
    R = np.array([[1.0, 1.0], [0.0, 0.0]])
    return TabularPOMDP(T, Z, R, gamma, np.array([0.5, 0.5]))


def test_memoryless_values_by_hand():
    g = 0.9
    p = switch_pomdp(g)
    # policy: observe 0 -> stay, observe 1 -> switch.
    # Lemma 2 timing (first observation before acting): from 0, 1/(1-g); from 1, 0 + g/(1-g).
    fsc = FiniteStateController.memoryless(np.array([0, 1]))
    assert fsc.value(p) == pytest.approx(0.5 * (1 + g) / (1 - g))
    np.testing.assert_allclose(fsc.state_values(p), [1 / (1 - g), g / (1 - g)])
    # standard timing, start in node 0 (stay): from state 1 the agent first stays (reward 0),
    # then sees 1, switches (reward 0), then stays in 0 forever: g^2 / (1 - g).
    fsc0 = FiniteStateController.memoryless(np.array([0, 1]), start=0)
    assert fsc0.value(p) == pytest.approx(0.5 * (1 / (1 - g) + g**2 / (1 - g)))
    W = fsc0.evaluate(p)
    # node 1 (switch) in state 0: reward 1, move to 1, see 1, switch (reward 0), then stay in 0
    np.testing.assert_allclose(
        W, [[1 / (1 - g), g**2 / (1 - g)], [1 + g * g / (1 - g), g / (1 - g)]]
    )


def test_first_observation_needs_matrix_when_z_depends_on_action():
    p = random_pomdp(0)
    fsc = FiniteStateController.memoryless(np.array([0, 1, 2]))
    with pytest.raises(ValueError, match="first_observation_matrix"):
        fsc.value(p)
    F = np.full((4, 3), 1 / 3)
    W = fsc.evaluate(p)
    expect = p.initial_belief @ (F * W.T).sum(axis=1)
    assert fsc.value(p, first_observation_matrix=F) == pytest.approx(expect)


def test_prune_keeps_value():
    p = random_pomdp(2)
    # nodes 0 -> {0, 2}, node 1 and 3 unreachable from 0
    fsc = FiniteStateController(
        np.array([0, 1, 2, 1]), np.array([[0, 2, 0], [3, 3, 1], [2, 0, 0], [1, 1, 1]]), 0
    )
    small = fsc.prune()
    assert small.n_nodes == 2
    assert small.value(p) == pytest.approx(fsc.value(p), abs=1e-12)
    np.testing.assert_allclose(small.evaluate(p), fsc.evaluate(p)[[0, 2]], atol=1e-12)


def test_graph_exports():
    p = switch_pomdp(0.9)
    fsc = FiniteStateController.memoryless(np.array([0, 1]), start=0)
    g = fsc.to_networkx(p)
    assert g.number_of_nodes() == 2 and g.number_of_edges() == 4
    assert {d["observation"] for _, _, d in g.edges(data=True)} == {0, 1}
    dot = fsc.to_dot(p)
    assert dot.startswith("digraph") and dot.count("->") == 4 and "doublecircle" in dot


def test_validation():
    with pytest.raises(ValueError):
        FiniteStateController(np.array([0, 1]), np.array([[0, 2]]), 0)  # rows != N
    with pytest.raises(ValueError):
        FiniteStateController(np.array([0, 1]), np.array([[0, 2], [1, 1]]), 0)  # node 2 of 2
    with pytest.raises(ValueError):
        FiniteStateController(np.array([0]), np.array([[0]]), 3)
    with pytest.raises(ValueError):
        FiniteStateController(np.array([[0.5, 0.6]]), np.array([[0]]), 0)
    fsc = FiniteStateController(np.array([5]), np.array([[0, 0]]), 0)
    with pytest.raises(ValueError, match="action"):
        fsc.evaluate(switch_pomdp(0.9))


@pytest.mark.parametrize("method", SOLVERS)
@pytest.mark.parametrize("seed", range(3))
def test_extracted_controller_reaches_lower_bound(method, seed):
    p = random_pomdp(seed, S=5, A=3, O=3, gamma=0.9)
    res = solve(p, method=method, time_limit=0.5)
    tol = 1e-8 * (1 + abs(res.lower_bound))
    # plan-graph extraction: the controller's exact value equals the lower bound
    assert res.fsc("plans").value(p) == pytest.approx(res.lower_bound, abs=tol)
    # default ("auto"): the smaller witness graph when it is at least as good, else the plans
    assert res.fsc().value(p) >= res.lower_bound - tol
    # the standard witness-belief policy graph is a real policy too: never above the optimum
    w = res.fsc(kind="witness", pomdp=p)
    assert w.value(p) <= res.upper_bound + 1e-9


def test_large_controller_evaluation_is_certified():
    # 400 nodes x 8 states = 3200 unknowns: the Krylov path ("auto" at gamma 0.95), checked
    # against the sparse LU
    p = random_pomdp(4, S=8, A=3, O=3, gamma=0.95)
    fsc = random_fsc(4, N=400, A=3, O=3, stochastic=False)
    np.testing.assert_allclose(fsc.evaluate(p), fsc.evaluate(p, method="splu"), atol=1e-9)


@pytest.mark.parametrize("gamma", [0.5, 0.99, 0.999])
@pytest.mark.parametrize("stochastic", [False, True])
def test_evaluation_ways_agree_and_match_the_value_recursion(gamma, stochastic):
    """Dense LU, sparse LU and Krylov give the same node values, and those values satisfy the
    controller's Bellman equation W = r + gamma M W checked by a loop over (node, state)."""
    S, A, O, N = 5, 2, 3, 12
    p = random_pomdp(7, S=S, A=A, O=O, gamma=gamma)
    fsc = random_fsc(7, N=N, A=A, O=O, stochastic=stochastic)
    W = {m: fsc.evaluate(p, method=m) for m in ("dense", "splu", "krylov")}
    scale = 1.0 / (1.0 - gamma)
    for m in ("splu", "krylov"):
        np.testing.assert_allclose(W[m], W["dense"], rtol=0, atol=1e-9 * scale)
    Wd = W["dense"]
    T, Z, R = p.transitions_dense(), p.observations_dense(), p.R
    pa = fsc._action_probs(A)
    eta = fsc._node_probs()  # (N, O, N)
    for n in range(N):
        for s in range(S):
            v = sum(pa[n, a] * (R[s, a] + gamma * sum(
                T[s, a, s2] * Z[s2, a, o] * (eta[n, o] @ Wd[:, s2])
                for s2 in range(S) for o in range(O))) for a in range(A))
            assert v == pytest.approx(Wd[n, s], abs=1e-9 * scale)


def test_evaluation_that_cannot_be_done_says_so(monkeypatch):
    """A sparse LU that runs out of memory and a Krylov solve that does not converge: an
    EvaluationError naming the size and what each way reached, never a silent answer."""
    import samdp.pomdp.linsolve as ls

    def no_memory(*args):
        raise MemoryError("fill-in")

    p = random_pomdp(3, S=30, A=2, O=2, gamma=0.999)
    fsc = random_fsc(3, N=20, A=2, O=2, stochastic=False)
    def no_convergence(M, r, gamma, n):  # what a Krylov solve stopped far from x* returns
        return np.zeros(n), ls._system(M, gamma, n)

    monkeypatch.setitem(ls._WAYS, "splu", no_memory)
    monkeypatch.setitem(ls._WAYS, "krylov", no_convergence)
    monkeypatch.setattr(ls, "DENSE_FILL_MAX", 0)  # this filled system would be solved densely
    with pytest.raises(ls.EvaluationError, match="600-unknown.*splu: failed: MemoryError") as e:
        ls.solve_discounted(fsc_system(fsc, p), np.ones(600), 0.999)
    assert "krylov: certified error" in str(e.value)
    with pytest.raises(ValueError, match="method must be"):
        fsc.evaluate(p, method="qr")


def fsc_system(fsc, p):
    """The controller's (N*S, N*S) matrix M, by loops (deterministic controllers)."""
    N, S = fsc.n_nodes, p.n_states
    T, Z = p.transitions_dense(), p.observations_dense()
    M = np.zeros((N * S, N * S))
    for n in range(N):
        a = fsc.actions[n]
        for s in range(S):
            for s2 in range(S):
                for o in range(p.n_observations):
                    M[n * S + s, fsc.transitions[n, o] * S + s2] += T[s, a, s2] * Z[s2, a, o]
    return M


def test_from_prestep_start_map():
    fsc = FiniteStateController(np.array([0, 1, 0]), np.array([[1, 2], [1, 1], [2, 2]]), 0)
    lem = FiniteStateController.from_prestep(fsc)
    # start map = where node 0 goes on each first observation; node 0 itself is then unreachable
    assert lem.n_nodes == 2
    np.testing.assert_array_equal(lem.actions[lem.start_from_observation], [1, 0])


@pytest.mark.parametrize("seed", range(3))
def test_plan_graph_evaluation_by_components_equals_the_whole_solve(seed):
    """A plan-like controller (each node continues with older nodes, plus a few loops among
    the first ones) is evaluated block by block; the values equal the one-system LU's."""
    import samdp.pomdp.fsc as fsc_mod
    import samdp.pomdp.fsc_blocks as fsc_blocks

    rng = np.random.default_rng(seed)
    S, A, O, N = 8, 3, 3, 90
    p = random_pomdp(seed, S=S, A=A, O=O, gamma=0.999)
    succ = np.array([rng.integers(max(1, n), size=O) for n in range(N)])
    succ[:6] = rng.integers(6, size=(6, O))  # a strongly connected start, like policy-graph nodes
    fsc = FiniteStateController(rng.integers(A, size=N), succ, N - 1)
    k = fsc_mod.compile_pomdp(p)
    blocks = fsc.evaluate(p)
    whole = fsc.evaluate(p, method="splu")
    np.testing.assert_allclose(blocks, whole, rtol=0, atol=1e-7)
    assert fsc_blocks.solve_by_components(*_system_of(fsc, k), fsc.n_nodes, S) is not None


@pytest.mark.parametrize("seed", range(3))
def test_deterministic_entries_sum_the_observations_toward_each_successor(seed):
    """A deterministic controller's system built once per (node, successor node, nonzero of
    T[a]) equals the loop-built one (one term per observation), with no duplicate entry and
    no zero one; observation masks and row positions other than the node ids included."""
    import scipy.sparse as sp

    from samdp.pomdp.compiled import compile_pomdp
    from samdp.pomdp.fsc_blocks import deterministic_entries

    rng = np.random.default_rng(seed)
    S, A, O, N = 6, 2, 5, 5
    p = random_models.random_pomdp(S, A, O, gamma=0.9, sparsity=0.5, observation_power=3,
                                   seed=seed)
    Z = p.observations_dense().copy()
    Z[Z < 0.1] = 0.0  # impossible observations, as in informative sensors
    Z /= Z.sum(axis=2, keepdims=True)
    p = TabularPOMDP(p.transitions_dense(), Z, np.asarray(p.R), p.gamma, p.initial_belief)
    k = compile_pomdp(p)
    T = p.transitions_dense()
    src = rng.permutation(N)[:3]
    dst = rng.integers(N, size=(3, O))
    for a in range(A):
        for ok in (None, rng.random((3, O)) < 0.6):
            r, c, v = deterministic_entries(k, a, src, dst, ok)
            assert (v != 0).all()
            assert np.unique(r * N * S + c).size == r.size
            M = sp.csr_matrix((v, (r, c)), shape=(N * S, N * S)).toarray()
            ref = np.zeros((N * S, N * S))
            for i, n in enumerate(src):
                for o in range(O):
                    if ok is None or ok[i, o]:
                        for s in range(S):
                            for s2 in range(S):
                                ref[n * S + s, dst[i, o] * S + s2] += T[s, a, s2] * Z[s2, a, o]
            np.testing.assert_allclose(M, ref, rtol=0, atol=1e-15)


def _system_of(fsc, k):
    """(M, r, gamma) of a deterministic controller, assembled by loops."""
    import scipy.sparse as sp

    N, S = fsc.n_nodes, k.n_states
    M = sp.lil_matrix((N * S, N * S))
    r = np.zeros(N * S)
    for n in range(N):
        a = fsc.actions[n]
        Ta = k.T[a].toarray()
        for s in range(S):
            r[n * S + s] = k.R[s, a]
            for o in range(k.n_observations):
                for s2 in range(S):
                    M[n * S + s, fsc.transitions[n, o] * S + s2] += Ta[s, s2] * k.Z[a][s2, o]
    return sp.csr_matrix(M), r, k.gamma

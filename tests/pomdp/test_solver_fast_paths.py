"""Fast paths of controller evaluation and of HSVI's trial steps against their references.

- Deterministic controllers are evaluated block by block over the condensation of their node
  graph (``samdp.pomdp.fsc_blocks.deterministic_by_blocks``); the reference is the sparse LU of
  the whole (N*S, N*S) system and, on tiny models, a loop-built dense solve.
- HSVI's children get the sawtooth lazily (best upper Q value first); the reference is every
  child sharpened: the chosen action and its upper Q value must be the same.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_fsc import dense_fsc_values, random_pomdp

import samdp.pomdp.fsc as fsc_mod
import samdp.pomdp.fsc_blocks as fsc_blocks
from samdp.pomdp.beliefs import collect_beliefs
from samdp.pomdp.compiled import compile_pomdp
from samdp.pomdp.fsc import FiniteStateController
from samdp.pomdp.hsvi import _HSVI, HSVIOptions
from samdp.pomdp.work import Clock


def plan_like(rng, N: int, A: int, O: int, loops: int, self_loops: float) -> FiniteStateController:
    """Nodes continue with older nodes, except a strongly connected start block of ``loops``
    nodes and self-loops on about ``self_loops`` of the (node, observation) pairs."""
    succ = np.array([rng.integers(max(1, n), size=O) for n in range(N)])
    succ[:loops] = rng.integers(loops, size=(loops, O))
    own = rng.random((N, O)) < self_loops
    succ[own] = np.nonzero(own)[0]
    return FiniteStateController(rng.integers(A, size=N), succ, N - 1)


@pytest.mark.parametrize("gamma", [0.9, 0.999])
@pytest.mark.parametrize("seed", range(4))
def test_block_evaluation_equals_the_whole_system(seed, gamma):
    rng = np.random.default_rng(seed)
    S, A, O, N = 7, 3, 3, 80
    p = random_pomdp(seed, S=S, A=A, O=O, gamma=gamma)
    fsc = plan_like(rng, N, A, O, loops=5, self_loops=0.2)
    k = compile_pomdp(p)
    W = fsc_blocks.deterministic_by_blocks(k, fsc.actions, fsc.transitions)
    assert W is not None  # the fast path ran (a few small components)
    whole = FiniteStateController(fsc.actions, fsc.transitions, N - 1).evaluate(p, method="splu")
    np.testing.assert_allclose(W, whole, rtol=0, atol=1e-9 / (1 - gamma))
    np.testing.assert_allclose(fsc.evaluate(p), whole, rtol=0, atol=1e-9 / (1 - gamma))


@pytest.mark.parametrize("seed", range(3))
def test_block_evaluation_by_brute_force(seed):
    """Tiny models: the block values equal a dense solve built by explicit loops."""
    rng = np.random.default_rng(seed)
    p = random_pomdp(seed, S=3, A=2, O=2, gamma=0.95)
    fsc = plan_like(rng, 12, 2, 2, loops=2, self_loops=0.3)
    W = fsc_blocks.deterministic_by_blocks(compile_pomdp(p), fsc.actions, fsc.transitions)
    np.testing.assert_allclose(W, dense_fsc_values(p, fsc), rtol=0, atol=1e-9)


def test_block_evaluation_on_many_states_uses_sparse_self_loops():
    """Above ``DENSE_MAX`` states the self-loop systems go through ``solve_discounted``."""
    from samdp import random_models

    rng = np.random.default_rng(5)
    S = fsc_mod.DENSE_MAX + 20
    p = random_models.random_pomdp(S, 2, 2, gamma=0.99, sparsity=0.99, seed=5)
    fsc = plan_like(rng, 6, 2, 2, loops=1, self_loops=0.4)
    W = fsc_blocks.deterministic_by_blocks(compile_pomdp(p), fsc.actions, fsc.transitions)
    whole = FiniteStateController(fsc.actions, fsc.transitions, 5).evaluate(p, method="splu")
    np.testing.assert_allclose(W, whole, rtol=0, atol=1e-7)


def test_one_large_component_falls_back():
    rng = np.random.default_rng(0)
    p = random_pomdp(0, S=4, A=2, O=2, gamma=0.9)
    fsc = FiniteStateController(rng.integers(2, size=10), (np.arange(10)[:, None] + 1) % 10
                                * np.ones((1, 2), dtype=np.int64), 0)
    assert fsc_blocks.deterministic_by_blocks(compile_pomdp(p), fsc.actions, fsc.transitions) is None
    np.testing.assert_allclose(fsc.evaluate(p), dense_fsc_values(p, fsc), atol=1e-9)


@pytest.mark.parametrize("seed", range(4))
def test_lazy_sawtooth_picks_the_fully_sharpened_action(seed):
    """After a few trials (sawtooth points present), the lazily sharpened children give the
    action and upper Q value of the children with every action sharpened."""
    p = random_pomdp(seed, S=6, A=4, O=3, gamma=0.95)
    k = compile_pomdp(p)
    h = _HSVI(k, HSVIOptions(), Clock(lambda: 0.0, 1e9))
    for _ in range(6):
        h.trial(0.01)
    assert h.ub.m > 0
    for b in collect_beliefs(k, 40, seed=seed):
        c = h.children(b)
        a = h.sharpen(c)
        full = np.minimum(h.ub_value(c.nb, saw=False), h.ub_value(c.nb, cheap=True))
        qU = c.rb + k.gamma * np.bincount(c.aa, weights=c.p * full, minlength=k.n_actions)
        assert qU[a] == pytest.approx(qU.max(), abs=1e-12)
        assert c.qU[a] == pytest.approx(qU.max(), abs=1e-12)
        assert np.all(c.qU >= qU - 1e-12)  # unsharpened actions: upper bounds on the sharpened


def _sawtooth_over(b, use, fib, corner):
    from samdp.pomdp.bounds import sawtooth

    P = np.array([p for p, _ in use]).reshape(-1, b.size)
    return min(float((b @ fib.T).max()),
               float(sawtooth(b[None], P, np.array([v for _, v in use]), corner)[0]))


@pytest.mark.parametrize("nnz_max", [None, 0, 5, 12])
@pytest.mark.parametrize("seed", range(4))
def test_candidate_sawtooth_equals_the_sawtooth_over_its_points(seed, nnz_max):
    """One belief at a time, the filtered, capped sawtooth equals the public sawtooth over the
    points it is defined to use (the belief's newest candidates up to ``nnz_max`` nonzeros);
    uncapped it is the sawtooth over all points. A batch of beliefs is bounded at least as
    tightly as with the newest points up to ``nnz_max`` nonzeros, and no tighter than with all
    points."""
    from samdp.pomdp.upper_bound import SawtoothUpperBound

    rng = np.random.default_rng(seed)
    S, m = 9, 25
    fib = rng.normal(size=(2, S)) + 5.0
    ub = SawtoothUpperBound(fib, capacity=2)
    pts = []
    for _ in range(m):
        p = rng.random(S) * (rng.random(S) < 0.5)
        p[rng.integers(S)] += 0.1
        p /= p.sum()
        v = float(p @ ub.corner) - rng.random()
        ub.add(p, v)
        pts.append((p, v))
    B = rng.random((30, S)) * (rng.random((30, S)) < 0.7)
    B[np.arange(30), rng.integers(S, size=30)] += 0.1
    B /= B.sum(axis=1, keepdims=True)
    batch = ub.value(B, nnz_max)
    for j, b in enumerate(B):
        use, tot = [], 0
        for p, v in reversed(pts):
            sup = np.flatnonzero(p)
            if nnz_max is not None and not (b[sup[[0, sup.size // 2, -1]]] > 0).all():
                continue  # not a candidate
            if nnz_max is not None and tot + sup.size > nnz_max:
                break
            tot += sup.size
            use.append((p, v))
        if nnz_max == 0:
            use = []
        assert ub.value(b[None], nnz_max)[0] == pytest.approx(
            _sawtooth_over(b, use, fib, ub.corner), abs=1e-12)
        newest, tot = [], 0
        for p, v in reversed(pts):
            tot += np.count_nonzero(p)
            if nnz_max is not None and tot > nnz_max:
                break
            newest.append((p, v))
        assert batch[j] <= _sawtooth_over(b, newest, fib, ub.corner) + 1e-12
        assert batch[j] >= _sawtooth_over(b, pts, fib, ub.corner) - 1e-12
    # the pair path keeps each belief's own newest candidates: the one-belief values exactly
    pr = ub.probe[: ub.m]
    pos = B > 0
    C = pos[:, pr[:, 0]] & pos[:, pr[:, 1]] & pos[:, pr[:, 2]]
    if nnz_max != 0:
        pairs = ub._saw_pairs(B, C, np.diff(ub.ptr[: ub.m + 1]), nnz_max)
        one = np.array([ub._saw(b[None], nnz_max)[0] for b in B])
        np.testing.assert_allclose(pairs, one, rtol=0, atol=1e-12)


def test_auto_controller_skips_a_witness_graph_too_large_to_evaluate(monkeypatch):
    """Above ``SPLU_MAX`` (vectors x states) "auto" returns the plan graph without building the
    witness graph; its exact value still reaches the lower bound."""
    import samdp.pomdp.solver_api as solver_api
    from samdp.pomdp.solvers import solve

    p = random_pomdp(2, S=5, A=3, O=3, gamma=0.9)
    res = solve(p, method="hsvi", time_limit=5.0, max_iter=30)

    def no_witness(*args, **kw):
        raise AssertionError("the witness graph was built")

    monkeypatch.setattr(solver_api, "SPLU_MAX", 1)
    monkeypatch.setattr(FiniteStateController, "from_alpha_vectors", no_witness)
    f = res.fsc()
    assert f.n_nodes == res.fsc("plans").n_nodes
    assert f.value(p) >= res.lower_bound - 1e-9 * (1 + abs(res.lower_bound))

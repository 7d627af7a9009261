"""Speed paths of the point-based solvers against their dense references on small problems.

The sparse-belief paths (CSR beliefs on large models) are switched on for small random models by
lowering their size threshold; the dense paths are the reference they must agree with.
"""

from __future__ import annotations

import numpy as np
import pytest
from brute import pomdp_value_interval
from hypothesis import given, settings
from hypothesis import strategies as st

import samdp.pomdp.alphas as pb
from samdp.pomdp.beliefs import collect_beliefs
from samdp.pomdp.compiled import compile_pomdp
from samdp.pomdp.model import TabularPOMDP
from samdp.pomdp.solvers import solve


def sparse_pomdp(seed: int, S: int = 30, A: int = 3, O: int = 3, gamma: float = 0.9,
                 fill: float = 0.1) -> TabularPOMDP:
    """Sparse transitions (about ``fill`` of each row, one successor always), observations with
    zeros (so that some (action, observation) pairs have probability 0), a sparse initial
    belief."""
    rng = np.random.default_rng(seed)
    T = rng.random((S, A, S)) * (rng.random((S, A, S)) < fill)
    T[np.arange(S), :, rng.integers(S, size=S)] += 0.1
    T /= T.sum(axis=2, keepdims=True)
    Z = rng.random((S, A, O)) * (rng.random((S, A, O)) < 0.6)
    Z[np.arange(S), :, rng.integers(O, size=S)] += 0.1
    Z /= Z.sum(axis=2, keepdims=True)
    b0 = np.zeros(S)
    sup = rng.choice(S, size=3, replace=False)
    b0[sup] = rng.dirichlet(np.ones(3))
    return TabularPOMDP(T, Z, rng.normal(size=(S, A)), gamma, b0)


def sparse_beliefs(k, n: int, seed: int) -> np.ndarray:
    """Random-walk beliefs from the (sparse) initial belief: sparse supports."""
    return collect_beliefs(k, n, seed=seed)


@pytest.fixture
def force_sparse(monkeypatch):
    monkeypatch.setattr(pb, "SPARSE_MIN_STATES", 1)
    monkeypatch.setattr(pb, "SPARSE_MAX_FILL", 1.0)


def _archive(k, seed: int, K: int) -> pb.AlphaArchive:
    """Blind vectors plus K random vectors (their plan structure is irrelevant here)."""
    rng = np.random.default_rng(seed)
    al = pb.init_alphas(k)
    V = rng.normal(size=(K, k.n_states))
    al.activate(al.add(V, rng.integers(k.n_actions, size=K),
                       rng.integers(al.n, size=(K, k.n_observations))))
    return al


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), S=st.integers(5, 40), A=st.integers(1, 4),
       O=st.integers(1, 4), K=st.integers(0, 12))
def test_sparse_backup_equals_dense_backup(seed, S, A, O, K):
    k = compile_pomdp(sparse_pomdp(seed, S, A, O))
    B = sparse_beliefs(k, 20, seed)
    al = _archive(k, seed, K)
    dense = pb.backup(k, al, B)  # S < SPARSE_MIN_STATES: the dense path
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(pb, "SPARSE_MIN_STATES", 1)
        mp.setattr(pb, "SPARSE_MAX_FILL", 1.0)
        assert pb.sparse_rows(B) is not None
        sparse = pb.backup(k, al, B)
        sc_sparse = al.scores(B)
    # same Q values and backed-up values; the chosen vectors can differ only on exact ties
    np.testing.assert_allclose(sparse.q, dense.q, rtol=0, atol=1e-10)
    np.testing.assert_allclose(sparse.value, dense.value, rtol=0, atol=1e-10)
    np.testing.assert_allclose(sc_sparse, B @ al.matrix.T, rtol=0, atol=1e-12)
    # each new vector is the backup of its successors: vec = R_a + gamma sum_o T_a (Z_ao * succ)
    for i in range(B.shape[0]):
        a = sparse.act[i]
        W = sum(k.Z[a][:, o] * al.vec[sparse.succ[i, o]] for o in range(O))
        np.testing.assert_allclose(sparse.vec[i], k.R[:, a] + k.gamma * (k.T[a] @ W),
                                   rtol=0, atol=1e-12)


@pytest.mark.parametrize("seed", range(4))
def test_solve_with_sparse_beliefs_is_certified(seed, force_sparse):
    """A whole HSVI solve on the sparse paths (a fixed number of trials, so the result does not
    depend on the machine): its bounds bracket the brute-force interval of V*(b0) and the dense
    solve's bounds, and the controller's exact value reaches its lower bound."""
    p = sparse_pomdp(seed, S=6, A=2, O=2, gamma=0.6)
    res = solve(p, time_limit=60.0, max_iter=40)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(pb, "SPARSE_MIN_STATES", 10**9)
        ref = solve(p, time_limit=60.0, max_iter=40)
    lo, hi = pomdp_value_interval(p, H=8)
    assert res.lower_bound <= hi + 1e-9 and res.upper_bound >= lo - 1e-9
    assert res.lower_bound <= ref.upper_bound + 1e-9
    assert ref.lower_bound <= res.upper_bound + 1e-9
    assert res.fsc().value(p) >= res.lower_bound - 1e-8 * (1 + abs(res.lower_bound))


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), S=st.integers(3, 30), A=st.integers(1, 4),
       O=st.integers(1, 4))
def test_sparse_successors_and_upper_bound_equal_dense(seed, S, A, O):
    """CSR successor beliefs equal the dense ones; the sawtooth upper bound evaluated on CSR
    beliefs equals its dense evaluation (points and beliefs of small, overlapping supports)."""
    import scipy.sparse as sp

    from samdp.pomdp.bounds import fast_informed_bound
    from samdp.pomdp.upper_bound import SawtoothUpperBound

    k = compile_pomdp(sparse_pomdp(seed, S, A, O))
    B = sparse_beliefs(k, 15, seed)
    nb, ii, aa, oo, pr = pb.successors_sparse(k, sp.csr_matrix(B))
    BT, p = pb.next_beliefs(k, B)
    di, da, do = np.nonzero(p > 1e-15)
    dense = BT[da, :, di] * k.Z[da, :, do] / p[di, da, do][:, None]
    order = np.lexsort((oo, aa, ii))  # dense order: belief, then action, then observation
    np.testing.assert_array_equal(np.stack([ii, aa, oo])[:, order], np.stack([di, da, do]))
    np.testing.assert_allclose(nb.toarray()[order], dense, rtol=0, atol=1e-13)
    np.testing.assert_allclose(pr[order], p[di, da, do], rtol=0, atol=1e-15)
    ub = SawtoothUpperBound(fast_informed_bound(k).vectors)
    rng = np.random.default_rng(seed)
    for b in np.concatenate([B, dense])[: 40]:  # valid or not, the evaluation is what is compared
        ub.add(b, float(ub.value(b[None])[0]) - rng.random())
    X = np.concatenate([B, dense])
    for m in (None, 8):
        np.testing.assert_allclose(ub.value(sp.csr_matrix(X), m), ub.value(X, m),
                                   rtol=0, atol=1e-12)

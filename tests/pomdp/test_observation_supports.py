"""Backups that score successors on the supports of the observations (informative sensors).

``samdp.pomdp.alphas.backup`` scores the successors of one (action, observation) on the states
where ``Z[a][:, o] > 0`` when that is cheaper than one product over all states. The reference is
the single product (forced by making the split look expensive); the exact value of a fully
observable problem (enumeration over deterministic policies, no solver code) checks that HSVI's
bounds stay valid when every backup takes the split.
"""

from __future__ import annotations

import numpy as np
import pytest
from brute import brute_optimal_values

import samdp.pomdp.alphas as alphas
from samdp import random_models
from samdp.mdp import TabularMDP
from samdp.pomdp.beliefs import collect_beliefs
from samdp.pomdp.compiled import compile_pomdp
from samdp.pomdp.model import TabularPOMDP
from samdp.pomdp.solvers import solve


def _informative(seed: int, S: int, A: int, O: int, gamma: float = 0.95) -> TabularPOMDP:
    """A random POMDP whose states each allow about two observations (the rest impossible)."""
    p = random_models.random_pomdp(S, A, O, gamma=gamma, sparsity=0.5, observation_power=2,
                                   seed=seed)
    rng = np.random.default_rng(seed)
    Z = np.zeros((S, A, O))
    for s in range(S):
        for a in range(A):
            obs = rng.choice(O, size=2, replace=False)
            Z[s, a, obs] = rng.dirichlet(np.ones(2))
    return TabularPOMDP(p.transitions_dense(), Z, np.asarray(p.R), gamma, p.initial_belief)


def _force(monkeypatch, split: bool, S: int) -> list[bool]:
    """Make the split look free (split=True) or ruinous; returns a log of the products made,
    True for a product on a support smaller than the ``S`` states."""
    if split:
        monkeypatch.setattr(alphas, "CALL_WORK", 0.0)
        monkeypatch.setattr(alphas, "ARGMAX_COST", 0.0)
    else:
        monkeypatch.setattr(alphas, "ARGMAX_COST", 1e12)
    log: list[bool] = []
    orig = alphas.argmax_max_rows

    def spy(X, G):
        log.append(G.shape[1] < S)
        return orig(X, G)

    monkeypatch.setattr(alphas, "argmax_max_rows", spy)
    return log


@pytest.mark.parametrize("seed", range(3))
def test_backup_on_observation_supports_equals_the_single_product(monkeypatch, seed):
    S, A, O = 40, 3, 10
    k = compile_pomdp(_informative(seed, S, A, O))
    B = collect_beliefs(k, 60, seed=seed)
    al = alphas.init_alphas(k)
    for _ in range(3):  # a few dozen vectors to choose from
        bk = alphas.backup(k, al, B)
        al.activate(al.add(bk.vec, bk.act, bk.succ))
    out = {}
    for split in (False, True):
        with monkeypatch.context() as mp:
            log = _force(mp, split, S)
            out[split] = alphas.backup(k, al, B)
            assert any(log) == split  # the way asked for was taken
    ref, got = out[False], out[True]
    tol = 1e-12 * (1 + np.abs(ref.q).max())
    np.testing.assert_allclose(got.q, ref.q, rtol=0, atol=tol)
    np.testing.assert_allclose(got.value, ref.value, rtol=0, atol=tol)
    same = (got.act == ref.act) & (got.succ == ref.succ).all(axis=1)
    assert same.mean() > 0.9  # only ties may pick another successor
    np.testing.assert_array_equal(got.vec[same], ref.vec[same])


@pytest.mark.parametrize("seed", range(3))
def test_hsvi_on_observation_supports_holds_the_exact_value(monkeypatch, seed):
    """Observation = next state (supports of size one), discount 0.99: every backup of many
    beliefs takes the split, and the bounds hold the optimum found by enumeration."""
    S, A, gamma = 6, 2, 0.99
    p = random_models.random_pomdp(S, A, 2, gamma=gamma, sparsity=0.3, observation_power=3,
                                   seed=seed)
    T, R = p.transitions_dense(), 10.0 * np.asarray(p.R)
    Z = np.zeros((S, A, S))
    Z[np.arange(S), :, np.arange(S)] = 1.0
    pomdp = TabularPOMDP(T, Z, R, gamma, p.initial_belief)
    v = brute_optimal_values(TabularMDP(T, R, gamma))
    b0 = p.initial_belief
    v_star = float((b0 @ R + gamma * np.einsum("s,sat,t->a", b0, T, v)).max())  # first step blind
    log = _force(monkeypatch, True, S)
    res = solve(pomdp, time_limit=1e4, target_gap=1e-3 * abs(v_star), max_iter=200)
    again = solve(pomdp, time_limit=1e4, target_gap=1e-3 * abs(v_star), max_iter=200)
    assert any(log)
    tol = 1e-9 * (1 + abs(v_star))
    assert res.lower_bound <= v_star + tol <= res.upper_bound + 2 * tol
    assert (res.lower_bound, res.upper_bound, res.work) == (again.lower_bound, again.upper_bound,
                                                            again.work)
    fv = res.fsc().value(pomdp)
    assert res.lower_bound - 1e-6 * (1 + abs(v_star)) <= fv <= v_star + tol


@pytest.mark.parametrize("seed", range(3))
def test_impossible_observations_continue_with_the_best_vector_at_b_t(seed):
    """After the chosen action a, an observation of probability zero continues with the vector
    best at ``b @ T[a]`` (found for the chosen action only, after it is known)."""
    S, A, O = 12, 3, 12
    k = compile_pomdp(_informative(seed, S, A, O))
    B = np.vstack([np.eye(S), collect_beliefs(k, 30, seed=seed)])  # corners: few observations
    al = alphas.init_alphas(k)
    for _ in range(2):
        bk = alphas.backup(k, al, B)
        al.activate(al.add(bk.vec, bk.act, bk.succ))
    bk = alphas.backup(k, al, B)
    G = al.matrix
    n_zero = 0
    for i in range(B.shape[0]):
        a = int(bk.act[i])
        bt = np.asarray(k.TT[a] @ B[i]).ravel()  # b @ T[a]
        p = bt @ k.Z[a]  # P(o | b, a)
        for o in np.nonzero(p <= 0)[0]:
            n_zero += 1
            assert bk.succ[i, o] == al.active[int((G @ bt).argmax())]
        assert bk.act[i] == int(bk.q[i].argmax())
    assert n_zero > 0

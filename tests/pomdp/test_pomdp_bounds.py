"""Tests of samdp.pomdp.bounds: QMDP, FIB, blind policies, sawtooth; each against an independent
dense computation or a brute-force bracket of the optimum."""

from __future__ import annotations

import numpy as np
import pytest
from brute import pomdp_value_interval
from tiger_model import tiger

from samdp import random_models
from samdp.pomdp.bounds import (
    blind_lower_bound,
    fast_informed_bound,
    qmdp_bound,
    sawtooth,
)
from samdp.pomdp.compiled import compile_pomdp
from samdp.pomdp.model import TabularPOMDP
from samdp.pomdp.upper_bound import SawtoothUpperBound


def random_pomdp(seed: int, S=4, A=3, O=3, gamma=0.8) -> TabularPOMDP:
    return random_models.random_pomdp(S, A, O, gamma=gamma, observation_power=3, seed=seed)


# ----------------------------------------------------------------- independent dense references
def dense_fib(p: TabularPOMDP, sweeps=3000) -> np.ndarray:
    """FIB by plain value iteration with explicit loops over (a, o) (dense arrays)."""
    T, Z, R, g = p.transitions_dense(), p.observations_dense(), np.asarray(p.R), p.gamma
    S, A, O = T.shape[0], T.shape[1], Z.shape[2]
    alpha = np.zeros((A, S))
    for _ in range(sweeps):
        new = np.empty_like(alpha)
        for a in range(A):
            acc = R[:, a].copy()
            for o in range(O):
                M = T[:, a, :] * Z[:, a, o][None, :]  # (s, s')
                acc += g * (M @ alpha.T).max(axis=1)
            new[a] = acc
        alpha = new
    return alpha


def dense_qmdp(p: TabularPOMDP, sweeps=3000) -> np.ndarray:
    T, R, g = p.transitions_dense(), np.asarray(p.R), p.gamma
    Q = np.zeros_like(R)
    for _ in range(sweeps):
        Q = R + g * T @ Q.max(axis=1)
    return Q.T


# ----------------------------------------------------------------- tests
@pytest.mark.parametrize("seed", range(5))
def test_fib_and_qmdp_match_dense_value_iteration(seed):
    p = random_pomdp(seed)
    fib = fast_informed_bound(p)
    np.testing.assert_allclose(fib.vectors, dense_fib(p), atol=1e-7)
    assert fib.converged
    np.testing.assert_allclose(qmdp_bound(p).vectors, dense_qmdp(p), atol=1e-7)


@pytest.mark.parametrize("seed", range(5))
def test_bound_order_and_validity(seed):
    p = random_pomdp(seed, S=3, A=2, O=2, gamma=0.5)
    b0 = p.initial_belief
    lo_star, hi_star = pomdp_value_interval(p, H=7)
    q, f, bl = qmdp_bound(p).value(b0), fast_informed_bound(p).value(b0), blind_lower_bound(p)
    assert q >= f - 1e-9  # FIB is tighter than QMDP (Hauskrecht 2000, Thm. 9)
    assert f >= lo_star - 1e-9  # upper bounds are above the optimum
    assert bl.value(b0) <= hi_star + 1e-9  # blind policies are below it
    # the blind vectors are exact values of "always a"
    T, R = p.transitions_dense(), np.asarray(p.R)
    for a in range(p.n_actions):
        v = np.linalg.solve(np.eye(p.n_states) - p.gamma * T[:, a, :], R[:, a])
        np.testing.assert_allclose(bl.vectors[a], v, atol=1e-10)


def test_tiger_bounds_bracket_optimum():
    # optimum 19.37 (SARSOP's bounds in ../shared/reference/sarsop-bounds.csv: 19.3711..19.3721)
    p = tiger()
    b0 = p.initial_belief
    assert fast_informed_bound(p).value(b0) >= 19.3721
    assert qmdp_bound(p).value(b0) >= fast_informed_bound(p).value(b0)
    # blind "listen forever" = -1 / (1 - 0.95) = -20, better than always opening
    assert blind_lower_bound(p).value(b0) == pytest.approx(-20.0)


def test_gamma_one_is_refused():
    p = tiger(1.0)
    for f in (qmdp_bound, fast_informed_bound, blind_lower_bound):
        with pytest.raises(ValueError, match="gamma"):
            f(p)


def _convex_fn(rng, S, J=4):
    """A piecewise-linear convex function of beliefs, like any POMDP value function."""
    C = rng.normal(size=(J, S))
    return (lambda B: (np.atleast_2d(B) @ C.T).max(axis=1)), C


@pytest.mark.parametrize("seed", range(5))
def test_sawtooth_is_an_upper_bound_of_a_convex_function(seed):
    rng = np.random.default_rng(seed)
    S = 4
    f, _ = _convex_fn(rng, S)
    corners = f(np.eye(S))
    P = rng.dirichlet(np.ones(S) * 0.5, size=12)
    P[:4, 0] = 0  # some points with smaller support
    P /= P.sum(axis=1, keepdims=True)
    v = f(P)
    Q = rng.dirichlet(np.ones(S) * 0.7, size=300)
    Q[:50, 1] = 0
    Q /= Q.sum(axis=1, keepdims=True)
    u = sawtooth(Q, P, v, corners)
    assert np.all(u >= f(Q) - 1e-12)  # valid for any convex function (V* is convex)
    assert np.all(u <= Q @ corners + 1e-12)  # never worse than corner interpolation
    np.testing.assert_allclose(sawtooth(P, P, v, corners), np.minimum(v, P @ corners), atol=1e-12)
    # brute-force definition, state by state
    d = v - P @ corners
    ref = []
    for q in Q:
        best = 0.0
        for i in range(P.shape[0]):
            sup = P[i] > 0
            best = min(best, (q[sup] / P[i, sup]).min() * d[i])
        ref.append(q @ corners + best)
    np.testing.assert_allclose(u, ref, atol=1e-12)


@pytest.mark.parametrize("dense", [True, False])
def test_internal_upper_bound_matches_public_sawtooth(dense):
    rng = np.random.default_rng(7)
    S = 6
    fib = rng.normal(size=(2, S)) + 5.0
    ub = SawtoothUpperBound(fib, capacity=2)
    corners = fib.max(axis=0)
    pts, vals = [], []
    for _ in range(30):
        b = rng.dirichlet(np.ones(S))
        if not dense:
            b[rng.random(S) < 0.5] = 0
            b[:2] += 0.1  # at least two states: corners are tested below
            b /= b.sum()
        val = float(np.minimum(b @ corners, (fib @ b).max()) - rng.random())
        ub.add(b, val)
        if (b > 0).sum() > 1 and val < b @ corners:
            pts.append(b)
            vals.append(val)
    Q = rng.dirichlet(np.ones(S), size=40)
    if not dense:
        Q[rng.random(Q.shape) < 0.3] = 0
        Q[Q.sum(axis=1) == 0, 0] = 1
        Q /= Q.sum(axis=1, keepdims=True)
    ref = np.minimum((Q @ fib.T).max(axis=1), sawtooth(Q, np.array(pts), np.array(vals), corners))
    np.testing.assert_allclose(ub.value(Q), ref, atol=1e-12)
    before = ub.value(Q)
    ub.prune()
    assert np.all(ub.value(Q) >= before - 1e-12)  # pruning only drops information, never invents
    # a corner belief tightens the corner value, which every point's sawtooth uses
    e = np.zeros(S)
    e[3] = 1.0
    ub.add(e, corners[3] - 1.0)
    assert ub.corner[3] == pytest.approx(corners[3] - 1.0)
    assert ub.value(e[None])[0] <= corners[3] - 1.0 + 1e-12


def test_kernel_layout():
    p = random_pomdp(0, S=5, A=2, O=3)
    k = compile_pomdp(p)
    T = p.transitions_dense()
    for a in range(2):
        np.testing.assert_allclose(k.T[a].toarray(), T[:, a, :])
        np.testing.assert_allclose(k.Z[a], p.observations_dense()[:, a, :])
    np.testing.assert_allclose(
        (k.TT_stack @ p.initial_belief).reshape(2, 5), np.einsum("s,sat->at", p.initial_belief, T)
    )


def _exact_mdp_value(T, R, gamma, s0):
    """V*(s0) of a fully observable 2-state MDP in exact rationals (all 4 deterministic policies;
    the floats of T, R and gamma are taken as the exact numbers they are)."""
    from fractions import Fraction
    from itertools import product

    g = Fraction(gamma)
    best = None
    for pol in product(range(T.shape[1]), repeat=2):
        P = [[Fraction(T[s, pol[s], t]) for t in range(2)] for s in range(2)]
        r = [Fraction(R[s, pol[s]]) for s in range(2)]
        # (I - g P) v = r, by Cramer's rule
        a, b = 1 - g * P[0][0], -g * P[0][1]
        c, d = -g * P[1][0], 1 - g * P[1][1]
        det = a * d - b * c
        v = [(r[0] * d - b * r[1]) / det, (a * r[1] - c * r[0]) / det]
        best = v[s0] if best is None else max(best, v[s0])
    return best


@pytest.mark.parametrize("method", ["hsvi", "perseus"])
@pytest.mark.parametrize("gamma", [0.9, 0.999, 1 - 1e-6])
@pytest.mark.parametrize("scale", [1.0, 1e12])
def test_reported_bounds_hold_in_exact_arithmetic(method, gamma, scale):
    """Fully observable 2-state problems from a known state: the POMDP value is the MDP value,
    computed exactly in rationals; the reported bounds must bracket it as exact numbers (not
    only within a tolerance), up to gamma = 1 - 1e-6 and rewards of 1e12."""
    from fractions import Fraction

    from samdp.pomdp import TabularPOMDP, solve

    rng = np.random.default_rng(int(gamma * 1e6) + int(scale))
    for _ in range(3):
        T = rng.dirichlet(np.ones(2), size=(2, 2))
        R = rng.normal(size=(2, 2)) * scale / 3.0
        Z = np.broadcast_to(np.eye(2)[:, None, :], (2, 2, 2))
        p = TabularPOMDP(T, Z, R, gamma, np.array([1.0, 0.0]))
        res = solve(p, method=method, time_limit=5.0, target_gap=0.0, max_iter=30)
        v = _exact_mdp_value(T, R, gamma, 0)
        assert Fraction(res.lower_bound) <= v <= Fraction(res.upper_bound), (
            res.lower_bound, float(v), res.upper_bound
        )

"""The solvers' reported error bounds hold in floating point: checked against exact rational
solutions (fractions.Fraction) of small MDPs, for discounts up to 1 - 1e-6 and rewards up to 1e12."""

from fractions import Fraction

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from samdp import TabularMDP, policy_iteration, value_iteration
from samdp.dynamic_programming import certified_error_bound

GAMMAS = [0.5, 0.9, 0.99, 0.9999, 0.999999, 1 - 1e-6]


def _solve_exact(A_rows: list[list[Fraction]], b: list[Fraction]) -> list[Fraction]:
    """Gaussian elimination over the rationals."""
    n = len(b)
    M = [row[:] + [b[i]] for i, row in enumerate(A_rows)]
    for c in range(n):
        p = next(r for r in range(c, n) if M[r][c] != 0)
        M[c], M[p] = M[p], M[c]
        for r in range(n):
            if r != c and M[r][c] != 0:
                f = M[r][c] / M[c][c]
                M[r] = [x - f * y for x, y in zip(M[r], M[c], strict=True)]
    return [M[i][n] / M[i][i] for i in range(n)]


def exact_optimal_values(mdp: TabularMDP, policy0: np.ndarray) -> list[Fraction]:
    """V* of the MDP exactly as stored (float64 entries read as rationals), by exact policy
    iteration started at ``policy0``."""
    S, A = mdp.n_states, mdp.n_actions
    P = [[[Fraction(float(x)) for x in mdp.transitions_dense()[s, a]] for a in range(A)]
         for s in range(S)]
    R = [[Fraction(float(mdp.expected_rewards[s, a])) for a in range(A)] for s in range(S)]
    g = Fraction(mdp.gamma)
    pi = [int(a) for a in policy0]
    while True:
        rows = [[(1 if s == t else 0) - g * P[s][pi[s]][t] for t in range(S)] for s in range(S)]
        V = _solve_exact(rows, [R[s][pi[s]] for s in range(S)])
        q = [[R[s][a] + g * sum(P[s][a][t] * V[t] for t in range(S)) for a in range(A)]
             for s in range(S)]
        better = [max(range(A), key=lambda a, s=s: q[s][a]) for s in range(S)]
        if all(q[s][better[s]] <= q[s][pi[s]] for s in range(S)):
            return V
        pi = [better[s] if q[s][better[s]] > q[s][pi[s]] else pi[s] for s in range(S)]


def _true_error(values: np.ndarray, V: list[Fraction]) -> Fraction:
    return max(abs(Fraction(float(x)) - y) for x, y in zip(values, V, strict=True))


@st.composite
def mdps(draw):
    S = draw(st.integers(1, 4))
    A = draw(st.integers(1, 3))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    P = rng.random((S, A, S)) ** 3
    P /= P.sum(axis=2, keepdims=True)  # rows sum to 1 only up to rounding: the bound covers it
    scale = 10.0 ** draw(st.integers(0, 12))
    R = (rng.random((S, A)) * 2 - 1) * scale
    gamma = draw(st.sampled_from(GAMMAS))
    return TabularMDP(P, R, gamma)


@settings(max_examples=60, deadline=None)
@given(mdps(), st.sampled_from([1e-3, 1e-6, 1e-10, 1e-14]))
def test_value_iteration_bound_holds_exactly(mdp, tol):
    res = value_iteration(mdp, tol=tol, max_iter=20_000)
    V = exact_optimal_values(mdp, res.policy)
    err = _true_error(res.values, V)
    assert Fraction(res.error_bound) >= err
    if res.converged:
        assert res.error_bound <= tol and res.status == "converged"
    else:
        assert res.status in ("precision_limit", "max_iter") and res.error_bound > tol
        assert "certif" in res.message


@settings(max_examples=40, deadline=None)
@given(mdps())
def test_policy_iteration_bound_holds_exactly(mdp):
    res = policy_iteration(mdp)
    V = exact_optimal_values(mdp, res.policy)
    assert Fraction(res.error_bound) >= _true_error(res.values, V)


def test_the_cases_that_used_to_claim_too_much():
    """gamma 1 - 1e-6 at tol 1e-6 and 1e-10, and rewards x 1e12: the claim is no longer 0."""
    rng = np.random.default_rng(0)
    P = rng.random((10, 2, 10))
    P /= P.sum(axis=2, keepdims=True)
    R = rng.random((10, 2))
    for gamma, scale, tol in [(0.999999, 1.0, 1e-6), (0.999999, 1.0, 1e-10), (0.9, 1e12, 1e-10)]:
        mdp = TabularMDP(P, R * scale, gamma)
        res = value_iteration(mdp, tol=tol)
        err = _true_error(res.values, exact_optimal_values(mdp, res.policy))
        assert Fraction(res.error_bound) >= err > 0
        assert not res.converged and res.status == "precision_limit"
        assert "below what float64 can certify" in res.message


def test_certified_bound_of_an_exact_vector_is_tiny():
    P = np.array([[[0.5, 0.5]], [[0.25, 0.75]]])
    mdp = TabularMDP(P, np.array([[1.0], [0.0]]), 0.5)
    V = exact_optimal_values(mdp, np.zeros(2, dtype=int))
    v = np.array([float(x) for x in V])
    assert certified_error_bound(mdp, v) < 1e-14
    assert certified_error_bound(mdp, v + 1e-3) >= 1e-3

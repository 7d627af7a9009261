"""The point-based solvers' policy-graph evaluations at a cost bounded before it starts
(``linsolve.BoundedSolver``, ``policy_graph.graph_lower_values``) and the evaluation of the
witness graph's part reachable from b0 (``policy_graph.reachable_graph_step``): a block whose LU
is estimated too costly gets a bounded Krylov solve, and whatever the solve reached, the values
returned are valid lower bounds of the graph's exact values."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from samdp import random_models
from samdp.pomdp import hsvi, linsolve, policy_graph
from samdp.pomdp.compiled import compile_pomdp
from samdp.pomdp.fsc import FiniteStateController
from samdp.pomdp.hsvi import HSVIOptions
from samdp.pomdp.solvers import solve


def _graph(k, N: int, seed: int):
    """A random deterministic policy graph of N nodes with one large cycle (so the whole system
    is one strongly connected block)."""
    rng = np.random.default_rng(seed)
    acts = rng.integers(k.n_actions, size=N)
    tr = rng.integers(N, size=(N, k.n_observations))
    tr[:, 0] = (np.arange(N) + 1) % N
    return acts, tr


def _system(n: int, seed: int) -> sp.csr_matrix:
    rng = np.random.default_rng(seed)
    M = rng.random((n, n)) * (rng.random((n, n)) < 8.0 / n)
    M[np.arange(n), (np.arange(n) + 1) % n] += 0.5
    M /= M.sum(axis=1, keepdims=True)
    return sp.csr_matrix(M)


@pytest.mark.parametrize("seed", range(3))
def test_unconverged_evaluation_is_a_valid_lower_bound(monkeypatch, seed):
    """With every system forced onto a 3-iteration Krylov solve (LU refused), the values are
    below the exact ones (the shift by the Bellman residual over 1 - gamma), and the work of the
    iterations is counted."""
    p = random_models.random_pomdp(6, 2, 3, gamma=0.95, sparsity=0.4, seed=seed)
    k = compile_pomdp(p)
    acts, tr = _graph(k, 12, seed)
    exact = FiniteStateController(acts, tr, 0).evaluate(k)
    monkeypatch.setattr(linsolve, "DENSE_MAX", 0)
    monkeypatch.setattr(linsolve, "DENSE_FILL_MAX", 0)
    monkeypatch.setattr(linsolve, "KRYLOV_MIN", 0)
    monkeypatch.setattr(linsolve, "KRYLOV_SHORT", 3)
    monkeypatch.setattr(policy_graph, "PG_LU_FREE", -1.0)  # no LU at all
    al = _Archive()
    W, work = policy_graph.graph_lower_values(k, acts, tr, al)
    assert al.lu_fill == {}  # no factorisation ran
    assert work == 0.0  # (Krylov iterations: within the callers' per-nonzero count)
    assert np.all(W <= exact + 1e-9)
    assert np.abs(W - exact).max() > 1e-6  # it really was not converged


@pytest.mark.parametrize("seed", range(3))
def test_bounded_evaluation_equals_the_exact_one_when_affordable(seed):
    p = random_models.random_pomdp(30, 3, 3, gamma=0.99, sparsity=0.2, seed=seed)
    k = compile_pomdp(p)
    acts, tr = _graph(k, 40, seed)  # 1,200 unknowns: sparse LU
    exact = FiniteStateController(acts, tr, 0).evaluate(k)
    al = _Archive()
    W, work = policy_graph.graph_lower_values(k, acts, tr, al)
    assert np.abs(W - exact).max() <= 1e-8 * (1 + np.abs(exact).max())
    assert al.lu_fill["rho"] >= 1.0 and work > 0  # the fill measured, remembered


def test_lu_refused_when_its_estimated_cost_exceeds_the_budget():
    """The fill ratio measured on one system predicts the next one's LU cost; over budget, the
    solve is a bounded Krylov one (no factorisation) and its work is that of its iterations."""
    M, r = _system(1500, 0), np.ones(1500)
    mem: dict = {}
    s = linsolve.BoundedSolver(np.inf, 4.0, mem)
    x = s(M, r, 0.99)
    assert "rho" in mem and s.work > 0
    A = sp.identity(1500) - 0.99 * M
    assert np.abs(A @ x - r).max() < 1e-9
    est = s.lu_estimate(1500, A.nnz)
    tight = linsolve.BoundedSolver(0.5 * est, 4.0, dict(mem))
    y = tight(M, r, 0.99)
    assert tight.memory == mem  # no new factorisation
    assert tight.work == 0.0
    assert 0 < tight.krylov_work <= 4.0 * 2 * (linsolve.KRYLOV_SHORT + 1) * (A.nnz + 1500)
    assert np.isfinite(y).all()
    # the estimate grows with the size (the fill ratio is scaled linearly above its reference)
    assert s.lu_estimate(3000, 2 * A.nnz) > 4 * est


@pytest.mark.parametrize("seed", range(3))
def test_reachable_policy_graph_step_adds_valid_plan_values(monkeypatch, seed):
    """When the whole witness graph is too large to evaluate, the part reachable from b0 is:
    it adds vectors, the plan controller's exact value is at least the lower bound, and the
    bounds hold the optimum (brute-force interval)."""
    from brute import pomdp_value_interval

    p = random_models.random_pomdp(4, 2, 2, gamma=0.5, sparsity=0.3, observation_power=3,
                                   seed=seed)
    lo_star, hi_star = pomdp_value_interval(p, H=7)
    calls = []
    orig = policy_graph.reachable_graph_step

    def counting(k, al, B, max_size):
        calls.append(orig(k, al, B, max_size))
        return calls[-1]

    monkeypatch.setattr(hsvi, "reachable_graph_step", counting)
    monkeypatch.setattr(hsvi, "policy_graph_step", lambda *a: 0)  # the whole graph never fits
    opts = HSVIOptions(policy_graph_max=4 * 8, burst_rounds=0)  # at most 8 nodes
    res = solve(p, max_iter=30, time_limit=1e4, target_gap=1e-6, options=opts)
    assert calls and max(calls) > 0  # the reachable step ran and added vectors
    span = 1 + abs(lo_star)
    assert res.lower_bound <= hi_star + 1e-9 and res.upper_bound >= lo_star - 1e-9
    fv = res.fsc("plans").value(p)
    assert fv >= res.lower_bound - 1e-6 * span


class _Archive:
    """The part of an AlphaArchive that graph_lower_values reads (its work, its memory)."""

    work = 0.0

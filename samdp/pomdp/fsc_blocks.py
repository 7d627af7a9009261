"""Exact values of a finite-state controller, one strongly connected set of nodes at a time.

A solver's plan graph is nearly acyclic (each backed-up plan continues with older plans; only
policy-graph nodes and blind policies loop), so the controller's ``(N*S)``-unknown system
splits into small blocks solved from the sinks up; :class:`samdp.pomdp.fsc.
FiniteStateController.evaluate` takes these paths above ``linsolve.DENSE_MAX`` unknowns.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .compiled import plan_backup
from .linsolve import DENSE_MAX, solve_discounted

__all__ = ["deterministic_by_blocks", "deterministic_entries", "solve_by_components"]


def solve_by_components(M: sp.csr_matrix, r: np.ndarray, gamma: float, N: int, S: int):
    """Solve the controller system one strongly connected set of nodes at a time.

    A solver's plan graph is nearly acyclic (each backed-up plan continues with older plans;
    only policy-graph nodes and blind policies loop), so its (N*S)-unknown system splits into
    blocks of one or a few nodes, solved from the sinks up (each block's right-hand side holds
    the values of the blocks it leads to). Returns None when the nodes form one large
    component (more than half the nodes), where the whole system is solved at once instead.
    The result is certified like any other (its residual on the whole system).
    """
    Mc = M.tocoo()
    n_comp, lab, size, pred, left = _condensation(Mc.row // S, Mc.col // S, N)
    if n_comp == 1 or size.max() > N // 2:
        return None
    ready = list(np.nonzero(left == 0)[0])
    members = np.split(np.argsort(lab, kind="stable"), np.cumsum(size)[:-1])
    Mr = sp.csr_matrix(M)
    x = np.zeros(N * S)
    solved = 0
    while ready:
        c = ready.pop()
        idx = (members[c][:, None] * S + np.arange(S)).ravel()
        rows = Mr[idx]
        rhs = r[idx] + gamma * (rows @ x)  # x is 0 on this block: only solved blocks count
        x[idx] = solve_discounted(rows[:, idx], rhs, gamma)[0]
        solved += 1
        for q in pred.indices[pred.indptr[c] : pred.indptr[c + 1]]:
            left[q] -= 1
            if left[q] == 0:
                ready.append(q)
    if solved != n_comp:  # cannot happen for a condensation (a DAG); never return a partial x
        return None
    res = (x - gamma * (Mr @ x) - r) if r.size else r
    err = float(np.abs(res).max(initial=0.0)) / (1.0 - gamma)
    return x if np.isfinite(err) else None


def deterministic_entries(k, a: int, src: np.ndarray, dst: np.ndarray,
                          ok: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Entries of a deterministic controller's system for nodes that take action ``a``.

    Node ``src[i]`` (a row-block index) goes to node ``dst[i, o]`` (a column-block index) after
    observation o, for the observations with ``ok[i, o]`` (all when None). Returns ``(rows,
    cols, vals)`` of ``M[src*S + s, dst*S + s'] = sum_o T[a][s, s'] Z[a][s', o]``, the sum over
    the observations that lead to the same node. The observations are summed first (one
    entry per node, successor node and nonzero of ``T[a]``, not one per observation as well),
    and entries whose observations are impossible at ``s'`` are left out: on ``iff`` (22
    observations, 6-7 distinct successors per node, 4 possible observations per state) that
    builds 2.6x fewer entries, 10x faster, and the solves run on the true nonzeros only.
    """
    S, O = k.n_states, k.n_observations
    src, dst = np.asarray(src, dtype=np.int64), np.asarray(dst, dtype=np.int64)
    if ok is None:
        ii = np.repeat(np.arange(src.size), O)
        oo = np.tile(np.arange(O), src.size)
    else:
        ii, oo = np.nonzero(ok)
    if ii.size == 0:
        e = np.zeros(0, dtype=np.int64)
        return e, e, np.zeros(0)
    n_dst = int(dst[ii, oo].max()) + 1
    pair, inv = np.unique(src[ii] * n_dst + dst[ii, oo], return_inverse=True)
    ind = np.zeros((pair.size, O))
    ind[inv.ravel(), oo] = 1.0
    z = ind @ k.Z[a].T  # (pairs, S): observation mass from each node toward each successor
    Ta = k.cache.get(("T_coo", a))
    if Ta is None:
        Ta = k.cache[("T_coo", a)] = k.T[a].tocoo()
    vals = Ta.data[None, :] * z[:, Ta.col]  # (pairs, nnz(T[a]))
    pi, ei = np.nonzero(vals)
    return (pair // n_dst)[pi] * S + Ta.row[ei], (pair % n_dst)[pi] * S + Ta.col[ei], vals[pi, ei]


def _condensation(nu: np.ndarray, nv: np.ndarray, N: int):
    """Strongly connected components of the node graph with edges ``nu[e] -> nv[e]``:
    ``(n_comp, labels (N,), sizes (n_comp,), predecessors (CSR, component -> components
    leading to it), out-degrees (n_comp,) in the condensation)``."""
    from scipy.sparse.csgraph import connected_components

    G = sp.csr_matrix((np.ones(nu.size), (nu, nv)), shape=(N, N))
    n_comp, lab = connected_components(G, directed=True, connection="strong")
    cu, cv = lab[nu], lab[nv]
    cross = cu != cv
    E = sp.csr_matrix((np.ones(int(cross.sum())), (cu[cross], cv[cross])), shape=(n_comp, n_comp))
    E.sum_duplicates()
    return n_comp, lab, np.bincount(lab, minlength=n_comp), sp.csr_matrix(E.T), np.diff(E.indptr)


def deterministic_by_blocks(k, acts: np.ndarray, succ: np.ndarray,
                            solver=None) -> np.ndarray | None:
    """Values ``W`` (N, S) of a deterministic controller, one strongly connected set of nodes
    at a time, without building the whole ``(N*S, N*S)`` system.

    Components are solved from the sinks up, a whole level of the condensation at once: a node
    whose successors are all solved is one plan backup (:func:`samdp.pomdp.compiled.plan_backup`,
    no solve at all); a node that loops only to itself solves the (S, S) system
    ``(I - gamma T[a] diag(z)) w = rhs`` (z the observation mass of the self-loops; batched
    dense LU up to ``DENSE_MAX`` states, else ``solve_discounted``); a larger component builds
    and solves its own system. Returns None when the nodes form one large component (more than
    half of them, N > 1) or the answer is not finite (the caller then solves the whole
    system); the answer is checked like any LU answer (finite residual on every node).

    ``solver(M, rhs, gamma) -> x``, optional, solves each block's system instead of
    ``solve_discounted``: the solvers' bounded-cost evaluation
    (:class:`samdp.pomdp.linsolve.BoundedSolver`).
    """
    N, S, O = succ.shape[0], k.n_states, k.n_observations
    ok = k.Z.any(axis=1)[acts]  # (N, O): observation possible after the node's action
    nu = np.repeat(np.arange(N), O)[ok.ravel()]
    n_comp, lab, size, pred, left = _condensation(nu, succ.ravel()[ok.ravel()], N)
    if N > 1 and size.max() > N // 2:
        return None
    if solver is None:
        def solver(M, rhs, gamma):
            return solve_discounted(M, rhs, gamma)[0]
    inside = ok & (lab[succ] == lab[:, None])  # (N, O): successor in the node's own component
    order = np.argsort(lab, kind="stable")
    start = np.concatenate([[0], np.cumsum(size)])
    X = np.zeros((N, S))
    ready = np.nonzero(left == 0)[0]
    solved = 0
    while ready.size:
        nodes = np.concatenate([order[start[c] : start[c + 1]] for c in ready])
        _solve_level(k, acts, succ, inside, lab, size, nodes, X, solver)
        solved += ready.size
        dec = np.bincount(pred[ready].indices, minlength=n_comp)
        left = left - dec
        ready = np.nonzero((left == 0) & (dec > 0))[0]
    if solved != n_comp:  # cannot happen for a condensation (a DAG); never return a partial X
        return None
    res = 0.0
    for a in np.unique(acts):
        sel = np.nonzero(acts == a)[0]
        res = max(res, float(np.abs(plan_backup(k, int(a), X, succ[sel]) - X[sel]).max()))
    return X if np.isfinite(res) and np.isfinite(X).all() else None


def _solve_level(k, acts, succ, inside, lab, size, nodes, X, solver) -> None:
    """Solve the nodes ``nodes`` (whole components whose successor components are solved) into
    ``X`` (N, S): right-hand sides by plan backups over the solved successors, then the loops."""
    S, gamma = k.n_states, k.gamma
    for a in np.unique(acts[nodes]):
        g = nodes[acts[nodes] == a]
        X[g] = plan_backup(k, int(a), X, succ[g], keep=~inside[g])
    cyc = nodes[inside[nodes].any(axis=1)]
    if cyc.size == 0:
        return
    single = cyc[size[lab[cyc]] == 1]
    for a in np.unique(acts[single]):
        g = single[acts[single] == a]
        z = inside[g].astype(np.float64) @ k.Z[a].T  # (n, S): mass of the self-loops
        if S <= DENSE_MAX:
            D = -gamma * k.T[a].toarray()[None] * z[:, None, :]
            D[:, np.arange(S), np.arange(S)] += 1.0
            X[g] = np.linalg.solve(D, X[g][:, :, None])[:, :, 0]
        else:
            for i, n in enumerate(g):
                X[n] = solver(k.T[a] @ sp.diags(z[i]), X[n], gamma)
    pos = np.full(succ.shape[0], -1)
    for c in np.unique(lab[cyc[size[lab[cyc]] > 1]]):
        mem = nodes[lab[nodes] == c]
        pos[mem] = np.arange(mem.size)
        rows, cols, vals = [], [], []
        for a in np.unique(acts[mem]):
            sel = np.nonzero(acts[mem] == a)[0]
            r, c, v = deterministic_entries(k, int(a), sel, pos[succ[mem[sel]]], inside[mem[sel]])
            rows.append(r)
            cols.append(c)
            vals.append(v)
        m = mem.size * S
        M = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                          shape=(m, m))
        X[mem] = solver(M, X[mem].ravel(), gamma).reshape(mem.size, S)

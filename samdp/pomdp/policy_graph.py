"""Point-based policy iteration step (Ji, Parr, Li, Liao, Carin, "Point-based policy
iteration", AAAI 2007): turn the current vectors into a policy graph by witness beliefs, evaluate
it exactly, and add its node values as new vectors. The nodes' successors are nodes of the same
graph, so the archive stays an exact plan graph (each new vector IS the value of a controller
node)."""

from __future__ import annotations

import numpy as np

from .alphas import AlphaArchive, argmax_rows
from .compiled import CompiledPOMDP, plan_backup
from .work import CALL_WORK, PG_EVAL_COST, PG_LU_FREE, PG_LU_SHARE, PG_STEP_CALLS, SPARSE_COST

__all__ = ["graph_lower_values", "policy_graph_step", "reachable_graph_step"]


def graph_lower_values(k: CompiledPOMDP, acts: np.ndarray, tr: np.ndarray,
                       al: AlphaArchive | None = None):
    """Values of the deterministic policy graph (actions ``acts`` (N,), successors ``tr``
    (N, O)) at a cost bounded before it starts: ``(W (N, S), counted work)``, W None when no
    finite answer came.

    The graph is evaluated as :meth:`samdp.pomdp.fsc.FiniteStateController.evaluate` does (one
    strongly connected set of nodes at a time, or the whole system), each system by
    :class:`samdp.pomdp.linsolve.BoundedSolver` (LU up to ``LU_BOUNDED_MAX`` unknowns, else a
    bounded number of BiCGSTAB iterations), so a large block at a long discount costs at most a
    known multiple of its nonzeros, and that cost is counted. The answer is then made a valid
    lower bound of the graph's values: with ``d = max(W - B W)`` (B the graph's Bellman
    operator), ``W - max(d, 0) / (1 - gamma) <= B(W - ...)`` holds, hence (B monotone, a
    contraction) it is below the exact values. The shift is applied when it exceeds the exact
    evaluation's own certified tolerance (``linsolve.RTOL`` relative), so answers as exact as
    :meth:`~samdp.pomdp.fsc.FiniteStateController.evaluate`'s are kept as they are; only an
    unconverged Krylov block shifts the values, by its residual over ``1 - gamma``.

    With ``al`` (the solve's archive), the LU factorisations of one evaluation may cost at most
    ``max(PG_LU_FREE, PG_LU_SHARE * al.work)`` (estimated before each, see ``BoundedSolver``),
    and the fill ratios measured are remembered across the solve's evaluations (``al.lu_fill``).
    """
    from .fsc import FiniteStateController
    from .linsolve import RTOL, BoundedSolver

    if al is None:
        solver = BoundedSolver(sparse_cost=SPARSE_COST)
    else:
        mem = al.__dict__.setdefault("lu_fill", {})
        budget = max(PG_LU_FREE, PG_LU_SHARE * al.work)
        solver = BoundedSolver(budget, SPARSE_COST, mem)
    W = FiniteStateController(acts, tr, 0).evaluate(k, solver=solver)
    if not np.isfinite(W).all():
        return None, solver.work
    if not solver.inexact:  # every system solved as exactly as evaluate() would
        return W, solver.work
    d = 0.0
    for a in np.unique(acts):
        sel = np.nonzero(acts == a)[0]
        d = max(d, float((W[sel] - plan_backup(k, int(a), W, tr[sel])).max()))
    if d / (1.0 - k.gamma) > RTOL * (1.0 + float(np.abs(W).max(initial=0.0))):
        W = W - d / (1.0 - k.gamma)
    return W, solver.work


def policy_graph_step(k: CompiledPOMDP, al: AlphaArchive, B: np.ndarray) -> int:
    """Evaluate the witness policy graph of the active vectors on beliefs B (n, S).

    Returns the number of new vectors activated (those better than the current lower bound at
    some belief of B).
    """
    al.prune_at(B)
    V = al.matrix
    acts = al.act[al.active]
    K, O = V.shape[0], k.n_observations
    sc = B @ V.T
    al.work += sc.size * k.n_states + PG_STEP_CALLS * CALL_WORK
    wit = B[(sc - sc.max(axis=1, keepdims=True)).argmax(axis=0)]  # (K, S) witness beliefs
    tr = np.zeros((K, O), dtype=np.int64)
    for a in np.unique(acts):
        sel = np.nonzero(acts == a)[0]
        bt = np.asarray(k.TT[a] @ wit[sel].T).T  # (n_a, S)
        default = (bt @ V.T).argmax(axis=1)
        nb = (bt[:, :, None] * k.Z[a][None]).transpose(0, 2, 1).reshape(-1, k.n_states)
        best = argmax_rows(nb, V).reshape(sel.size, O)
        p = nb.sum(axis=1).reshape(sel.size, O)
        tr[sel] = np.where(p > 0, best, default[:, None])
    W, ev_work = graph_lower_values(k, acts, tr, al)
    if W is None:
        al.work += ev_work
        return 0
    cur = sc.max(axis=1)
    better = (B @ W.T > cur[:, None] + 1e-12).any(axis=0)
    # counted work: witness successors (K*O beliefs scored against K vectors), the scores of the
    # new values on B, and the exact evaluation, by the nonzeros of its system (K * nnz(T_a) * O)
    nnz = np.array([k.T[a].nnz for a in range(k.n_actions)])
    al.work += (K * (O + 1) * K + sc.size) * k.n_states + max(
        PG_EVAL_COST * O * nnz[acts].sum(), ev_work)
    return _add_activating(al, W, acts, tr, better)


def reachable_graph_step(k: CompiledPOMDP, al: AlphaArchive, B: np.ndarray, max_size: int) -> int:
    """:func:`policy_graph_step` restricted to the nodes reachable from b0's best vector.

    For when the whole witness graph is too large to evaluate (``nodes * states > max_size``):
    the witness successors are found node by node from b0's best vector (breadth first), and
    the closed set of reachable nodes is evaluated (:func:`graph_lower_values`) if
    ``nodes * states <= max_size``. Its nodes' successors are nodes of the same set, so the new
    vectors are plan values (or valid lower bounds of them). Returns the number of new vectors
    activated (better than the current lower bound at b0 or at some belief of B), 0 when the
    reachable set is too large.
    """
    V = al.matrix
    acts_all = al.act[al.active]
    K, O, S = V.shape[0], k.n_observations, k.n_states
    sc = B @ V.T
    wit = B[(sc - sc.max(axis=1, keepdims=True)).argmax(axis=0)]  # (K, S) witness beliefs
    al.work += sc.size * S + PG_STEP_CALLS * CALL_WORK
    order = [int((V @ k.b0).argmax())]
    pos = {order[0]: 0}
    rows: list[list[int]] = []
    i = 0
    while i < len(order):
        n = order[i]
        a = int(acts_all[n])
        bt = np.asarray(k.TT[a] @ wit[n]).ravel()  # (S,) = wit[n] @ T[a]
        nb = bt[None, :] * k.Z[a].T  # (O, S) unnormalised successors
        best = (nb @ V.T).argmax(axis=1)
        default = int((V @ bt).argmax())
        succ = np.where(nb.sum(axis=1) > 0, best, default)
        al.work += (O + 1) * K * S + 3 * CALL_WORK
        row = []
        for m in succ.tolist():
            if m not in pos:
                pos[m] = len(order)
                order.append(m)
            row.append(pos[m])
        rows.append(row)
        i += 1
        if len(order) * S > max_size:
            return 0
    ids = np.asarray(order)
    acts = acts_all[ids]
    tr = np.asarray(rows, dtype=np.int64)
    W, ev_work = graph_lower_values(k, acts, tr, al)
    nnz = np.array([k.T[a].nnz for a in range(k.n_actions)])
    al.work += max(PG_EVAL_COST * O * nnz[acts].sum(), ev_work)
    if W is None:
        return 0
    al.work += (B.shape[0] + 1) * W.shape[0] * S
    Bx = np.vstack([k.b0[None], B])
    cur = np.concatenate([[float((V @ k.b0).max())], sc.max(axis=1)])
    better = (Bx @ W.T > cur[:, None] + 1e-12).any(axis=0)
    return _add_activating(al, W, acts, tr, better)


def _add_activating(al: AlphaArchive, W: np.ndarray, acts: np.ndarray, tr: np.ndarray,
                    better: np.ndarray) -> int:
    """Add the policy graph's vectors ``W`` (their successors ``tr`` index the new block) to
    ``al`` and activate those that are ``better`` somewhere; returns how many were activated."""
    base = al.n
    al.add(W, acts, base + tr)
    new = base + np.nonzero(better)[0]
    if new.size:
        al.activate(new)
    return int(new.size)

"""Point-based policy iteration step (Ji, Parr, Li, Liao, Carin, "Point-based policy
iteration", AAAI 2007): turn the current vectors into a policy graph by witness beliefs, evaluate
it exactly, and add its node values as new vectors. The nodes' successors are nodes of the same
graph, so the archive stays an exact plan graph (each new vector IS the value of a controller
node)."""

from __future__ import annotations

import numpy as np

from .alphas import AlphaArchive, argmax_rows
from .compiled import CompiledPOMDP
from .work import CALL_WORK, PG_EVAL_COST, PG_STEP_CALLS

__all__ = ["policy_graph_step"]


def policy_graph_step(k: CompiledPOMDP, al: AlphaArchive, B: np.ndarray) -> int:
    """Evaluate the witness policy graph of the active vectors on beliefs B (n, S).

    Returns the number of new vectors activated (those better than the current lower bound at
    some belief of B).
    """
    from .fsc import FiniteStateController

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
    W = FiniteStateController(acts, tr, 0).evaluate(k)
    cur = sc.max(axis=1)
    better = (B @ W.T > cur[:, None] + 1e-12).any(axis=0)
    # counted work: witness successors (K*O beliefs scored against K vectors), the scores of the
    # new values on B, and the exact evaluation, by the nonzeros of its system (K * nnz(T_a) * O)
    nnz = np.array([k.T[a].nnz for a in range(k.n_actions)])
    al.work += (K * (O + 1) * K + sc.size) * k.n_states + PG_EVAL_COST * O * nnz[acts].sum()
    base = al.n
    al.add(W, acts, base + tr)
    ids = base + np.nonzero(better)[0]
    if ids.size:
        al.activate(ids)
    return int(ids.size)

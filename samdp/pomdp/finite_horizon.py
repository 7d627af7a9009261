"""Finite horizon (gamma <= 1 allowed): stage-wise point-based backups from the zero terminal
value, exact by belief-tree enumeration when the tree is small."""

from __future__ import annotations

import numpy as np

from .alphas import AlphaArchive, backup, next_beliefs
from .beliefs import step_beliefs
from .bounds import fib_terms
from .compiled import CompiledPOMDP

__all__ = ["finite_horizon"]

_TREE_MAX = 20_000  # largest number of distinct beliefs per level for the exact tree backup


def _unique_rows(X: np.ndarray) -> np.ndarray:
    _, idx = np.unique(np.round(X, 12), axis=0, return_index=True)
    return X[np.sort(idx)]


def _children_all(k: CompiledPOMDP, B: np.ndarray) -> np.ndarray:
    """All successor beliefs with positive probability of the beliefs B (n, S)."""
    BT, p = next_beliefs(k, B)
    ii, aa, oo = np.nonzero(p > 0)
    rows = BT[aa, :, ii] * k.Z[aa, :, oo]
    return rows / p[ii, aa, oo][:, None]


def finite_horizon(k: CompiledPOMDP, H: int, n_beliefs: int, seed: int):
    """H-step value at b0 by stage-wise point-based backups from the zero terminal value.

    With every reachable belief of each level in its stage's belief set (the tree is small), the
    backups are exact and ``lower == upper`` is the optimal H-step value. Otherwise the belief
    sets are random walks (a valid lower bound) and the upper bound is the finite-horizon fast
    informed bound.

    Returns (vectors (K, S), actions (K,), lower, upper, exact, beliefs).
    """
    if H < 1:
        raise ValueError(f"horizon must be >= 1, got {H}")
    S, O = k.n_states, k.n_observations
    levels = [k.b0[None]]
    exact = True
    for _ in range(H - 1):
        if levels[-1].shape[0] * k.n_actions * k.n_observations > 20 * _TREE_MAX:
            exact = False  # too many children to enumerate (memory): sample instead
            break
        nxt = _unique_rows(_children_all(k, levels[-1]))
        if nxt.shape[0] > _TREE_MAX:
            exact = False
            break
        levels.append(nxt)
    if not exact:
        rng = np.random.default_rng(seed)
        levels = [k.b0[None]]
        cur = np.repeat(k.b0[None], max(1, n_beliefs // H), axis=0)
        for _ in range(H - 1):
            cur = step_beliefs(k, cur, rng.integers(k.n_actions, size=cur.shape[0]), rng)
            levels.append(_unique_rows(cur))
    al = AlphaArchive(S, O)
    al.add(np.zeros((1, S)), np.zeros(1, dtype=np.int64), np.zeros((1, O), dtype=np.int64))
    al.set_active(np.arange(1))
    for t in range(H - 1, -1, -1):
        bk = backup(k, al, levels[t])
        stage = AlphaArchive(S, O)
        stage.set_active(stage.add(bk.vec, bk.act, np.zeros((bk.vec.shape[0], O), np.int64)))
        al = stage
    lower = float((al.matrix @ k.b0).max())
    if exact:
        upper = lower
    else:
        # finite-horizon FIB: alpha^0 = 0, alpha^t = FIB sweep of alpha^{t-1}
        alpha = np.zeros((k.n_actions, S))
        for _ in range(H):
            alpha = k.R.T + k.gamma * fib_terms(k, alpha).max(axis=3).sum(axis=2)
        upper = float((alpha @ k.b0).max())
    return al.matrix.copy(), al.act[al.active].copy(), lower, upper, exact, np.concatenate(levels)

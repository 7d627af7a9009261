"""Bounds that hold in floating point: the solvers' lower and upper bounds at b0, moved by a
bound on their rounding and on the plans' Bellman residual."""

from __future__ import annotations

import numpy as np

from .alphas import AlphaArchive
from .compiled import CompiledPOMDP, plan_backup
from .work import CALL_WORK

__all__ = ["certified_bounds", "rounding_allowance"]

_U = np.finfo(np.float64).eps / 2  # unit round-off


def rounding_allowance(k: CompiledPOMDP) -> float:
    """A bound on the rounding error of any value the solvers compute for this model.

    One backup sums at most ``n = max nnz(T row) * O + S + A`` products of size at most
    ``V = max|R| / (1 - gamma)``, so it errs by at most ``n * u * V`` (u the unit round-off; the
    standard bound for sums of n terms, doubled for the products); errors of successive backups
    are discounted, so every computed bound is off by at most ``2 n u V / (1 - gamma)``.
    """
    nnz_row = max(int(np.diff(t.indptr).max()) if t.nnz else 0 for t in k.T)
    n = nnz_row * k.n_observations + k.n_states + k.n_actions
    v = float(np.abs(k.R).max()) / (1.0 - k.gamma)
    return 4.0 * n * _U * v / (1.0 - k.gamma)


def _plan_residual(k: CompiledPOMDP, al: AlphaArchive, start: int) -> float:
    """Bellman residual of the stored plan values over the plans reachable from ``start``.

    ``max_i |R[:, a_i] + gamma sum_o T[a_i] (Z[a_i][:, o] * vec[succ[i, o]]) - vec[i]|`` over the
    closure of ``start`` under ``succ``; the true values of those plans are within
    ``residual / (1 - gamma)`` of the stored vectors (a contraction on a closed set of nodes).
    """
    seen = np.zeros(al.n, dtype=bool)
    seen[start] = True
    frontier = np.array([start])
    while frontier.size:
        nxt = np.unique(al.succ[frontier])
        nxt = nxt[~seen[nxt]]
        seen[nxt] = True
        frontier = nxt
    ids = np.nonzero(seen)[0]
    res = 0.0
    for a in np.unique(al.act[ids]):
        sel = ids[al.act[ids] == a]
        back = plan_backup(k, int(a), al.vec, al.succ[sel])
        res = max(res, float(np.abs(back - al.vec[sel]).max()))
    al.work += ids.size * k.n_observations * k.n_states * 2 + CALL_WORK
    return res


def certified_bounds(k: CompiledPOMDP, al: AlphaArchive, upper: float) -> tuple[float, float]:
    """The lower and upper bounds at b0 that hold in floating point.

    Lower: the best stored plan value at b0, less its plans' residual / (1 - gamma) (the
    exact-evaluation steps solve linear systems only to a tolerance) and the rounding allowance;
    upper: ``upper`` plus the rounding allowance (:func:`rounding_allowance`). Both moves are
    tiny on ordinary problems and keep ``lower <= V*(b0) <= upper`` true when gamma is near 1
    or the rewards are large.
    """
    vals = al.matrix @ k.b0
    j = int(vals.argmax())
    eps = rounding_allowance(k)
    res = _plan_residual(k, al, int(al.active[j]))
    return float(vals[j]) - res / (1.0 - k.gamma) - eps, float(upper) + eps

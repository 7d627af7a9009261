"""Bounds on the optimal value of a discounted POMDP: QMDP, fast informed bound, blind policies,
and the sawtooth interpolation of an upper bound known at a set of beliefs.

All bounds here are *valid*: the upper bounds are >= V* everywhere, the lower bounds are the
exact values of concrete policies (so <= V*). Value iteration for the upper bounds starts from
``R_max / (1 - gamma)``, which is above the operator's fixed point, and the operators are monotone,
so every iterate is itself a valid upper bound; stopping early never breaks validity.

References
----------
- M. Hauskrecht, "Value-function approximations for partially observable Markov decision
  processes", JAIR 13 (2000): QMDP, the fast informed bound (FIB), the sawtooth interpolation.
- T. Smith and R. Simmons, "Point-based POMDP algorithms: improved analysis and implementation",
  UAI 2005 (HSVI2): FIB initialisation, blind-policy lower bound, sawtooth with corner values.

The bounds take a model or its compiled arrays (:mod:`samdp.pomdp.compiled`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .compiled import CompiledPOMDP, compile_pomdp, require_discounted
from .linsolve import DENSE_FILL, DENSE_FILL_MAX, DENSE_MAX, solve_discounted

__all__ = [
    "BoundVectors",
    "qmdp_bound",
    "fast_informed_bound",
    "fib_terms",
    "blind_lower_bound",
    "sawtooth",
]


@dataclass(frozen=True)
class BoundVectors:
    """A bound given by one alpha vector per action: ``V(b) ~ max_a vectors[a] @ b``.

    Attributes
    ----------
    vectors : ndarray (A, S)
        ``vectors[a, s]``; for an upper bound, ``max_a vectors[a] @ b >= V*(b)`` for every belief.
    kind : str
        "upper" or "lower".
    iterations : int
        Value-iteration sweeps performed.
    residual : float
        Sup-norm change of the last sweep.
    converged : bool
        Whether ``residual`` fell below the requested tolerance.
    """

    vectors: np.ndarray
    kind: str
    iterations: int
    residual: float
    converged: bool

    def value(self, belief: np.ndarray) -> np.ndarray:
        """Bound at ``belief`` (shape (S,) or (n, S)) -> scalar or (n,)."""
        return (np.asarray(belief) @ self.vectors.T).max(axis=-1)


def _upper_start(k: CompiledPOMDP) -> np.ndarray:
    return np.full((k.n_actions, k.n_states), k.R.max() / (1.0 - k.gamma))


def qmdp_bound(pomdp, tol: float = 1e-9, max_iter: int = 100_000) -> BoundVectors:
    """QMDP upper bound: ``Q_MDP(s, a)`` of the fully observable MDP, one vector per action.

    Parameters
    ----------
    pomdp : TabularPOMDP
    tol : float
        Stop when the sup-norm change of a sweep is below ``tol``.
    max_iter : int

    Returns
    -------
    BoundVectors with ``vectors[a, s] = Q_MDP(s, a)`` (kind "upper").
    """
    k = compile_pomdp(pomdp)
    require_discounted(k, "qmdp_bound")
    Q = _upper_start(k)
    res = np.inf
    it = 0
    for it in range(1, max_iter + 1):  # noqa: B007
        V = Q.max(axis=0)
        Qn = k.R.T + k.gamma * (k.T_stack @ V).reshape(k.n_actions, k.n_states)
        res = float(np.abs(Qn - Q).max())
        Q = np.minimum(Qn, Q)  # monotone from above; the min only guards rounding
        if res < tol:
            break
    return BoundVectors(Q, "upper", it, res, res < tol)


def fib_terms(k: CompiledPOMDP, alpha: np.ndarray) -> np.ndarray:
    """``G[a, s, o, a'] = sum_s' T[a][s, s'] Z[a, s', o] alpha[a', s']`` (A, S, O, A)."""
    A, S, O = k.n_actions, k.n_states, k.n_observations
    G = np.empty((A, S, O, A))
    for a in range(A):
        X = k.Z[a][:, :, None] * alpha.T[:, None, :]  # (S', O, A')
        G[a] = (k.T[a] @ X.reshape(S, O * A)).reshape(S, O, A)
    return G


def fast_informed_bound(pomdp, tol: float = 1e-9, max_iter: int = 1000) -> BoundVectors:
    """Fast informed bound (Hauskrecht 2000), tighter than QMDP.

    ``alpha_a(s) = R(s, a) + gamma * sum_o max_a' sum_s' P(s'|s,a) P(o|s',a) alpha_a'(s')``.

    Computed by policy iteration on its (state, action) MDP form: a "policy" picks ``a'`` for each
    ``(a, s, o)``; evaluating it is one sparse linear solve of size ``A*S``; improving it is one
    FIB sweep (sparse-dense products). At the end, with ``r = max(H alpha - alpha, 0)`` from one
    more sweep, ``alpha + r / (1 - gamma)`` is returned, which satisfies ``H beta <= beta`` and so
    is a valid upper bound whatever the round-off (monotonicity of H; see the module docstring).

    Parameters
    ----------
    pomdp : TabularPOMDP
    tol : float
        Improvement threshold of policy iteration (a choice changes only if it gains > tol).
    max_iter : int
        Policy-iteration rounds.

    Returns
    -------
    BoundVectors (A, S), kind "upper"; ``residual`` is the certified ``r``.
    """
    k = compile_pomdp(pomdp)
    require_discounted(k, "fast_informed_bound")
    A, S = k.n_actions, k.n_states
    # structure of the (a, s) -> (a', s') system: for each a, entries (s, s', o) of T[a] * Z[a]
    rows, cols, wts, ch = [], [], [], []
    for a in range(A):
        Ta = k.T[a].tocoo()
        w = Ta.data[:, None] * k.Z[a][Ta.col, :]  # (nnz, O)
        e, o = np.nonzero(w)
        rows.append(a * S + Ta.row[e])
        cols.append(Ta.col[e])
        wts.append(w[e, o])
        ch.append(np.stack([np.full(e.size, a), Ta.row[e], o]))
    rows, cols, wts = np.concatenate(rows), np.concatenate(cols), np.concatenate(wts)
    ch = np.concatenate(ch, axis=1)  # (3, n_entries): the (a, s, o) of each entry
    r_vec = k.R.T.reshape(A * S)
    alpha = k.R.T.copy()
    choice = fib_terms(k, alpha).argmax(axis=3)  # (A, S, O)
    it = 0
    converged = False
    for it in range(1, max_iter + 1):  # noqa: B007
        c = choice[ch[0], ch[1], ch[2]]
        if A * S <= DENSE_MAX or (A * S <= DENSE_FILL_MAX and wts.size >= DENSE_FILL * (A * S) ** 2):
            M = np.bincount(rows * (A * S) + c * S + cols, weights=wts,
                            minlength=(A * S) ** 2).reshape(A * S, A * S)
        else:
            M = sp.csr_matrix((wts, (rows, c * S + cols)), shape=(A * S, A * S))
        # any alpha is made a valid bound at the end (the residual correction): no certificate
        alpha = solve_discounted(M, r_vec, k.gamma, rtol=np.inf)[0].reshape(A, S)
        G = fib_terms(k, alpha)
        cur = np.take_along_axis(G, choice[..., None], axis=3)[..., 0]
        best = G.argmax(axis=3)
        gain = np.take_along_axis(G, best[..., None], axis=3)[..., 0] - cur
        upd = gain > tol
        if not upd.any():
            converged = True
            break
        choice = np.where(upd, best, choice)
    H = k.R.T + k.gamma * G.max(axis=3).sum(axis=2)
    r = max(0.0, float((H - alpha).max()))
    return BoundVectors(alpha + r / (1.0 - k.gamma), "upper", it, r, converged)


def blind_lower_bound(pomdp) -> BoundVectors:
    """Blind-policy lower bound: ``alpha_a`` = exact value of "always play a" (a linear solve).

    ``max_a alpha_a @ b`` is a valid lower bound, and each vector is the value of a one-node
    finite-state controller, which the solvers rely on for exact policy-graph extraction.

    Returns
    -------
    BoundVectors (A, S), kind "lower".
    """
    k = compile_pomdp(pomdp)
    require_discounted(k, "blind_lower_bound")
    S = k.n_states
    if S <= DENSE_MAX:  # all actions in one batched dense solve
        D = -k.gamma * np.stack([t.toarray() for t in k.T])
        D[:, np.arange(S), np.arange(S)] += 1.0
        vecs = np.linalg.solve(D, k.R.T[:, :, None])[:, :, 0]
        return BoundVectors(vecs, "lower", 1, 0.0, True)
    vecs = np.empty((k.n_actions, S))
    for a in range(k.n_actions):
        vecs[a] = solve_discounted(k.T[a], k.R[:, a], k.gamma)[0]
    return BoundVectors(vecs, "lower", 1, 0.0, True)


# ----------------------------------------------------------------------------------------------
# Sawtooth interpolation
# ----------------------------------------------------------------------------------------------
def sawtooth(
    beliefs: np.ndarray,
    points: np.ndarray,
    values: np.ndarray,
    corner_values: np.ndarray,
) -> np.ndarray:
    """Sawtooth upper-bound interpolation (Hauskrecht 2000, eq. for the "sawtooth" bound).

    Given upper-bound values ``values[i] >= V*(points[i])`` and ``corner_values[s] >= V*(e_s)``,

    ``U(b) = c @ b + min(0, min_i  phi_i(b) * (values[i] - c @ points[i]))``,
    ``phi_i(b) = min_{s : points[i, s] > 0} b[s] / points[i, s]``,

    is an upper bound on V* (V* is convex: write b = phi p_i + (1 - phi) q and apply convexity,
    then bound V*(q) by the corner interpolation). Only points whose support lies inside the support
    of b can have ``phi_i(b) > 0``; they are found first with one sparse product.

    Parameters
    ----------
    beliefs : ndarray (n, S) or (S,)
    points : ndarray (m, S)
    values : ndarray (m,)
    corner_values : ndarray (S,)

    Returns
    -------
    ndarray (n,) (or a scalar for a single belief).
    """
    B = np.atleast_2d(np.asarray(beliefs, dtype=float))
    P = np.atleast_2d(np.asarray(points, dtype=float)).reshape(-1, B.shape[1])
    out = _sawtooth(B, P, np.asarray(values, float), np.asarray(corner_values, float))
    return out[0] if np.ndim(beliefs) == 1 else out


def _sawtooth(B: np.ndarray, P: np.ndarray, v: np.ndarray, c: np.ndarray) -> np.ndarray:
    base = B @ c
    if P.shape[0] == 0:
        return base
    d = v - P @ c  # <= 0 for useful points
    useful = d < 0
    if not useful.all():
        P, d = P[useful], d[useful]
        if P.shape[0] == 0:
            return base
    pmask = P > 0
    outside = (B <= 0).astype(np.float64)  # (n, S)
    cnt = outside @ pmask.T.astype(np.float64)  # (n, m): support of point i not inside b_j
    jj, ii = np.nonzero(cnt == 0)
    if jj.size == 0:
        return base
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(pmask[ii], B[jj] / np.where(pmask[ii], P[ii], 1.0), np.inf).min(axis=1)
    cand = ratio * d[ii]
    best = np.zeros(B.shape[0])
    np.minimum.at(best, jj, cand)
    return base + best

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

Layout note: internally each action's transitions are a CSR matrix ``T[a]`` of shape (S, S)
(``T[a][s, s']`` = P(s' | s, a)) and observations a dense ``Z[a, s', o]`` (action first, because
every kernel loops over actions); the public axis rule is unchanged at the door.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from .linsolve import DENSE_FILL, DENSE_FILL_MAX, DENSE_MAX, solve_discounted

__all__ = [
    "BoundVectors",
    "qmdp_bound",
    "fast_informed_bound",
    "blind_lower_bound",
    "sawtooth",
]


# ----------------------------------------------------------------------------------------------
# Compiled arrays shared by every solver in this package (built once per solve).
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class _Kernel:
    """Solver-side arrays of a POMDP (action-first layout, see the module docstring).

    Attributes
    ----------
    T : tuple of csr_matrix (S, S), one per action; ``T[a][s, s']`` = P(s' | s, a).
    TT : tuple of csr_matrix (S, S); ``TT[a] = T[a].T`` (for belief updates ``b @ T[a]``).
    T_stack : csr_matrix (A*S, S); rows ``a*S + s`` = ``T[a][s]`` (for all-action products).
    Z : ndarray (A, S, O); ``Z[a, s', o]`` = P(o | s', a).
    R : ndarray (S, A) expected immediate reward.
    """

    n_states: int
    n_actions: int
    n_observations: int
    gamma: float
    b0: np.ndarray
    T: tuple
    TT: tuple
    T_stack: sp.csr_matrix
    TT_stack: sp.csr_matrix
    Z: np.ndarray
    R: np.ndarray
    cache: dict = field(default_factory=dict)


def _kernel(pomdp, fresh: bool = False) -> _Kernel:
    """Compile the solver arrays of ``pomdp``, cached on the model object (models are
    immutable); ``fresh=True`` compiles anew (and replaces the cache): ``solve`` does, so that
    its clock always includes the compilation."""
    if isinstance(pomdp, _Kernel):
        return pomdp
    if not fresh:
        cached = getattr(pomdp, "_compiled_kernel", None)
        if cached is not None:
            return cached
    k = _compile(pomdp)
    try:
        pomdp._compiled_kernel = k
    except AttributeError:  # a model type that takes no attributes: no cache
        pass
    return k


def _compile(pomdp) -> _Kernel:
    S, A, O = int(pomdp.n_states), int(pomdp.n_actions), int(pomdp.n_observations)
    T = []
    for a in range(A):
        Ta = sp.csr_matrix(pomdp.T(a), dtype=np.float64)
        Ta.sum_duplicates()
        Ta.eliminate_zeros()
        if Ta.shape != (S, S):
            raise ValueError(f"T({a}) has shape {Ta.shape}, expected ({S}, {S})")
        T.append(Ta)
    Z = np.stack([np.asarray(pomdp.Z(a), dtype=np.float64) for a in range(A)])
    if Z.shape != (A, S, O):
        raise ValueError(f"Z(a) must have shape ({S}, {O}); got stacked shape {Z.shape}")
    R = pomdp.R() if callable(pomdp.R) else pomdp.R
    R = np.asarray(R, dtype=np.float64)
    if R.shape != (S, A):
        raise ValueError(f"R must have shape ({S}, {A}), got {R.shape}")
    b0 = np.asarray(pomdp.initial_belief, dtype=np.float64).reshape(S)
    TT = tuple(sp.csr_matrix(t.T) for t in T)
    return _Kernel(
        n_states=S,
        n_actions=A,
        n_observations=O,
        gamma=float(pomdp.gamma),
        b0=b0,
        T=tuple(T),
        TT=TT,
        T_stack=sp.csr_matrix(sp.vstack(T)),
        TT_stack=sp.csr_matrix(sp.vstack(TT)),
        Z=Z,
        R=R,
    )


_PLAN_CHUNK = 1 << 22  # elements of a (plans, O, S) block of successor values gathered at once


def _plan_backup(k: _Kernel, a: int, X: np.ndarray, succ: np.ndarray,
                 keep: np.ndarray | None = None) -> np.ndarray:
    """Values of plans that play ``a``, then continue as plan ``succ[i, o]`` after o.

    ``out[i] = R[:, a] + gamma * T[a] @ sum_o Z[a][:, o] * X[succ[i, o]]`` (n, S), for plan
    values ``X`` (M, S) and successors ``succ`` (n, O); ``keep`` (n, O) bool, optional, drops
    the terms of the observations where it is False. In memory-bounded chunks.
    """
    n, S, O = succ.shape[0], k.n_states, k.n_observations
    out = np.empty((n, S))
    step = max(1, _PLAN_CHUNK // max(1, O * S))
    for lo in range(0, n, step):
        V = X[succ[lo : lo + step]]  # (c, O, S)
        if keep is not None:
            V *= keep[lo : lo + step, :, None]
        W = np.einsum("ios,so->is", V, k.Z[a])
        out[lo : lo + step] = k.R[:, a][None, :] + k.gamma * np.asarray(k.T[a] @ W.T).T
    return out


def _require_discounted(k: _Kernel, what: str) -> None:
    if not k.gamma < 1.0:
        raise ValueError(
            f"{what} is an infinite-horizon method and needs gamma < 1, got gamma={k.gamma}; "
            "for an undiscounted problem use solve(..., horizon=H)"
        )


# ----------------------------------------------------------------------------------------------
# Public results
# ----------------------------------------------------------------------------------------------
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


def _upper_start(k: _Kernel) -> np.ndarray:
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
    k = _kernel(pomdp)
    _require_discounted(k, "qmdp_bound")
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


def _fib_terms(k: _Kernel, alpha: np.ndarray) -> np.ndarray:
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
    k = _kernel(pomdp)
    _require_discounted(k, "fast_informed_bound")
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
    choice = _fib_terms(k, alpha).argmax(axis=3)  # (A, S, O)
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
        G = _fib_terms(k, alpha)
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
    k = _kernel(pomdp)
    _require_discounted(k, "blind_lower_bound")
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


_INV_MAX = 1e300  # cap of 1 / p: a smaller ratio only weakens the sawtooth term (still valid)
_SAW_CHUNK = 1 << 21  # elements of a (beliefs x point nonzeros) block computed at once


class _UpperBound:
    """Mutable sawtooth upper bound used inside the heuristic-search solver.

    Holds the FIB vectors (a convex upper bound), the corner values and a growing point set.
    ``value(B) = min(max_a fib[a] @ b, sawtooth(b))``: the minimum of two valid upper bounds.
    The points are stored sparse (CSR-like buffers: support indices, ``1 / p`` on the support,
    row pointers), so that a sawtooth evaluation costs ``n_beliefs * nnz(points)``, not
    ``n_beliefs * m * S``: ``phi_i(b) = min_{s in supp p_i} b[s] / p_i[s]`` is one gather, one
    product and one ``minimum.reduceat``; a zero of b on the support gives the exact ``phi = 0``.
    """

    def __init__(self, fib: np.ndarray, capacity: int = 1024) -> None:
        self.fib = fib
        self.S = fib.shape[1]
        self.corner = fib.max(axis=0).copy()
        self.idx = np.zeros(capacity * 4, dtype=np.int64)
        self.inv = np.zeros(capacity * 4)
        self.pv = np.zeros(capacity * 4)  # the points' probabilities on their support
        self.ptr = np.zeros(capacity + 1, dtype=np.int64)
        self.probe = np.zeros((capacity, 3), dtype=np.int64)  # first, middle, last support state
        self.work = 0.0  # elements touched by sawtooth evaluations (see _saw)
        self.d = np.zeros(capacity)  # values - corner @ point  (< 0)
        self.v = np.zeros(capacity)
        self.m = 0

    @property
    def nnz(self) -> int:
        """Stored nonzeros of all points."""
        return int(self.ptr[self.m])

    def value(self, B: np.ndarray, nnz_max: int | None = None) -> np.ndarray:
        """Upper bound at beliefs ``B`` (n, S) -> (n,).

        ``nnz_max``: for each belief, use only its newest *candidate* points (those that pass
        the support test of :meth:`_saw`) holding at most this many nonzeros (cheaper; any
        subset of the points gives a valid, if looser, bound); 0: no sawtooth term at all.
        """
        if sp.issparse(B):
            return self._value_sparse(sp.csr_matrix(B), nnz_max)
        fibv = (B @ self.fib.T).max(axis=1)
        base = B @ self.corner
        if self.m > 0 and nnz_max != 0:
            base = base + self._saw(B, nnz_max)
        return np.minimum(fibv, base)

    def _value_sparse(self, B: sp.csr_matrix, nnz_max: int | None) -> np.ndarray:
        """:meth:`value` for CSR beliefs: FIB and corners by nonzeros; the sawtooth term only
        for the beliefs with at least as many nonzeros as the smallest point (a point's
        ``phi`` is 0 unless its support lies inside the belief's), made dense in chunks."""
        fibv = np.asarray(B @ np.ascontiguousarray(self.fib.T)).max(axis=1)
        base = np.asarray(B @ self.corner).ravel()
        if self.m > 0 and nnz_max != 0:
            widths = np.diff(self.ptr[: self.m + 1])
            rows = np.nonzero(np.diff(B.indptr) >= widths.min())[0]
            step = max(1, _SAW_CHUNK // max(1, self.S))
            for lo in range(0, rows.size, step):
                r = rows[lo : lo + step]
                base[r] += self._saw(B[r].toarray(), nnz_max)
        return np.minimum(fibv, base)

    def _phi(self, B: np.ndarray, m0: int = 0) -> np.ndarray:
        """``phi_i(b)`` for every belief of ``B`` (n, S) and point ``i >= m0``: (n, m - m0)."""
        lo, hi = self.ptr[m0], self.ptr[self.m]
        X = B[:, self.idx[lo:hi]]
        X *= self.inv[lo:hi]
        return np.minimum.reduceat(X, self.ptr[m0 : self.m] - lo, axis=1)

    def _saw(self, B: np.ndarray, nnz_max: int | None = None) -> np.ndarray:
        """``min(0, min_i phi_i(b) d_i)`` per belief (n,), over the candidate points.

        ``phi_i(b) > 0`` needs ``b > 0`` on the whole support of point i, so a point is a
        candidate for a block of beliefs only if one of them is positive at the point's three
        probe states (first, middle and last of its support): one (n, m) test, then ``phi`` on
        the candidates alone. ``nnz_max`` keeps the newest candidates up to that many
        nonzeros (at least the candidates among the newest points up to that many). The work
        done (elements touched) is added to ``self.work``.
        """
        n, m = B.shape[0], self.m
        best = np.zeros(n)
        pr = self.probe[:m]
        w = np.diff(self.ptr[: m + 1])
        step = max(1, _SAW_CHUNK // max(1, 3 * m))
        for lo in range(0, n, step):
            Bc = B[lo : lo + step]
            pos = Bc > 0
            C = pos[:, pr[:, 0]] & pos[:, pr[:, 1]] & pos[:, pr[:, 2]]  # (c, m) candidates
            self.work += C.size  # three gathers of booleans: cheap next to the phi gathers
            ids = np.flatnonzero(C.any(axis=0))
            if ids.size == 0:
                continue
            if 10 * np.count_nonzero(C) >= 9 * C.shape[0] * ids.size:
                # (nearly) all beliefs share the candidates: one dense block over their union
                if nnz_max is not None:
                    cum = np.cumsum(w[ids][::-1])
                    ids = ids[ids.size - int(np.searchsorted(cum, nnz_max, side="right")) :]
                if ids.size:
                    best[lo : lo + Bc.shape[0]] = self._saw_points(Bc, ids)
            else:
                best[lo : lo + Bc.shape[0]] = self._saw_pairs(Bc, C, w, nnz_max)
        return best

    def _saw_pairs(self, B: np.ndarray, C: np.ndarray, w: np.ndarray,
                   nnz_max: int | None) -> np.ndarray:
        """:meth:`_saw` over (belief, candidate point) pairs ``C`` (n, m) bool, each belief
        keeping its newest candidates up to ``nnz_max`` nonzeros (point widths ``w``)."""
        n, S = B.shape
        out = np.zeros(n)
        jj, ii = np.nonzero(C)  # row-major: by belief, then oldest point first
        wi = w[ii]
        if nnz_max is not None:
            cum = np.cumsum(wi)
            last = np.flatnonzero(np.r_[jj[1:] != jj[:-1], True])  # last pair of each belief
            row_tot = np.repeat(cum[last], np.diff(np.r_[-1, last]))
            keep = row_tot - cum + wi <= nnz_max  # this and the newer candidates of its belief
            jj, ii, wi = jj[keep], ii[keep], wi[keep]
            if jj.size == 0:
                return out
        seg = np.concatenate([[0], np.cumsum(wi)[:-1]])
        src = np.repeat(self.ptr[ii] - seg, wi) + np.arange(int(wi.sum()))
        X = B.ravel().take(np.repeat(jj * S, wi) + self.idx[src]) * self.inv[src]
        self.work += 3 * X.size
        cand = np.minimum.reduceat(X, seg) * self.d[ii]
        first = np.flatnonzero(np.r_[True, jj[1:] != jj[:-1]])
        out[jj[first]] = np.minimum(np.minimum.reduceat(cand, first), 0.0)
        return out

    def _saw_points(self, B: np.ndarray, ids: np.ndarray) -> np.ndarray:
        """``min(0, min_{i in ids} phi_i(b) d_i)`` per belief of ``B`` (n, S), points ``ids``
        (increasing), in memory-bounded chunks."""
        lo, lens = self.ptr[ids], np.diff(self.ptr[: self.m + 1])[ids]
        seg = np.concatenate([[0], np.cumsum(lens)[:-1]])
        total = int(lens.sum())
        if ids[-1] - ids[0] + 1 == ids.size:  # a run of points: their nonzeros are contiguous
            src = np.arange(lo[0], lo[0] + total)
        else:
            src = np.repeat(lo - seg, lens) + np.arange(total)
        cols, inv, d = self.idx[src], self.inv[src], self.d[ids]
        n = B.shape[0]
        out = np.empty(n)
        step = max(1, _SAW_CHUNK // max(1, total))
        for r in range(0, n, step):
            X = B[r : r + step][:, cols]
            X *= inv
            out[r : r + step] = np.minimum((np.minimum.reduceat(X, seg, axis=1) * d).min(axis=1), 0.0)
        self.work += 2 * n * total
        return out

    def points_dense(self, ids: np.ndarray | None = None) -> np.ndarray:
        """The stored points ``ids`` (default all) as dense rows (k, S)."""
        m = self.m
        ids = np.arange(m) if ids is None else np.asarray(ids)
        out = np.zeros((ids.size, self.S))
        for r, i in enumerate(ids):
            lo, hi = self.ptr[i], self.ptr[i + 1]
            out[r, self.idx[lo:hi]] = self.pv[lo:hi]
        return out

    def _point_corner_values(self) -> np.ndarray:
        m, nz = self.m, self.nnz
        if m == 0:
            return np.zeros(0)
        prod = self.pv[:nz] * self.corner[self.idx[:nz]]
        return np.add.reduceat(prod, self.ptr[:m])

    def add(self, b: np.ndarray, v: float) -> None:
        """Record ``V*(b) <= v`` (the caller guarantees validity)."""
        nzi = np.flatnonzero(b > 0)
        if nzi.size == 1:  # a corner: tighten the corner value instead
            s = int(nzi[0])
            if v < self.corner[s]:
                self.corner[s] = v
                self.d[: self.m] = self.v[: self.m] - self._point_corner_values()
            return
        d = v - b @ self.corner
        if d >= 0:
            return
        if self.m + 1 >= self.d.size:
            self._grow_rows(2 * self.d.size)
        nz = self.nnz
        if nz + nzi.size > self.idx.size:
            self._grow_nnz(max(2 * self.idx.size, nz + nzi.size))
        pv = b[nzi]
        self.idx[nz : nz + nzi.size] = nzi
        self.pv[nz : nz + nzi.size] = pv
        self.inv[nz : nz + nzi.size] = np.minimum(1.0 / np.maximum(pv, 1.0 / _INV_MAX), _INV_MAX)
        self.v[self.m] = v
        self.d[self.m] = d
        self.probe[self.m] = nzi[[0, nzi.size // 2, nzi.size - 1]]
        self.m += 1
        self.ptr[self.m] = nz + nzi.size

    def _grow_rows(self, cap: int) -> None:
        for name in ("d", "v"):
            old = getattr(self, name)
            new = np.zeros(cap)
            new[: old.size] = old
            setattr(self, name, new)
        ptr = np.zeros(cap + 1, dtype=np.int64)
        ptr[: self.ptr.size] = self.ptr
        self.ptr = ptr
        probe = np.zeros((cap, 3), dtype=np.int64)
        probe[: self.probe.shape[0]] = self.probe
        self.probe = probe

    def _grow_nnz(self, cap: int) -> None:
        for name in ("idx", "inv", "pv"):
            old = getattr(self, name)
            new = np.zeros(cap, dtype=old.dtype)
            new[: old.size] = old
            setattr(self, name, new)

    def keep(self, ids: np.ndarray) -> None:
        """Keep only the points ``ids`` (increasing; used by pruning)."""
        ids = np.asarray(ids, dtype=np.int64)
        lo, hi = self.ptr[ids], self.ptr[ids + 1]
        lens = hi - lo
        src = np.repeat(lo - np.concatenate([[0], np.cumsum(lens)[:-1]]), lens) + np.arange(
            int(lens.sum())
        )
        for name in ("idx", "inv", "pv"):
            arr = getattr(self, name)
            arr[: src.size] = arr[src]
        self.ptr[1 : ids.size + 1] = np.cumsum(lens)
        self.v[: ids.size] = self.v[ids]
        self.d[: ids.size] = self.d[ids]
        self.probe[: ids.size] = self.probe[ids]
        self.m = int(ids.size)

    def prune(self) -> None:
        """Drop points that the other points (and the corners/FIB) already bound at least as well.

        A point whose value is >= the bound obtained without it is redundant; tested for all
        points at once against the full set minus itself (a conservative pass: a pair of
        mutually-redundant identical points keeps the earlier one). Dropping points never breaks
        validity (any subset of valid points gives a valid bound), only tightness.
        """
        m = self.m
        if m < 2:
            return
        red = np.zeros(m, dtype=bool)
        d = self.d[:m]
        v = self.v[:m]
        step = max(1, _SAW_CHUNK // max(1, self.nnz, self.S))
        ii = np.arange(m)
        for lo in range(0, m, step):
            jj = np.arange(lo, min(m, lo + step))
            P = self.points_dense(jj)
            ph = self._phi(P)  # (c, m): phi_i(p_j)
            val = (P @ self.corner)[:, None] + ph * d[None, :]
            val[np.arange(jj.size), jj] = np.inf  # not itself
            # only let earlier-or-strictly-better points dominate, so ties keep one copy
            vj = v[jj][:, None]
            strict = (val < vj - 1e-12) | ((val <= vj + 1e-12) & (ii[None, :] < jj[:, None]))
            bound = np.minimum((P @ self.fib.T).max(axis=1), P @ self.corner)
            red[jj] = strict.any(axis=1) | (bound <= v[jj])
        self.keep(np.nonzero(~red)[0])

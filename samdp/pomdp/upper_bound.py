"""The heuristic-search solver's upper bound: FIB vectors, corner values and a growing set of
sawtooth points stored sparse (:class:`SawtoothUpperBound`; the sawtooth itself is
:func:`samdp.pomdp.bounds.sawtooth`)."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

__all__ = ["SawtoothUpperBound"]

_INV_MAX = 1e300  # cap of 1 / p: a smaller ratio only weakens the sawtooth term (still valid)
_SAW_CHUNK = 1 << 21  # elements of a (beliefs x point nonzeros) block computed at once


class SawtoothUpperBound:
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

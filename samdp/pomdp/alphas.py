"""Alpha vectors as conditional plans, and their batched point-based backup.

Every alpha vector created here is a *conditional plan* backed up from vectors already in the set:
``alpha = R[:, a] + gamma * sum_o T[a] @ (Z[a][:, o] * alpha_{succ[o]})``. The archive
(:class:`AlphaArchive`) keeps each vector's action and its successor per observation, so the
vectors are exactly the node values of a finite-state controller (the initial vectors are blind
policies, i.e. self-looping nodes). That gives (i) valid lower bounds (values of real policies)
and (ii) an FSC whose exact value at the initial belief *equals* the reported lower bound (see
:mod:`samdp.pomdp.fsc`).

Backup cost, batched over n beliefs against K vectors: next beliefs for all (action, observation)
pairs come from one sparse product ``T_stack.T @ B.T``; pairs with zero probability are dropped;
the surviving (n_pairs, S) block is multiplied by the (S, K) vector matrix in BLAS chunks, or,
when observations are informative, pair by pair on the states where the observation is possible
(:func:`_successor_scores`, the same scores at a fraction of the cost).
Sparse beliefs on large models go through CSR products instead (:func:`sparse_rows`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .bounds import blind_lower_bound
from .compiled import CompiledPOMDP, plan_backup
from .work import BACKUP_CALLS, CALL_WORK, SPARSE_COST

__all__ = ["AlphaArchive", "Backup", "backup", "init_alphas", "lower_at_b0", "next_beliefs",
           "sparse_rows", "successors_sparse", "argmax_rows", "argmax_max_rows"]

#: Cost of the argmax over one score, in multiply-adds of a BLAS product (a rough figure: it
#: only decides whether successors are scored on the supports of the observations).
ARGMAX_COST = 8.0
SCORE_CHUNK = 1 << 22  # elements of a score block computed at once (32 MB of float64)

#: Sparse beliefs: on models with at least this many states, a batch of beliefs whose nonzeros
#: fill at most ``SPARSE_MAX_FILL`` of it is multiplied in CSR form (support indices + values),
#: so that scoring it against K vectors costs ``nnz * K``, not ``n * S * K``, and backups stay
#: linear in the nonzeros of T and Z (RockSample(7, 8): 12,545 states, beliefs on 256).
SPARSE_MIN_STATES = 1024
SPARSE_MAX_FILL = 0.125


def sparse_rows(B: np.ndarray) -> sp.csr_matrix | None:
    """``B`` (n, S) as CSR when the sparse paths pay (many states, few nonzeros), else None."""
    if B.ndim != 2 or B.shape[1] < SPARSE_MIN_STATES:
        return None
    nz = B != 0
    cnt = nz.sum(axis=1)
    if cnt.sum() > SPARSE_MAX_FILL * B.size:
        return None
    flat = np.flatnonzero(nz)  # row-major: a canonical CSR without scipy's conversion
    indptr = np.zeros(B.shape[0] + 1, dtype=np.int64)
    np.cumsum(cnt, out=indptr[1:])
    return sp.csr_matrix((B.ravel()[flat], flat % B.shape[1], indptr), shape=B.shape)


# ----------------------------------------------------------------------------------------------
# Alpha-vector archive (internal, mutable; solvers return frozen results built from it)
# ----------------------------------------------------------------------------------------------
class AlphaArchive:
    """Growing archive of alpha vectors with their plan structure.

    ``vec[i]`` (S,), ``act[i]``, ``succ[i, o]`` (archive index of the successor node after
    observation o), ``active`` (the vectors used to represent the lower bound). Archive entries are
    never deleted (an FSC may need them); pruning only deactivates.

    ``work`` counts the work done with (and around) this archive, in multiply-adds plus a fixed
    amount per vectorised call: the solvers schedule their steps by it instead of the clock (see
    ``WORK_PER_SECOND``).
    """

    def __init__(self, S: int, O: int, capacity: int = 256) -> None:
        self.S, self.O = S, O
        self.vec = np.zeros((capacity, S))
        self.act = np.zeros(capacity, dtype=np.int64)
        self.succ = np.zeros((capacity, O), dtype=np.int64)
        self.n = 0
        self.active = np.zeros(0, dtype=np.int64)
        self._mat = None  # cached active matrix
        self._matT = None  # its transpose, C-contiguous (the right operand of CSR products)
        self.work = 0.0

    def add(self, vec: np.ndarray, act: np.ndarray, succ: np.ndarray) -> np.ndarray:
        """Append vectors (k, S) with actions (k,) and successors (k, O); returns their ids."""
        k = vec.shape[0]
        if self.n + k > self.vec.shape[0]:
            cap = max(2 * self.vec.shape[0], self.n + k)
            for name in ("vec", "act", "succ"):
                old = getattr(self, name)
                new = np.zeros((cap,) + old.shape[1:], dtype=old.dtype)
                new[: self.n] = old[: self.n]
                setattr(self, name, new)
        ids = np.arange(self.n, self.n + k)
        self.vec[ids] = vec
        self.act[ids] = act
        self.succ[ids] = succ
        self.n += k
        return ids

    def set_active(self, ids: np.ndarray) -> None:
        self.active = np.asarray(ids, dtype=np.int64)
        self._mat = self._matT = None

    def activate(self, ids: np.ndarray) -> None:
        self.set_active(np.concatenate([self.active, np.asarray(ids, dtype=np.int64)]))

    @property
    def matrix(self) -> np.ndarray:
        """Active vectors (K, S) (a cached copy)."""
        if self._mat is None:
            self._mat = self.vec[self.active]
        return self._mat

    @property
    def matrix_t(self) -> np.ndarray:
        """Active vectors transposed (S, K), C-contiguous (a cached copy)."""
        if self._matT is None:
            self._matT = np.ascontiguousarray(self.matrix.T)
        return self._matT

    def scores(self, B: np.ndarray | sp.csr_matrix) -> np.ndarray:
        """``B @ matrix.T`` (n, K) for beliefs B (n, S), its work counted; sparse beliefs on
        large models (or a CSR ``B``) go through CSR (cost ``nnz(B) * K``)."""
        Bs = B if sp.issparse(B) else sparse_rows(B)
        if Bs is None:
            self.work += B.shape[0] * self.matrix.size + CALL_WORK
            return B @ self.matrix.T
        self.work += SPARSE_COST * Bs.nnz * self.active.size + 2 * CALL_WORK
        return np.asarray(Bs @ self.matrix_t)

    def values(self, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Lower bound at beliefs B (n, S): (values (n,), archive id of the maximising vector)."""
        sc = self.scores(B)
        j = sc.argmax(axis=1)
        return sc[np.arange(B.shape[0]), j], self.active[j]

    def prune_at(self, B: np.ndarray) -> None:
        """Keep only active vectors that are the maximiser at some belief of ``B`` (n, S)."""
        if self.active.size <= 1 or B.shape[0] == 0:
            return
        best = np.zeros(self.active.size, dtype=bool)
        step = max(1, SCORE_CHUNK // max(1, self.active.size))
        for lo in range(0, B.shape[0], step):
            best[self.scores(B[lo : lo + step]).argmax(axis=1)] = True
        self.set_active(self.active[best])


def init_alphas(k: CompiledPOMDP) -> AlphaArchive:
    """Archive holding the blind-policy vectors, each a self-looping plan."""
    blind = blind_lower_bound(k).vectors
    al = AlphaArchive(k.n_states, k.n_observations)
    ids = np.arange(k.n_actions)
    al.add(blind, ids, np.repeat(ids[:, None], k.n_observations, axis=1))
    al.set_active(ids)
    return al


# ----------------------------------------------------------------------------------------------
# Batched backup
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Backup:
    """Result of backing up n beliefs: new vectors, plan structure and values at the beliefs."""

    vec: np.ndarray  # (n, S)
    act: np.ndarray  # (n,)
    succ: np.ndarray  # (n, O) archive ids
    value: np.ndarray  # (n,) = vec[i] @ B[i]
    q: np.ndarray  # (n, A) lower-bound Q values at the beliefs


def next_beliefs(k: CompiledPOMDP, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unnormalised successor beliefs for every (belief, action, observation).

    Returns ``BT`` (A, S, n) with ``BT[a, s', i] = sum_s B[i, s] T[a][s, s']`` and
    ``p`` (n, A, O) = P(o | B[i], a).
    """
    n = B.shape[0]
    BT = np.asarray(k.TT_stack @ B.T).reshape(k.n_actions, k.n_states, n)
    p = np.matmul(BT.transpose(0, 2, 1), k.Z).transpose(1, 0, 2)  # (n, A, O), BLAS
    return BT, p


def successors_sparse(k: CompiledPOMDP, Bs: sp.csr_matrix, p_min: float = 1e-15):
    """Normalised successor beliefs of CSR beliefs ``Bs`` (n, S) for every (action, observation)
    with ``P(o | b, a) > p_min``, as CSR rows: ``(nb (r, S) CSR, ii, aa, oo, pr)`` (belief,
    action and observation of each row and its probability). Cost by the nonzeros of
    ``Bs @ T[a]``, never ``n * S``."""
    n = Bs.shape[0]
    parts, ii, aa, oo, pr = [], [], [], [], []
    for a in range(k.n_actions):
        BTa = sp.csr_matrix(Bs @ k.T[a])
        p = np.asarray(BTa @ k.Z[a])  # (n, O)
        row = np.repeat(np.arange(n), np.diff(BTa.indptr))
        zi = k.Z[a][BTa.indices]
        for o in range(k.n_observations):
            keep = np.nonzero(p[:, o] > p_min)[0]
            if keep.size == 0:
                continue
            with np.errstate(divide="ignore", invalid="ignore"):
                data = BTa.data * zi[:, o] / p[row, o]
            R = sp.csr_matrix((np.where(p[row, o] > p_min, data, 0.0), BTa.indices, BTa.indptr),
                              shape=BTa.shape)[keep]
            parts.append(R)
            ii.append(keep)
            aa.append(np.full(keep.size, a))
            oo.append(np.full(keep.size, o))
            pr.append(p[keep, o])
    if not parts:
        e = np.zeros(0, dtype=np.int64)
        return sp.csr_matrix((0, k.n_states)), e, e, e, np.zeros(0)
    nb = sp.csr_matrix(sp.vstack(parts, format="csr"))
    nb.eliminate_zeros()
    return nb, np.concatenate(ii), np.concatenate(aa), np.concatenate(oo), np.concatenate(pr)


def backup(k: CompiledPOMDP, al: AlphaArchive, B: np.ndarray) -> Backup:
    """Point-based Bellman backup of beliefs ``B`` (n, S) against the active vectors.

    Sparse beliefs on large models take :func:`_backup_sparse` (same result, cost by nonzeros).
    """
    Bs = sparse_rows(B)
    if Bs is not None:
        return _backup_sparse(k, al, B, Bs)
    A, S, O = k.n_actions, k.n_states, k.n_observations
    n = B.shape[0]
    G = al.matrix  # (K, S)
    K = G.shape[0]
    BT, p = next_beliefs(k, B)
    kidx = np.zeros((n, A, O), dtype=np.int64)  # local ids into active
    score = np.zeros((n, A, O))
    ii, aa, oo = np.nonzero(p > 0)
    if ii.size:
        j, s = _successor_scores(k, BT, G, ii, aa, oo)
        kidx[ii, aa, oo] = j
        score[ii, aa, oo] = s
    # counted work: the two score products against K vectors, next beliefs, new vectors
    al.work += (n * A + ii.size) * K * S + n * A * S * O + n * O * S + BACKUP_CALLS * CALL_WORK
    return _backup_finish(k, al, B, kidx, score, (BT, p))


def _successor_scores(k: CompiledPOMDP, BT: np.ndarray, G: np.ndarray, ii: np.ndarray,
                      aa: np.ndarray, oo: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Best vector of G (K, S) at each unnormalised successor ``BT[a, :, i] * Z[a][:, o]`` for
    the (belief, action, observation) triples ``(ii, aa, oo)``, and its score.

    One product of all the successors (r, S) against G costs ``r * S * K``. When observations
    are informative, ``Z[a][:, o]`` is zero on most states (``iff``: 4 possible observations of
    22 per state), so the successors of one (action, observation) are scored on that support
    only, one product per pair: ``sum_pairs n_pair * |supp Z[a][:, o]| * K``. That way is taken
    when it costs at most half the single product, the gathers of G's columns, the argmax
    over the scores (``ARGMAX_COST`` per score, either way) and the per-call overhead of each
    product (``4 CALL_WORK``) included: a one-belief backup or a model with few states keeps
    the single product. The same scores in exact arithmetic (only exact zeros are left out;
    rounding may differ in the last bits, and so may the winner of a tie); the counted work
    stays the single product's, to which the solvers' schedules were fitted.
    """
    K, S, O = G.shape[0], k.n_states, k.n_observations
    whole = float(ii.size) * (S + ARGMAX_COST) * K
    if whole < 8 * CALL_WORK:  # below one pair's overhead twice: the single product
        return argmax_max_rows(BT[aa, :, ii] * k.Z[aa, :, oo], G)
    supp = k.cache.get("z_support")
    if supp is None:
        nz = k.Z > 0.0  # (A, S, O)
        supp = k.cache["z_support"] = (nz.sum(axis=1), [[np.flatnonzero(nz[a, :, o])
                                                         for o in range(O)]
                                                        for a in range(nz.shape[0])])
    size, where = supp
    key = aa * O + oo
    pairs = np.unique(key)
    split = (float(size[aa, oo].sum() + size.ravel()[pairs].sum() + ii.size * ARGMAX_COST) * K
             + 4 * CALL_WORK * pairs.size)
    if split > 0.5 * whole:
        return argmax_max_rows(BT[aa, :, ii] * k.Z[aa, :, oo], G)
    order = np.argsort(key, kind="stable")
    j = np.empty(ii.size, dtype=np.int64)
    m = np.empty(ii.size)
    for grp in np.split(order, np.flatnonzero(np.diff(key[order])) + 1):
        a, o = int(aa[grp[0]]), int(oo[grp[0]])
        sup = where[a][o]
        X = BT[a][sup][:, ii[grp]].T * k.Z[a][sup, o]  # (n_pair, |supp|)
        j[grp], m[grp] = argmax_max_rows(X, G[:, sup])
    return j, m


def _backup_sparse(k: CompiledPOMDP, al: AlphaArchive, B: np.ndarray, Bs: sp.csr_matrix) -> Backup:
    """:func:`backup` with the beliefs and their successors in CSR form.

    For each action a, ``Bs @ T[a]`` (CSR, nonzeros <= nnz(B) * max row of T); for each
    observation o its rows scaled by ``Z[a][:, o]`` on their support; each block is scored against
    the vectors by one CSR product. Cost ``A * (O + 1) * nnz(successors) * K``, independent of S
    (the new vectors themselves are dense: ``n * (O * S + nnz(T[a]))``).
    """
    A, S, O = k.n_actions, k.n_states, k.n_observations
    n = B.shape[0]
    GT = al.matrix_t  # (S, K)
    K = GT.shape[1]
    ar = np.arange(n)
    kidx = np.zeros((n, A, O), dtype=np.int64)
    score = np.zeros((n, A, O))
    nnz = 0
    for a in range(A):
        BTa = sp.csr_matrix(Bs @ k.T[a])  # (n, S) unnormalised b @ T[a]
        nnz += BTa.nnz
        p = np.asarray(BTa @ k.Z[a])  # (n, O)
        kidx[:, a, :] = np.asarray(BTa @ GT).argmax(axis=1)[:, None]  # default successor
        zi = k.Z[a][BTa.indices]  # (nnz, O)
        for o in range(O):
            pos = p[:, o] > 0
            if not pos.any():
                continue
            Ro = sp.csr_matrix((BTa.data * zi[:, o], BTa.indices, BTa.indptr), shape=(n, S))
            sc = np.asarray(Ro @ GT)  # (n, K)
            j = sc.argmax(axis=1)
            kidx[pos, a, o] = j[pos]
            score[pos, a, o] = sc[ar, j][pos]
    al.work += (SPARSE_COST * (O + 1) * nnz * K + n * O * S
                + (3 + 3 * O) * A * CALL_WORK + BACKUP_CALLS * CALL_WORK)
    return _backup_finish(k, al, B, kidx, score)


def _backup_finish(k: CompiledPOMDP, al: AlphaArchive, B: np.ndarray, kidx: np.ndarray,
                   score: np.ndarray, fill: tuple[np.ndarray, np.ndarray] | None = None) -> Backup:
    """The new vectors of a backup from the successor choices ``kidx`` (n, A, O) (local ids into
    the active vectors) and their scores ``score`` (n, A, O) at the unnormalised successors.

    ``fill = (BT, p)`` (:func:`next_beliefs`): the successors of zero-probability observations
    are still to be chosen, as the best vector at ``b @ T[a]`` (ignoring o); only the chosen
    action's are needed, so they are found after it (n rows scored, not n * A).
    """
    n, S = B.shape
    G = al.matrix
    q = B @ k.R + k.gamma * score.sum(axis=2)  # (n, A)
    a_star = q.argmax(axis=1)
    ar = np.arange(n)
    kk = kidx[ar, a_star]  # (n, O) local ids
    if fill is not None:
        BT, p = fill
        miss = ~(p[ar, a_star] > 0)  # (n, O)
        rows = np.nonzero(miss.any(axis=1))[0]
        if rows.size:
            d = argmax_rows(BT[a_star[rows], :, rows], G)
            kk[rows] = np.where(miss[rows], d[:, None], kk[rows])
    vec = np.empty((n, S))
    for a in np.unique(a_star):
        sel = np.nonzero(a_star == a)[0]
        vec[sel] = plan_backup(k, int(a), G, kk[sel])
    return Backup(vec, a_star, al.active[kk], np.einsum("is,is->i", vec, B), q)


def argmax_rows(X: np.ndarray, G: np.ndarray) -> np.ndarray:
    return argmax_max_rows(X, G)[0]


def argmax_max_rows(X: np.ndarray, G: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each row x of X (r, S): (argmax_k G[k] @ x, max_k G[k] @ x), in memory-bounded chunks."""
    r, K = X.shape[0], G.shape[0]
    step = max(1, SCORE_CHUNK // max(1, K))
    if r <= step:
        sc = X @ G.T
        j = sc.argmax(axis=1)
        return j, sc[np.arange(r), j]
    j = np.empty(r, dtype=np.int64)
    m = np.empty(r)
    for lo in range(0, r, step):
        sc = X[lo : lo + step] @ G.T
        jj = sc.argmax(axis=1)
        j[lo : lo + step] = jj
        m[lo : lo + step] = sc[np.arange(sc.shape[0]), jj]
    return j, m


def lower_at_b0(k: CompiledPOMDP, al: AlphaArchive) -> float:
    return float(al.scores(k.b0[None]).max())

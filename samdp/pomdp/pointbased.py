"""Point-based value iteration: vectorised alpha-vector backups, PBVI and Perseus.

Every alpha vector created here is a *conditional plan* backed up from vectors already in the set:
``alpha = R[:, a] + gamma * sum_o T[a] @ (Z[a][:, o] * alpha_{succ[o]})``. The archive keeps each
vector's action and its successor per observation, so the vectors are exactly the node values of a
finite-state controller (the initial vectors are blind policies, i.e. self-looping nodes). That
gives (i) valid lower bounds (values of real policies) and (ii) an FSC whose exact value at the
initial belief *equals* the reported lower bound (see :mod:`samdp.pomdp.fsc`).

Backup cost, batched over n beliefs against K vectors: next beliefs for all (action, observation)
pairs come from one sparse product ``T_stack.T @ B.T``; pairs with zero probability are dropped;
the surviving (n_pairs, S) block is multiplied by the (S, K) vector matrix in BLAS chunks.

References
----------
- J. Pineau, G. Gordon, S. Thrun, "Point-based value iteration: an anytime algorithm for POMDPs",
  IJCAI 2003 (PBVI, belief expansion by one-step forward simulation).
- M. Spaan, N. Vlassis, "Perseus: randomized point-based value iteration for POMDPs", JAIR 24
  (2005) (randomised backup stages over a fixed belief set).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .bounds import _Kernel, _kernel, _plan_backup, blind_lower_bound

__all__ = ["collect_beliefs"]

_CHUNK = 1 << 22  # elements of a score block computed at once (32 MB of float64)
_PG_MAX = 40_000  # largest nodes * states for an exact policy-graph evaluation step

# Scheduling is by *counted work*, never by the clock, so that a solve stopped by its gap or
# iteration cap gives bit-identical results however loaded the machine is (only the overall
# ``time_limit`` stop reads the clock). Work is counted in multiply-adds of the dense products
# that dominate the cost (belief x vector scores, K*S per belief; sawtooth evaluations; the
# nonzeros of the policy-graph system), plus a fixed amount per vectorised call for numpy's
# per-call overhead, which dominates on small models; see ``_Alphas.work``. The constants were
# fitted to CPU times (``time.process_time``, one BLAS thread, a 2-core machine busy with other
# jobs) on the shared benchmark files (tiger.95, 4x3.95, hallway, tiger-grid), so that counted
# work is roughly proportional to CPU time across step kinds (within a factor of about 2).
#: Work units per CPU second (one BLAS thread, fitted as above). It only converts the time-like
#: defaults below into work: results do not depend on how fast the machine really is.
WORK_PER_SECOND = 5.0e9
#: Work of one vectorised call (numpy overhead, about 20 us).
_CALL = 1.0e5
#: Work per nonzero of an exact policy-graph evaluation's (N*S, N*S) system (LU or Krylov
#: solve: about 1.1e-7 s per nonzero), and the fixed work of one policy-graph step (~0.5 ms).
_PG_EVAL_COST = 550.0
_PG_STEP_CALLS = 25
#: Work of one batched backup call beyond its products (~0.1 ms of numpy calls).
_BACKUP_CALLS = 5
#: At most this share of the counted work goes to policy-graph steps (after the free amount);
#: the earlier clock-based rule gave them 0.25 of the elapsed time.
_PG_SHARE = 0.25
#: Until this much work is done, every affordable policy-graph step runs (about one second).
PG_FREE_WORK = 1.0 * WORK_PER_SECOND


#: Sparse beliefs: on models with at least this many states, a batch of beliefs whose nonzeros
#: fill at most ``_SPARSE_MAX_FILL`` of it is multiplied in CSR form (support indices + values),
#: so that scoring it against K vectors costs ``nnz * K``, not ``n * S * K``, and backups stay
#: linear in the nonzeros of T and Z (RockSample(7, 8): 12,545 states, beliefs on 256).
_SPARSE_MIN_STATES = 1024
_SPARSE_MAX_FILL = 0.125
#: Work of one multiply-add of a sparse (CSR) product, in units of a dense (BLAS) one.
_SPARSE_COST = 4.0


def _sparse_rows(B: np.ndarray) -> sp.csr_matrix | None:
    """``B`` (n, S) as CSR when the sparse paths pay (many states, few nonzeros), else None."""
    if B.ndim != 2 or B.shape[1] < _SPARSE_MIN_STATES:
        return None
    nz = B != 0
    cnt = nz.sum(axis=1)
    if cnt.sum() > _SPARSE_MAX_FILL * B.size:
        return None
    flat = np.flatnonzero(nz)  # row-major: a canonical CSR without scipy's conversion
    indptr = np.zeros(B.shape[0] + 1, dtype=np.int64)
    np.cumsum(cnt, out=indptr[1:])
    return sp.csr_matrix((B.ravel()[flat], flat % B.shape[1], indptr), shape=B.shape)


# ----------------------------------------------------------------------------------------------
# Alpha-vector archive (internal, mutable; solvers return frozen results built from it)
# ----------------------------------------------------------------------------------------------
class _Alphas:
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
        Bs = B if sp.issparse(B) else _sparse_rows(B)
        if Bs is None:
            self.work += B.shape[0] * self.matrix.size + _CALL
            return B @ self.matrix.T
        self.work += _SPARSE_COST * Bs.nnz * self.active.size + 2 * _CALL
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
        step = max(1, _CHUNK // max(1, self.active.size))
        for lo in range(0, B.shape[0], step):
            best[self.scores(B[lo : lo + step]).argmax(axis=1)] = True
        self.set_active(self.active[best])


def _init_alphas(k: _Kernel) -> _Alphas:
    """Archive holding the blind-policy vectors, each a self-looping plan."""
    blind = blind_lower_bound(k).vectors
    al = _Alphas(k.n_states, k.n_observations)
    ids = np.arange(k.n_actions)
    al.add(blind, ids, np.repeat(ids[:, None], k.n_observations, axis=1))
    al.set_active(ids)
    return al


# ----------------------------------------------------------------------------------------------
# Batched backup
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Backup:
    """Result of backing up n beliefs: new vectors, plan structure and values at the beliefs."""

    vec: np.ndarray  # (n, S)
    act: np.ndarray  # (n,)
    succ: np.ndarray  # (n, O) archive ids
    value: np.ndarray  # (n,) = vec[i] @ B[i]
    q: np.ndarray  # (n, A) lower-bound Q values at the beliefs


def _next_beliefs(k: _Kernel, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unnormalised successor beliefs for every (belief, action, observation).

    Returns ``BT`` (A, S, n) with ``BT[a, s', i] = sum_s B[i, s] T[a][s, s']`` and
    ``p`` (n, A, O) = P(o | B[i], a).
    """
    n = B.shape[0]
    BT = np.asarray(k.TT_stack @ B.T).reshape(k.n_actions, k.n_states, n)
    p = np.matmul(BT.transpose(0, 2, 1), k.Z).transpose(1, 0, 2)  # (n, A, O), BLAS
    return BT, p


def _successors_sparse(k: _Kernel, Bs: sp.csr_matrix, p_min: float = 1e-15):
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


def _backup(k: _Kernel, al: _Alphas, B: np.ndarray) -> _Backup:
    """Point-based Bellman backup of beliefs ``B`` (n, S) against the active vectors.

    Sparse beliefs on large models take :func:`_backup_sparse` (same result, cost by nonzeros).
    """
    Bs = _sparse_rows(B)
    if Bs is not None:
        return _backup_sparse(k, al, B, Bs)
    A, S, O = k.n_actions, k.n_states, k.n_observations
    n = B.shape[0]
    G = al.matrix  # (K, S)
    K = G.shape[0]
    BT, p = _next_beliefs(k, B)
    # default successor for zero-probability observations: best vector at b @ T[a] (ignoring o)
    marg = BT.transpose(2, 0, 1).reshape(n * A, S)  # (n*A, S)
    best_marg = _argmax_rows(marg, G).reshape(n, A)
    kidx = np.repeat(best_marg[:, :, None], O, axis=2)  # (n, A, O) local ids into active
    score = np.zeros((n, A, O))
    ii, aa, oo = np.nonzero(p > 0)
    if ii.size:
        rows = BT[aa, :, ii] * k.Z[aa, :, oo]  # (r, S)
        j, s = _argmax_max_rows(rows, G)
        kidx[ii, aa, oo] = j
        score[ii, aa, oo] = s
    # counted work: the two score products against K vectors, next beliefs, new vectors
    al.work += (n * A + ii.size) * K * S + n * A * S * O + n * O * S + _BACKUP_CALLS * _CALL
    return _backup_finish(k, al, B, kidx, score)


def _backup_sparse(k: _Kernel, al: _Alphas, B: np.ndarray, Bs: sp.csr_matrix) -> _Backup:
    """:func:`_backup` with the beliefs and their successors in CSR form.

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
    al.work += (_SPARSE_COST * (O + 1) * nnz * K + n * O * S
                + (3 + 3 * O) * A * _CALL + _BACKUP_CALLS * _CALL)
    return _backup_finish(k, al, B, kidx, score)


def _backup_finish(k: _Kernel, al: _Alphas, B: np.ndarray, kidx: np.ndarray,
                   score: np.ndarray) -> _Backup:
    """The new vectors of a backup from the successor choices ``kidx`` (n, A, O) (local ids into
    the active vectors) and their scores ``score`` (n, A, O) at the unnormalised successors."""
    n, S = B.shape
    G = al.matrix
    q = B @ k.R + k.gamma * score.sum(axis=2)  # (n, A)
    a_star = q.argmax(axis=1)
    ar = np.arange(n)
    kk = kidx[ar, a_star]  # (n, O) local ids
    vec = np.empty((n, S))
    for a in np.unique(a_star):
        sel = np.nonzero(a_star == a)[0]
        vec[sel] = _plan_backup(k, int(a), G, kk[sel])
    return _Backup(vec, a_star, al.active[kk], np.einsum("is,is->i", vec, B), q)


def _argmax_rows(X: np.ndarray, G: np.ndarray) -> np.ndarray:
    return _argmax_max_rows(X, G)[0]


def _argmax_max_rows(X: np.ndarray, G: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each row x of X (r, S): (argmax_k G[k] @ x, max_k G[k] @ x), in memory-bounded chunks."""
    r, K = X.shape[0], G.shape[0]
    step = max(1, _CHUNK // max(1, K))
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


# ----------------------------------------------------------------------------------------------
# Belief sets
# ----------------------------------------------------------------------------------------------
def _step_beliefs(
    k: _Kernel, B: np.ndarray, actions: np.ndarray, rng: np.random.Generator
) -> np.ndarray:
    """One simulated step from each belief (rows of B) with the given actions; sampled o."""
    n = B.shape[0]
    BT, p = _next_beliefs(k, B)
    ar = np.arange(n)
    pa = p[ar, actions]  # (n, O)
    tot = pa.sum(axis=1, keepdims=True)
    pa = pa / np.where(tot > 0, tot, 1.0)
    u = rng.random((n, 1))
    o = np.minimum((pa.cumsum(axis=1) < u).sum(axis=1), k.n_observations - 1)
    nb = BT[actions, :, ar] * k.Z[actions, :, o]
    z = nb.sum(axis=1, keepdims=True)
    return nb / np.where(z > 0, z, 1.0)


def collect_beliefs(
    pomdp, n: int, seed: int = 0, reset_prob: float = 0.05, policy: np.ndarray | None = None
) -> np.ndarray:
    """Beliefs reached by random walks from the initial belief (Perseus's belief-set collection).

    Walks restart at ``initial_belief`` with probability ``reset_prob`` per step. Actions are
    uniform, or drawn from ``policy`` (A,) weights.

    Returns
    -------
    ndarray (n, S), deduplicated to 1e-9 (so possibly fewer rows), the initial belief first.
    """
    k = _kernel(pomdp)
    rng = np.random.default_rng(seed)
    width = 32
    cur = np.repeat(k.b0[None], width, axis=0)
    out = [k.b0[None]]
    total = 1
    while total < n:
        acts = (
            rng.integers(k.n_actions, size=width)
            if policy is None
            else rng.choice(k.n_actions, size=width, p=policy)
        )
        cur = _step_beliefs(k, cur, acts, rng)
        reset = rng.random(width) < reset_prob
        cur[reset] = k.b0
        out.append(cur.copy())
        total += width
    B = np.concatenate(out)[:n]
    _, keep = np.unique(np.round(B, 9), axis=0, return_index=True)
    keep.sort()
    return B[keep]


# ----------------------------------------------------------------------------------------------
# Solver loops (internal; public entry is samdp.pomdp.solvers.solve)
# ----------------------------------------------------------------------------------------------
class _Clock:
    """The overall time limit. Only ``out`` (the stop) may change what a solver computes; every
    other decision is scheduled by counted work (``_Alphas.work``), so results do not depend on
    machine load unless the time limit stops the solve."""

    def __init__(self, timer, time_limit: float) -> None:
        self.timer = timer
        self.t0 = timer()
        self.limit = time_limit

    @property
    def elapsed(self) -> float:
        return self.timer() - self.t0

    @property
    def out(self) -> bool:
        return self.elapsed >= self.limit


def _lower_at_b0(k: _Kernel, al: _Alphas) -> float:
    return float(al.scores(k.b0[None]).max())


def _perseus_stage(
    k: _Kernel, al: _Alphas, B: np.ndarray, V: np.ndarray, rng, batch: int
) -> np.ndarray:
    """One Perseus stage: back up random not-yet-improved beliefs until every belief of B has
    a value >= its value at the stage start. Batched: ``batch`` beliefs per backup call; a new
    vector is kept only if it improves its own belief (Spaan & Vlassis 2005, Alg. 1).

    Returns the new values at B (n,).
    """
    n = B.shape[0]
    todo = np.ones(n, dtype=bool)
    cur = V.copy()
    new_ids = []
    while todo.any():
        cand = np.nonzero(todo)[0]
        pick = rng.choice(cand, size=min(batch, cand.size), replace=False)
        bk = _backup(k, al, B[pick])
        good = bk.value >= V[pick] - 1e-12
        # if a backup does not improve, keep the old best vector for that belief (Perseus)
        if good.any():
            ids = al.add(bk.vec[good], bk.act[good], bk.succ[good])
            new_ids.append(ids)
            # values of the new vectors at all beliefs
            sc = B @ bk.vec[good].T
            al.work += sc.size * k.n_states + _CALL
            cur = np.maximum(cur, sc.max(axis=1))
        todo &= cur < V - 1e-12
        todo[pick] = False
    if new_ids:
        ids = np.concatenate(new_ids)
        # old vectors still maximal somewhere on B survive the stage (Perseus keeps them for
        # beliefs it did not improve); then prune to the maximisers on B
        al.activate(ids)
        al.prune_at(B)
    return cur


def _run_pointbased(
    k: _Kernel,
    method: str,
    clock: _Clock,
    target_gap: float,
    upper: float,
    progress,
    max_iter: int,
    n_beliefs: int,
    batch: int,
    seed: int,
):
    """Shared loop of PBVI and Perseus. Returns (alphas, history, converged, message, beliefs)."""
    rng = np.random.default_rng(seed)
    al = _init_alphas(k)
    hist = [(clock.elapsed, _lower_at_b0(k, al), upper)]
    if method == "perseus":
        B = collect_beliefs(k, n_beliefs, seed=seed)
    else:
        B = k.b0[None].copy()
    V, _ = al.values(B)
    msg = "iteration limit reached"
    converged = False
    pg_work = 0.0
    for it in range(max_iter):
        if method == "perseus":
            V = _perseus_stage(k, al, B, V, rng, batch)
        else:
            bk = _backup(k, al, B)
            ids = al.add(bk.vec, bk.act, bk.succ)
            al.activate(ids)
            al.prune_at(B)
            V, _ = al.values(B)
            if (it + 1) % 3 == 0 and B.shape[0] < n_beliefs:
                B = _pbvi_expand(k, B, rng, n_beliefs, al)
        if _pg_due(k, al, pg_work):
            w0 = al.work
            _policy_graph_step(k, al, B)
            pg_work += al.work - w0
            if method == "perseus":
                V = np.maximum(V, al.values(B)[0])
        lb = _lower_at_b0(k, al)
        hist.append((clock.elapsed, lb, upper))
        if progress is not None:
            progress(hist[-1])
        if upper - lb <= target_gap:
            converged, msg = True, f"gap {upper - lb:.3g} <= target_gap"
            break
        if clock.out:
            msg = "time limit reached"
            break
    return al, hist, converged, msg, B


def _pg_due(k: _Kernel, al: _Alphas, pg_work: float, share: float = _PG_SHARE,
            max_size: int = _PG_MAX) -> bool:
    """Whether a policy-graph step runs now: it is affordable (``nodes * states <= max_size``)
    and either little work has been done so far (``PG_FREE_WORK``) or the steps so far took at
    most ``share`` of all counted work. Depends on counted work only, never on the clock."""
    if al.active.size * k.n_states > max_size:
        return False
    return al.work < PG_FREE_WORK or pg_work <= share * al.work


def _pbvi_expand(k: _Kernel, B: np.ndarray, rng, n_max: int, al: _Alphas) -> np.ndarray:
    """PBVI's stochastic simulation with explorative action (Pineau et al. 2003, sec. 4):
    for each belief, simulate every action once and keep the successor farthest (L1) from B."""
    n = B.shape[0]
    cands = []
    for a in range(k.n_actions):
        cands.append(_step_beliefs(k, B, np.full(n, a), rng))
    C = np.stack(cands, axis=1)  # (n, A, S)
    # L1 distance of each candidate to the nearest belief in B
    d = np.abs(C[:, :, None, :] - B[None, None, :, :]).sum(axis=3).min(axis=2) if n < 400 else (
        _l1_min(C.reshape(-1, k.n_states), B).reshape(n, k.n_actions)
    )
    # simulation and L1 distances
    al.work += n * k.n_actions * (n + k.n_states) * k.n_states + k.n_actions * _CALL
    pick = d.argmax(axis=1)
    newB = C[np.arange(n), pick]
    keep = d[np.arange(n), pick] > 1e-9
    out = np.concatenate([B, newB[keep]])
    _, idx = np.unique(np.round(out, 9), axis=0, return_index=True)
    idx.sort()
    return out[idx][:n_max]


def _l1_min(C: np.ndarray, B: np.ndarray) -> np.ndarray:
    out = np.empty(C.shape[0])
    step = max(1, _CHUNK // (B.size + 1))
    for lo in range(0, C.shape[0], step):
        out[lo : lo + step] = np.abs(C[lo : lo + step, None, :] - B[None]).sum(2).min(1)
    return out




# ----------------------------------------------------------------------------------------------
# Point-based policy iteration step (Ji, Parr, Li, Liao, Carin, "Point-based policy iteration",
# AAAI 2007): turn the current vectors into a policy graph by witness beliefs, evaluate it exactly,
# and add its node values as new vectors. The nodes' successors are nodes of the same graph, so
# the archive stays an exact plan graph (each new vector IS the value of a controller node).
# ----------------------------------------------------------------------------------------------
def _policy_graph_step(k: _Kernel, al: _Alphas, B: np.ndarray) -> int:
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
    al.work += sc.size * k.n_states + _PG_STEP_CALLS * _CALL
    wit = B[(sc - sc.max(axis=1, keepdims=True)).argmax(axis=0)]  # (K, S) witness beliefs
    tr = np.zeros((K, O), dtype=np.int64)
    for a in np.unique(acts):
        sel = np.nonzero(acts == a)[0]
        bt = np.asarray(k.TT[a] @ wit[sel].T).T  # (n_a, S)
        default = (bt @ V.T).argmax(axis=1)
        nb = (bt[:, :, None] * k.Z[a][None]).transpose(0, 2, 1).reshape(-1, k.n_states)
        best = _argmax_rows(nb, V).reshape(sel.size, O)
        p = nb.sum(axis=1).reshape(sel.size, O)
        tr[sel] = np.where(p > 0, best, default[:, None])
    W = FiniteStateController(acts, tr, 0).evaluate(k)
    cur = sc.max(axis=1)
    better = (B @ W.T > cur[:, None] + 1e-12).any(axis=0)
    # counted work: witness successors (K*O beliefs scored against K vectors), the scores of the
    # new values on B, and the exact evaluation, by the nonzeros of its system (K * nnz(T_a) * O)
    nnz = np.array([k.T[a].nnz for a in range(k.n_actions)])
    al.work += (K * (O + 1) * K + sc.size) * k.n_states + _PG_EVAL_COST * O * nnz[acts].sum()
    base = al.n
    al.add(W, acts, base + tr)
    ids = base + np.nonzero(better)[0]
    if ids.size:
        al.activate(ids)
    return int(ids.size)


# ----------------------------------------------------------------------------------------------
# Finite horizon (gamma <= 1 allowed)
# ----------------------------------------------------------------------------------------------
_TREE_MAX = 20_000  # largest number of distinct beliefs per level for the exact tree backup


def _unique_rows(X: np.ndarray) -> np.ndarray:
    _, idx = np.unique(np.round(X, 12), axis=0, return_index=True)
    return X[np.sort(idx)]


def _children_all(k: _Kernel, B: np.ndarray) -> np.ndarray:
    """All successor beliefs with positive probability of the beliefs B (n, S)."""
    BT, p = _next_beliefs(k, B)
    ii, aa, oo = np.nonzero(p > 0)
    rows = BT[aa, :, ii] * k.Z[aa, :, oo]
    return rows / p[ii, aa, oo][:, None]


def _finite_horizon(k: _Kernel, H: int, n_beliefs: int, seed: int):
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
            cur = _step_beliefs(k, cur, rng.integers(k.n_actions, size=cur.shape[0]), rng)
            levels.append(_unique_rows(cur))
    al = _Alphas(S, O)
    al.add(np.zeros((1, S)), np.zeros(1, dtype=np.int64), np.zeros((1, O), dtype=np.int64))
    al.set_active(np.arange(1))
    for t in range(H - 1, -1, -1):
        bk = _backup(k, al, levels[t])
        stage = _Alphas(S, O)
        stage.set_active(stage.add(bk.vec, bk.act, np.zeros((bk.vec.shape[0], O), np.int64)))
        al = stage
    lower = float((al.matrix @ k.b0).max())
    if exact:
        upper = lower
    else:
        # finite-horizon FIB: alpha^0 = 0, alpha^t = FIB sweep of alpha^{t-1}
        from .bounds import _fib_terms

        alpha = np.zeros((k.n_actions, S))
        for _ in range(H):
            alpha = k.R.T + k.gamma * _fib_terms(k, alpha).max(axis=3).sum(axis=2)
        upper = float((alpha @ k.b0).max())
    return al.matrix.copy(), al.act[al.active].copy(), lower, upper, exact, np.concatenate(levels)


# ----------------------------------------------------------------------------------------------
# Bounds that hold in floating point
# ----------------------------------------------------------------------------------------------
_U = np.finfo(np.float64).eps / 2  # unit round-off


def rounding_allowance(k: _Kernel) -> float:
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


def _plan_residual(k: _Kernel, al: _Alphas, start: int) -> float:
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
        back = _plan_backup(k, int(a), al.vec, al.succ[sel])
        res = max(res, float(np.abs(back - al.vec[sel]).max()))
    al.work += ids.size * k.n_observations * k.n_states * 2 + _CALL
    return res


def certified_bounds(k: _Kernel, al: _Alphas, upper: float) -> tuple[float, float]:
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

"""Heuristic search value iteration (HSVI2-style) with a sawtooth upper bound.

Lower bound: alpha vectors (conditional plans, see :mod:`samdp.pomdp.alphas`), started from
the blind policies. Upper bound: the minimum of the fast informed bound and a sawtooth
interpolation over the beliefs visited, corner values from the FIB. Trials go down from the
initial belief, choosing the action with the best upper Q value and the observation with the
largest weighted excess gap ``P(o | b, a) * (U - L - eps * gamma^-(t+1))``, then back up both
bounds along the path in reverse (Smith & Simmons, UAI 2004 / 2005).

Departures from the papers, each for speed in numpy:

- ``eps`` of a trial adapts to the current gap at b0 (``eps = zeta * (U - L)``, floored at the
  target gap), so early trials stay shallow (as SARSOP's target-level idea, Kurniawati et al.,
  RSS 2008, keeps its sampling near the current gap).
- After each trial, the beliefs of the trial are backed up again *as one batch* (one matrix
  product), and every ``sweep_every`` trials all stored beliefs are backed up as batches in
  reverse order of discovery: cheap in numpy, and it propagates value faster than single-belief
  backups alone.
- A trial's successor beliefs get the sawtooth lazily (best upper Q value first) and with
  each belief's newest candidate points only (at most ``trial_saw_nnz`` nonzeros; still a
  valid bound), the points are stored sparse, and the
  corners' upper-bound backups of a sweep are capped (round robin over the corners on large
  models): the cost of a trial step stays bounded when beliefs are dense or S is large.
- Alpha vectors are pruned to those that are maximal at some stored belief (SARSOP-like pruning
  by the sampled belief set); sawtooth points that other points dominate are dropped.
- Trial depth: HSVI's own bound from the discount and the reward range
  (:func:`trial_depth`), not a fixed cap. At a discount near 1 a trial often goes round a cycle
  of beliefs many times (deterministic dynamics, informative observations); bounds change only
  on the way up, so the children of a belief met again are computed once per trial, and on the
  way up each new vector at a belief replaces the one added there earlier in the same trial
  (the way up is then value iteration round the cycle, with one vector per belief); rounds
  that no longer change the bounds are skipped (``HSVI.cycle_tol``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import scipy.sparse as sp

from .alphas import (
    AlphaArchive,
    Backup,
    backup,
    init_alphas,
    lower_at_b0,
    next_beliefs,
    sparse_rows,
    successors_sparse,
)
from .beliefs import collect_beliefs
from .bounds import fast_informed_bound
from .compiled import CompiledPOMDP
from .policy_graph import policy_graph_step, reachable_graph_step
from .solver_api import SolveContext, SolveResult
from .upper_bound import SawtoothUpperBound
from .work import CALL_WORK, SPARSE_COST, WORK_PER_SECOND, Clock, policy_graph_due

__all__ = ["HSVI", "HSVIOptions", "run_hsvi", "trial_depth"]


@dataclass(frozen=True)
class HSVI:
    """The heuristic-search solver and its settings: ``solve(problem, HSVI(...))``.

    One set of defaults for every problem. They were chosen on 13 public Cassandra benchmark
    files (1d, 4x3.95, 4x4.95, cheese.95, hallway, hallway2, mini-hall2, network, shuttle.95,
    tiger-grid, tiger.95, mit, iff: 2 to 204 states, discount 0.75 to 0.999) and checked on
    problems outside that set, the generators of :mod:`samdp.pomdp.generators` (Tag, 870
    states; RockSample(5, 7) and (7, 8), 3,201 and 12,545 states; noisy mazes at discount 0.99
    and 0.999); ``bench/pomdp_solvers.py`` runs both sets. The generated problems are outside
    the set the defaults were chosen on. The speed paths that depend on size (dense linear
    solves up to ``samdp.pomdp.linsolve.DENSE_MAX`` unknowns; sparse beliefs on models with at
    least 1,024 states, see ``samdp.pomdp.alphas``) change what a step costs, not what it
    computes.

    Attributes
    ----------
    max_iter : int
        At most this many trials.
    zeta : float
        Trial precision relative to the current gap at b0: ``eps = max(target_gap, zeta * gap)``.
    max_depth : int or None
        Cap on trial depth (steps from b0). None (default): HSVI's own depth bound, from the
        problem's discount and reward range (:func:`trial_depth`): a trial stops at depth t once
        the gap at its belief is at most ``eps * gamma^-t``, and no gap exceeds
        ``(R_max - R_min) / (1 - gamma)``, so no trial needs more than
        ``log((R_max - R_min) / ((1 - gamma) eps)) / log(1 / gamma)`` steps; capped so that a
        trial's successor beliefs stay within ``trial_memory`` bytes. The bound grows like
        ``1 / (1 - gamma)``: a fixed cap cuts trials short at discounts near 1 (why it replaced
        one: bench/RESULTS.md, "POMDP solvers at long discounts").
    sweep_every : int
        Every this many trials, back up all stored beliefs in batches (0: never).
    batch : int
        Beliefs per batched backup in the sweeps.
    prune_growth : float
        Prune alpha vectors / sawtooth points when their number grows by this factor.
    policy_graph_max : int
        Largest ``nodes * states`` for which the policy graph of the vectors is evaluated exactly
        (point-based policy iteration step) after a trial. Above it, the nodes of that graph
        reachable from b0's best vector are evaluated instead, when they fit. Either evaluation
        runs at a cost bounded before it starts (``samdp.pomdp.linsolve.BoundedSolver``).
    policy_graph_share : float
        At most this fraction of the counted work (multiply-adds, see
        ``samdp.pomdp.work.WORK_PER_SECOND``) is spent in those evaluations, once about a
        second's worth of work is done (before it, every affordable one runs). Counted work, not
        the clock, so that the schedule does not depend on machine load.
    burst_beliefs, burst_rounds : int
        Before the trials: up to ``burst_rounds`` rounds of point-based policy iteration (one
        batched backup of all beliefs, then one exact policy-graph evaluation) on
        ``burst_beliefs`` random-walk beliefs; stops early when b0's lower bound stalls for
        three rounds (values move about one belief-tree level per round), or once its counted
        work exceeds ``burst_share`` of the time limit's nominal work (``time_limit *
        WORK_PER_SECOND``). Cheap, and on small problems it finds the optimal controller before
        the first trial ends.
    burst_successors : int
        Cap on the successor beliefs of one burst round (beliefs x actions x observations): the
        burst gets ``min(burst_beliefs, burst_successors // (A * O))`` beliefs (at least one),
        so that a round's cost stays bounded on problems with many actions and observations
        (with the defaults, 300 beliefs up to ``A * O = 120``).
    trial_saw_nnz : int
        Nonzeros of the newest sawtooth points used to bound a trial's successor beliefs and
        the corners' backups, counted per belief over its candidate points only (points whose
        support may lie inside the belief's: on sparse beliefs few are, and the cap rarely
        binds); all points are used at b0 and at the belief being backed up.
        Any subset of the points is a valid bound; with dense beliefs (noisy sensors) the full
        sawtooth made a trial step cost ``A * O * nnz(points)`` and starved the lower bound
        (measured on ``mit``: bench/RESULTS.md, "POMDP solvers: long horizons").
    trial_memory : int
        Bytes of successor beliefs a trial may hold (``depth * A * O * S * 8`` dense), the
        depth cap when ``max_depth`` is None.
    cycle_tol : float
        On the way up a trial that went round a cycle of beliefs, once as many consecutive
        backups as the trial has distinct beliefs changed neither bound at their belief by more
        than ``cycle_tol * eps`` since that belief's previous backup, the remaining rounds are
        skipped: the way up goes on from the current belief's first visit (skipped backups
        leave valid bounds).
    burst_share : float
        Work budget of that burst, as a fraction of ``time_limit * WORK_PER_SECOND`` (about the
        fraction of the time limit on a quiet machine; a result depends on ``time_limit`` only
        through this budget and the time-limit stop).
    """

    name: ClassVar[str] = "hsvi"

    max_iter: int = 1_000_000
    zeta: float = 0.5
    max_depth: int | None = None
    sweep_every: int = 4
    batch: int = 256
    prune_growth: float = 1.5
    policy_graph_max: int = 40_000
    policy_graph_share: float = 0.25
    burst_beliefs: int = 300
    burst_successors: int = 36_000
    burst_rounds: int = 8
    burst_share: float = 0.1
    trial_saw_nnz: int = 4096
    trial_memory: int = 1 << 28
    cycle_tol: float = 0.01

    def solve(self, model: CompiledPOMDP, ctx: SolveContext) -> SolveResult:
        """Run HSVI on ``model`` under ``ctx``'s time limit and target gap."""
        al, hist, status, msg, B, _ = run_hsvi(model, ctx.clock, ctx.target_gap, ctx.report,
                                               self.max_iter, self)
        return SolveResult.from_archive(model, al, hist, method=self.name, status=status,
                                        message=msg, beliefs=B, clock=ctx.clock, solver=self)


#: The former name of :class:`HSVI`'s settings (``solve(p, "hsvi", options=HSVIOptions(...))``).
HSVIOptions = HSVI


def trial_depth(k: CompiledPOMDP, eps: float, opts: HSVI) -> int:
    """Depth cap of a trial at precision ``eps`` (reward units): ``opts.max_depth``, or when
    None the smaller of HSVI's depth bound ``ceil(log(W / eps) / log(1 / gamma))``, ``W =
    (R_max - R_min) / (1 - gamma)`` the widest possible gap, and ``trial_memory / (8 A O S)``
    (at least 1)."""
    if opts.max_depth is not None:
        return int(opts.max_depth)
    A, O, S = k.n_actions, k.n_observations, k.n_states
    mem = max(1, int(opts.trial_memory // (8 * A * O * S)))
    width = float(k.R.max() - k.R.min()) / (1.0 - k.gamma)
    if not (width > eps and k.gamma > 0.0):
        return 1
    return int(max(1, min(mem, np.ceil(np.log(width / eps) / -np.log(k.gamma)))))


class _Children:
    """Everything about the successors of one belief b: next beliefs, bounds, Q values."""

    __slots__ = ("p", "aa", "oo", "nb", "U", "L", "qU", "qL", "rb", "sharp", "by_action")

    def of_action(self, a: int) -> np.ndarray:
        """Indices of the children that follow action ``a`` (computed once)."""
        sel = self.by_action.get(a)
        if sel is None:
            sel = self.by_action[a] = np.nonzero(self.aa == a)[0]
        return sel


class _HSVI:
    def __init__(self, k: CompiledPOMDP, opts: HSVI, clock: Clock | None = None) -> None:
        self.k = k
        self.o = opts
        self.clock = clock
        fib = fast_informed_bound(k, tol=1e-6 * max(1.0, float(np.abs(k.R).max())))
        self.ub = SawtoothUpperBound(fib.vectors)
        self.al: AlphaArchive = init_alphas(k)
        self.Bstore = [k.b0.copy()]
        self.Bkeys = {np.round(k.b0, 10).tobytes()}
        self.n_prune_alpha = self.al.active.size
        self.n_prune_ub = 1
        self.corner_next = 0

    # ------------------------------------------------------------------ bounds
    def ub_value(self, B: np.ndarray, cheap: bool = False, saw: bool = True) -> np.ndarray:
        """Upper bound at B (n, S), its work counted (FIB vectors, corners, sawtooth points).

        ``cheap``: per belief, only its newest candidate sawtooth points (those whose support
        can lie inside the belief's), at most ``trial_saw_nnz`` nonzeros (used for the many
        successor beliefs of a trial and of the corner backups; still a valid bound).
        ``saw=False``: FIB and corners only (no sawtooth term; a looser valid bound).
        """
        nnz_max = 0 if not saw else (self.o.trial_saw_nnz if cheap else None)
        if sp.issparse(B):  # FIB and corners by nonzeros; sawtooth only for wide supports
            self.al.work += SPARSE_COST * B.nnz * (self.ub.fib.shape[0] + 1) + 4 * CALL_WORK
        else:
            self.al.work += B.shape[0] * (self.ub.fib.shape[0] + 1) * self.k.n_states + CALL_WORK
        w0 = self.ub.work
        out = self.ub.value(B, nnz_max)
        self.al.work += self.ub.work - w0 + (3 * CALL_WORK if nnz_max != 0 and self.ub.m else 0)
        return out

    def lb_value(self, B: np.ndarray) -> np.ndarray:
        """Lower bound at B (n, S), its work counted (sparse beliefs through CSR)."""
        return self.al.scores(B).max(axis=1)

    def bounds_at(self, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.ub_value(B), self.lb_value(B)

    def children(self, b: np.ndarray) -> _Children:
        k = self.k
        A, S = k.n_actions, k.n_states
        bt = np.asarray(k.TT_stack @ b).reshape(A, S)
        p = np.matmul(bt[:, None, :], k.Z)[:, 0, :]
        aa, oo = np.nonzero(p > 1e-15)
        pr = p[aa, oo]
        nb = bt[aa] * k.Z[aa, :, oo] / pr[:, None]
        c = _Children()
        c.p, c.aa, c.oo, c.nb = pr, aa, oo, nb
        c.by_action = {}
        self.al.work += A * S * (k.n_observations + 1) + 2 * CALL_WORK  # successor beliefs
        c.U = self.ub_value(nb, saw=False)
        c.sharp = np.zeros(A, dtype=bool)
        c.L = self.lb_value(nb)
        c.rb = b @ k.R
        c.qU = c.rb + k.gamma * np.bincount(aa, weights=pr * c.U, minlength=A)
        c.qL = c.rb + k.gamma * np.bincount(aa, weights=pr * c.L, minlength=A)
        self.sharpen(c)
        return c

    def sharpen(self, c: _Children) -> int:
        """The action with the best upper Q value, with the sawtooth evaluated lazily.

        Children start with the FIB / corner bound only (one product); the sawtooth (the costly
        part) is added action by action, best upper Q value first, until the best action has it:
        the others' Q values are upper bounds on their sharpened ones, so the chosen action and
        ``max(qU)`` are those of the fully sharpened children (A times less sawtooth work when
        one action stands out)."""
        while True:
            a = int(c.qU.argmax())
            if c.sharp[a]:
                return a
            sel = c.of_action(a)
            c.sharp[a] = True
            if sel.size:
                c.U[sel] = np.minimum(c.U[sel], self.ub_value(c.nb[sel], cheap=True))
                c.qU[a] = c.rb[a] + self.k.gamma * float(c.p[sel] @ c.U[sel])

    # ------------------------------------------------------------------ updates
    def update(self, b: np.ndarray, c: _Children | None = None,
               replaces: int = -1) -> tuple[float, float, int]:
        """Back up both bounds at b (one belief); returns the new (upper, lower) at b and the
        archive id of the vector added (-1: none). ``replaces``: a vector added at b earlier
        in the same trial, deactivated when a better one is added (a trial round a cycle of
        beliefs backs each of them up many times; the last vector stands for the others, and
        any subset of the vectors is a valid lower bound)."""
        if c is None:
            c = self.children(b)
        u_new = float(c.qU[self.sharpen(c)])
        u_old = float(self.ub_value(b[None])[0])
        if u_new < u_old - 1e-12:
            self.ub.add(b, u_new)
        bk = backup(self.k, self.al, b[None])
        l_old = float(self.lb_value(b[None])[0])
        new_id = -1
        if bk.value[0] > l_old + 1e-12:
            ids = self.add_backup(bk)
            new_id = int(ids[0])
            if replaces >= 0:
                act = self.al.active
                self.al.set_active(act[act != replaces])
        return min(u_new, u_old), max(l_old, float(bk.value[0])), new_id

    def add_backup(self, bk: Backup, B: np.ndarray | None = None) -> np.ndarray:
        """Add backed-up vectors that improve their belief's lower bound; returns their ids."""
        if B is not None:
            cur = self.lb_value(B)
            good = bk.value > cur + 1e-12
        else:
            good = np.ones(bk.value.size, dtype=bool)
        if not good.any():
            return np.zeros(0, dtype=np.int64)
        ids = self.al.add(bk.vec[good], bk.act[good], bk.succ[good])
        self.al.activate(ids)
        return ids

    def batch_update(self, B: np.ndarray) -> None:
        """Back up the lower bound at all beliefs of B (n, S) at once, and the upper bound too."""
        if B.shape[0] == 0:
            return
        for lo in range(0, B.shape[0], self.o.batch):
            Bb = B[lo : lo + self.o.batch]
            self.add_backup(backup(self.k, self.al, Bb), Bb)

    def maybe_prune(self) -> None:
        al = self.al
        if al.active.size > self.o.prune_growth * self.n_prune_alpha + 8:
            B = np.asarray(self.Bstore)
            al.prune_at(B)
            self.n_prune_alpha = al.active.size
        if self.ub.m > self.o.prune_growth * self.n_prune_ub + 16:
            al.work += self.ub.m * (2 * self.ub.nnz + self.k.n_states) + 4 * CALL_WORK  # dominance tests
            self.ub.prune()
            self.n_prune_ub = max(1, self.ub.m)

    # ------------------------------------------------------------------ search
    def trial(self, eps: float) -> int:
        """One trial from b0; returns its depth.

        Going down, each node's children are evaluated once; going up, the bounds at the child
        that was descended into are the values just backed up there (exact for the upper bound,
        since that child's new point sits at that very belief), the others are reused: stale
        children bounds are still valid bounds, so every backup stays valid.
        """
        k = self.k
        b = k.b0
        path: list[tuple[np.ndarray, _Children, int]] = []
        gi = 1.0  # gamma^-t
        U0, L0 = self.bounds_at(b[None])
        gap = float(U0[0] - L0[0])
        # Bounds change only on the way up, so a belief met again on the way down (a trial
        # that goes round a cycle of beliefs) has the same children: computed once per trial.
        memo: dict[bytes, _Children] = {}
        # ... and found again by the step that led to it (parent, child index), without
        # rounding the belief again: round a cycle, every step after the first round
        via: dict[tuple[int, int], _Children] = {}
        link = None
        for _ in range(trial_depth(k, eps, self.o)):
            if gap <= eps * gi or (self.clock is not None and self.clock.out):
                break
            c = via.get(link)
            if c is None:
                key = np.round(b, 10).tobytes()
                c = memo.get(key)
                if c is None:
                    c = memo[key] = self.children(b)
                via[link] = c
            a = self.sharpen(c)
            sel = c.of_action(a)
            if sel.size == 0:
                break
            exc = c.p[sel] * (c.U[sel] - c.L[sel] - eps * gi / k.gamma)
            j = sel[int(exc.argmax())]
            path.append((b, c, j))
            link = (id(c), int(j))
            b = c.nb[j]
            gap = float(c.U[j] - c.L[j])
            gi /= k.gamma
        memo_ids = {id(c) for c in memo.values()}
        first: dict[int, int] = {}  # id(children) -> first index on the path
        for i in range(len(path) - 1, -1, -1):
            first[id(path[i][1])] = i
        u_child = l_child = None
        added: dict[int, int] = {}  # id(children) -> vector added there in this trial
        last: dict[int, tuple[float, float]] = {}  # id(children) -> its latest (upper, lower)
        tol = self.o.cycle_tol * eps
        quiet = 0
        i = len(path) - 1
        while i >= 0:
            bb, c, j = path[i]
            if u_child is not None:
                c.U[j] = min(c.U[j], u_child)
                c.L[j] = max(c.L[j], l_child)
                c.qU = c.rb + k.gamma * np.bincount(c.aa, weights=c.p * c.U, minlength=k.n_actions)
            u_child, l_child, new_id = self.update(bb, c, added.get(id(c), -1))
            if new_id >= 0:
                added[id(c)] = new_id
            prev = last.get(id(c))
            last[id(c)] = (u_child, l_child)
            if prev is not None and abs(prev[0] - u_child) <= tol and abs(prev[1] - l_child) <= tol:
                quiet += 1
            else:
                quiet = 0
            # a whole round of the cycle changed no bound by more than tol: the rounds left
            # on the way up would change little; go on from this belief's first visit
            i = first[id(c)] - 1 if quiet >= len(memo) else i - 1
        if path:
            uniq = []  # the trial's distinct beliefs, deepest first
            for bb, c, _ in reversed(path):
                if id(c) in memo_ids:
                    uniq.append(bb)
                    memo_ids.discard(id(c))
            for bb in uniq[::-1]:
                key = np.round(bb, 10).tobytes()
                if key not in self.Bkeys:
                    self.Bkeys.add(key)
                    self.Bstore.append(bb)
            self.batch_update(np.asarray(uniq))
        return len(path)

    def sweep(self) -> None:
        """Batched lower-bound backups of all stored beliefs, newest (deepest) first; batched
        upper-bound backups of the corners (their values enter every sawtooth evaluation) and,
        when cheap, of the stored beliefs."""
        B = np.asarray(self.Bstore)[::-1]
        self.batch_update(B)
        k = self.k
        self.corner_upper()
        cost = B.shape[0] * k.n_actions * k.n_observations * (self.ub.nnz + k.n_states)
        if cost <= 2e5:
            self.batch_upper(B)

    def corner_upper(self) -> None:
        """Upper-bound backups of the corners e_s: all of them when ``S * A * O <= 2^15``, else
        the next ``2^12 / (A * O)`` corners in turn (so a sweep's cost stays bounded)."""
        k = self.k
        S, per = k.n_states, k.n_actions * k.n_observations
        n = S if S * per <= 1 << 15 else max(1, (1 << 12) // per)
        ids = (self.corner_next + np.arange(min(n, S))) % S
        self.corner_next = int((ids[-1] + 1) % S)
        E = np.zeros((ids.size, S))
        E[np.arange(ids.size), ids] = 1.0
        self.batch_upper(E)

    def batch_upper(self, B: np.ndarray) -> None:
        """Upper-bound backups at the beliefs B (n, S), in chunks; improved values are added.

        Sparse beliefs on large models (e.g. the corners) get their successors in CSR form
        (:func:`samdp.pomdp.alphas.successors_sparse`)."""
        k = self.k
        step = max(1, 4096 // (k.n_actions * k.n_observations))
        for lo in range(0, B.shape[0], step):
            Bb = B[lo : lo + step]
            Bs = sparse_rows(Bb)
            if Bs is None:
                BT, p = next_beliefs(k, Bb)
                ii, aa, oo = np.nonzero(p > 1e-15)
                pr = p[ii, aa, oo]
                nb = BT[aa, :, ii] * k.Z[aa, :, oo] / pr[:, None]
            else:
                nb, ii, aa, oo, pr = successors_sparse(k, Bs)
                self.al.work += SPARSE_COST * 2 * nb.nnz * k.n_observations + 8 * CALL_WORK
            U = self.ub_value(nb, cheap=True)
            q = Bb @ k.R
            np.add.at(q, (ii, aa), k.gamma * pr * U)
            new = q.max(axis=1)
            old = self.ub_value(Bb)
            for j in np.nonzero(new < old - 1e-12)[0]:
                self.ub.add(Bb[j], float(new[j]))


def run_hsvi(k: CompiledPOMDP, clock: Clock, target_gap: float, progress, max_iter: int,
             opts: HSVI):
    """The HSVI loop: the burst, then trials until the gap, ``max_iter``, the time limit or a
    trial with nothing to refine. ``progress(row)`` after each round. Returns ``(alphas,
    history, status, message, beliefs, solver state)``."""
    h = _HSVI(k, opts, clock)
    U, L = h.bounds_at(k.b0[None])
    hist = [(clock.elapsed, float(L[0]), float(U[0]))]
    status, msg = "max_iter", "iteration limit reached"
    pg_work = 0.0
    per = k.n_actions * k.n_observations
    n_burst = min(opts.burst_beliefs, max(1, opts.burst_successors // per))
    if opts.burst_rounds > 0 and opts.burst_beliefs > 0:
        Bb = collect_beliefs(k, n_burst, seed=0)
        stalls = 0
        burst_budget = opts.burst_share * clock.limit * WORK_PER_SECOND
        for _ in range(opts.burst_rounds):
            if h.al.work > burst_budget or clock.out:
                break
            h.batch_update(Bb)
            if h.al.active.size * k.n_states <= opts.policy_graph_max:
                policy_graph_step(k, h.al, Bb)
            lo = lower_at_b0(k, h.al)
            stalls = stalls + 1 if lo <= hist[-1][1] + 1e-9 * (1.0 + abs(lo)) else 0
            hist.append((clock.elapsed, max(lo, hist[-1][1]), hist[-1][2]))
            if progress is not None:
                progress(hist[-1])
            if stalls >= 3 or hist[-1][2] - hist[-1][1] <= target_gap:
                break
        h.al.prune_at(np.concatenate([np.asarray(h.Bstore), Bb]))
    for it in range(max_iter):
        gap = hist[-1][2] - hist[-1][1]
        if gap <= target_gap:
            status, msg = "converged", f"gap {gap:.3g} <= target_gap"
            break
        if clock.out:
            status, msg = "time_limit", "time limit reached"
            break
        eps = max(target_gap, opts.zeta * gap)
        depth = h.trial(eps)
        if opts.sweep_every and (it + 1) % opts.sweep_every == 0:
            h.sweep()
        if policy_graph_due(k, h.al, pg_work, opts.policy_graph_share, opts.policy_graph_max):
            w0 = h.al.work
            policy_graph_step(k, h.al, np.asarray(h.Bstore))
            pg_work += h.al.work - w0
        elif policy_graph_due(k, h.al, pg_work, opts.policy_graph_share, np.inf):
            w0 = h.al.work  # too large as a whole: the part reachable from b0
            reachable_graph_step(k, h.al, np.asarray(h.Bstore), opts.policy_graph_max)
            pg_work += h.al.work - w0
        h.maybe_prune()
        U, L = h.bounds_at(k.b0[None])
        # bounds are monotone: keep the best seen (each is valid)
        lo = max(hist[-1][1], float(L[0]))
        up = min(hist[-1][2], float(U[0]))
        hist.append((clock.elapsed, lo, up))
        if progress is not None:
            progress(hist[-1])
        if depth == 0 and gap > target_gap and eps <= target_gap:
            status, msg = "stalled", "trial found nothing to refine"
            break
    return h.al, hist, status, msg, np.asarray(h.Bstore), h


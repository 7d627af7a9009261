"""Point-based value iteration: the PBVI and Perseus loops.

Both back up beliefs against an alpha-vector archive of conditional plans
(:mod:`samdp.pomdp.alphas`), so the lower bound is the value of a controller; PBVI grows its
belief set by one-step simulation, Perseus backs up a fixed random-walk set in random order.

References
----------
- J. Pineau, G. Gordon, S. Thrun, "Point-based value iteration: an anytime algorithm for POMDPs",
  IJCAI 2003 (PBVI, belief expansion by one-step forward simulation).
- M. Spaan, N. Vlassis, "Perseus: randomized point-based value iteration for POMDPs", JAIR 24
  (2005) (randomised backup stages over a fixed belief set).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from .alphas import SCORE_CHUNK, AlphaArchive, backup, init_alphas, lower_at_b0
from .beliefs import collect_beliefs, step_beliefs
from .bounds import fast_informed_bound
from .compiled import CompiledPOMDP
from .policy_graph import policy_graph_step
from .solver_api import SolveContext, SolveResult
from .work import CALL_WORK, Clock, policy_graph_due

__all__ = ["N_BELIEFS", "PBVI", "Perseus", "run_pointbased"]

#: Default size of a belief set (PBVI's cap, Perseus's random walks, finite-horizon sampling).
N_BELIEFS = 2000


def _fib_upper(k: CompiledPOMDP) -> float:
    """The fast informed bound at b0: the (fixed) upper bound of PBVI and Perseus."""
    fib = fast_informed_bound(k, tol=1e-6 * max(1.0, float(np.abs(k.R).max())))
    return float(fib.value(k.b0))


@dataclass(frozen=True)
class PBVI:
    """Point-based value iteration (Pineau et al. 2003): ``solve(problem, PBVI(...))``.

    Backups of the whole belief set, which grows by PBVI's explorative one-step simulation every
    third sweep; upper bound: the fast informed bound (fixed).

    Attributes
    ----------
    max_iter : int
        At most this many backup sweeps.
    n_beliefs : int
        Cap on the belief set's size.
    seed : int
        Seed of the belief expansion's simulation.
    """

    name: ClassVar[str] = "pbvi"

    max_iter: int = 1_000_000
    n_beliefs: int = N_BELIEFS
    seed: int = 0

    def solve(self, model: CompiledPOMDP, ctx: SolveContext) -> SolveResult:
        """Run PBVI on ``model`` under ``ctx``'s time limit and target gap."""
        return _solve(self, model, ctx, batch=0)


@dataclass(frozen=True)
class Perseus:
    """Perseus (Spaan & Vlassis 2005): ``solve(problem, Perseus(...))``.

    Randomised backup stages over a fixed random-walk belief set; upper bound: the fast
    informed bound (fixed).

    Attributes
    ----------
    max_iter : int
        At most this many stages.
    n_beliefs : int
        Beliefs collected by random walks from b0.
    batch : int
        Beliefs per batched backup.
    seed : int
        Seed of the random walks and of the stages' order.
    """

    name: ClassVar[str] = "perseus"

    max_iter: int = 1_000_000
    n_beliefs: int = N_BELIEFS
    batch: int = 64
    seed: int = 0

    def solve(self, model: CompiledPOMDP, ctx: SolveContext) -> SolveResult:
        """Run Perseus on ``model`` under ``ctx``'s time limit and target gap."""
        return _solve(self, model, ctx, batch=self.batch)


def _solve(solver: PBVI | Perseus, k: CompiledPOMDP, ctx: SolveContext, batch: int) -> SolveResult:
    al, hist, status, msg, B = run_pointbased(
        k, solver.name, ctx.clock, ctx.target_gap, _fib_upper(k), ctx.report, solver.max_iter,
        solver.n_beliefs, batch, solver.seed
    )
    return SolveResult.from_archive(k, al, hist, method=solver.name, status=status, message=msg,
                                    beliefs=B, clock=ctx.clock, solver=solver)


def _perseus_stage(
    k: CompiledPOMDP, al: AlphaArchive, B: np.ndarray, V: np.ndarray, rng, batch: int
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
        bk = backup(k, al, B[pick])
        good = bk.value >= V[pick] - 1e-12
        # if a backup does not improve, keep the old best vector for that belief (Perseus)
        if good.any():
            ids = al.add(bk.vec[good], bk.act[good], bk.succ[good])
            new_ids.append(ids)
            # values of the new vectors at all beliefs
            sc = B @ bk.vec[good].T
            al.work += sc.size * k.n_states + CALL_WORK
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


def run_pointbased(
    k: CompiledPOMDP,
    method: str,
    clock: Clock,
    target_gap: float,
    upper: float,
    progress,
    max_iter: int,
    n_beliefs: int,
    batch: int,
    seed: int,
):
    """Shared loop of PBVI and Perseus. Returns (alphas, history, status, message, beliefs)."""
    rng = np.random.default_rng(seed)
    al = init_alphas(k)
    hist = [(clock.elapsed, lower_at_b0(k, al), upper)]
    if method == "perseus":
        B = collect_beliefs(k, n_beliefs, seed=seed)
    else:
        B = k.b0[None].copy()
    V, _ = al.values(B)
    status, msg = "max_iter", "iteration limit reached"
    pg_work = 0.0
    for it in range(max_iter):
        if method == "perseus":
            V = _perseus_stage(k, al, B, V, rng, batch)
        else:
            bk = backup(k, al, B)
            ids = al.add(bk.vec, bk.act, bk.succ)
            al.activate(ids)
            al.prune_at(B)
            V, _ = al.values(B)
            if (it + 1) % 3 == 0 and B.shape[0] < n_beliefs:
                B = _pbvi_expand(k, B, rng, n_beliefs, al)
        if policy_graph_due(k, al, pg_work):
            w0 = al.work
            policy_graph_step(k, al, B)
            pg_work += al.work - w0
            if method == "perseus":
                V = np.maximum(V, al.values(B)[0])
        lb = lower_at_b0(k, al)
        hist.append((clock.elapsed, lb, upper))
        if progress is not None:
            progress(hist[-1])
        if upper - lb <= target_gap:
            status, msg = "converged", f"gap {upper - lb:.3g} <= target_gap"
            break
        if clock.out:
            status, msg = "time_limit", "time limit reached"
            break
    return al, hist, status, msg, B


def _pbvi_expand(k: CompiledPOMDP, B: np.ndarray, rng, n_max: int, al: AlphaArchive) -> np.ndarray:
    """PBVI's stochastic simulation with explorative action (Pineau et al. 2003, sec. 4):
    for each belief, simulate every action once and keep the successor farthest (L1) from B."""
    n = B.shape[0]
    cands = []
    for a in range(k.n_actions):
        cands.append(step_beliefs(k, B, np.full(n, a), rng))
    C = np.stack(cands, axis=1)  # (n, A, S)
    # L1 distance of each candidate to the nearest belief in B
    d = np.abs(C[:, :, None, :] - B[None, None, :, :]).sum(axis=3).min(axis=2) if n < 400 else (
        _l1_min(C.reshape(-1, k.n_states), B).reshape(n, k.n_actions)
    )
    # simulation and L1 distances
    al.work += n * k.n_actions * (n + k.n_states) * k.n_states + k.n_actions * CALL_WORK
    pick = d.argmax(axis=1)
    newB = C[np.arange(n), pick]
    keep = d[np.arange(n), pick] > 1e-9
    out = np.concatenate([B, newB[keep]])
    _, idx = np.unique(np.round(out, 9), axis=0, return_index=True)
    idx.sort()
    return out[idx][:n_max]


def _l1_min(C: np.ndarray, B: np.ndarray) -> np.ndarray:
    out = np.empty(C.shape[0])
    step = max(1, SCORE_CHUNK // (B.size + 1))
    for lo in range(0, C.shape[0], step):
        out[lo : lo + step] = np.abs(C[lo : lo + step, None, :] - B[None]).sum(2).min(1)
    return out

"""Counted work: how the POMDP solvers schedule their steps, and the one clock they read.

Scheduling is by *counted work*, never by the clock, so that a solve stopped by its gap or
iteration cap gives bit-identical results however loaded the machine is (only the overall
``time_limit`` stop reads the clock). Work is counted in multiply-adds of the dense products
that dominate the cost (belief x vector scores, K*S per belief; sawtooth evaluations; the
nonzeros of the policy-graph system), plus a fixed amount per vectorised call for numpy's
per-call overhead, which dominates on small models; see ``AlphaArchive.work``. The constants were
fitted to CPU times (``time.process_time``, one BLAS thread, a 2-core machine busy with other
jobs) on the shared benchmark files (tiger.95, 4x3.95, hallway, tiger-grid), so that counted
work is roughly proportional to CPU time across step kinds (within a factor of about 2).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .alphas import AlphaArchive
    from .compiled import CompiledPOMDP

__all__ = ["Clock", "policy_graph_due", "WORK_PER_SECOND", "PG_FREE_WORK"]

#: Work units per CPU second (one BLAS thread, fitted as above). It only converts the time-like
#: defaults below into work: results do not depend on how fast the machine really is.
WORK_PER_SECOND = 5.0e9
#: Work of one vectorised call (numpy overhead, about 20 us).
CALL_WORK = 1.0e5
#: Work per nonzero of an exact policy-graph evaluation's (N*S, N*S) system (LU or Krylov
#: solve: about 1.1e-7 s per nonzero), and the fixed work of one policy-graph step (~0.5 ms).
PG_EVAL_COST = 550.0
PG_STEP_CALLS = 25
#: Work of one batched backup call beyond its products (~0.1 ms of numpy calls).
BACKUP_CALLS = 5
#: At most this share of the counted work goes to policy-graph steps (after the free amount);
#: the earlier clock-based rule gave them 0.25 of the elapsed time.
PG_SHARE = 0.25
#: Until this much work is done, every affordable policy-graph step runs (about one second).
PG_FREE_WORK = 1.0 * WORK_PER_SECOND
#: An exact policy-graph evaluation's LU factorisations may cost at most the larger of these
#: (estimated before each, ``samdp.pomdp.linsolve.BoundedSolver``): a fixed amount (about one
#: second), and this share of the work done so far; blocks beyond get a bounded Krylov solve.
PG_LU_FREE = 1.0 * WORK_PER_SECOND
PG_LU_SHARE = 0.25
#: Largest nodes * states for an exact policy-graph evaluation step.
PG_MAX = 40_000
#: Work of one multiply-add of a sparse (CSR) product, in units of a dense (BLAS) one.
SPARSE_COST = 4.0


class Clock:
    """The overall time limit. Only ``out`` (the stop) may change what a solver computes; every
    other decision is scheduled by counted work (``AlphaArchive.work``), so results do not
    depend on machine load unless the time limit stops the solve."""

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


def policy_graph_due(k: CompiledPOMDP, al: AlphaArchive, pg_work: float,
                     share: float = PG_SHARE, max_size: int = PG_MAX) -> bool:
    """Whether a policy-graph step runs now: it is affordable (``nodes * states <= max_size``)
    and either little work has been done so far (``PG_FREE_WORK``) or the steps so far took at
    most ``share`` of all counted work. Depends on counted work only, never on the clock."""
    if al.active.size * k.n_states > max_size:
        return False
    return al.work < PG_FREE_WORK or pg_work <= share * al.work

"""What a POMDP solver receives and returns: the solver protocol, :class:`SolveContext`,
:class:`SolveResult` and its :class:`PlanGraph`.

A solver is a settings object (a frozen dataclass, as ``solve(solver, problem)`` in POMDPs.jl)
with a ``name`` and a method ``solve(model, ctx) -> SolveResult``; :func:`samdp.pomdp.solve`
compiles the problem (:class:`~samdp.pomdp.compiled.CompiledPOMDP`, its clock running), checks
it, handles Lemma-2 problems and finite horizons, and calls it. ``ctx`` carries the stopping
rules that every solver obeys (the time limit by ``ctx.clock.out``, ``ctx.target_gap``) and the
progress reporting (``ctx.report((time, lower, upper))`` after each iteration). A solver that
keeps its lower bound as conditional plans returns :meth:`SolveResult.from_archive`.
Register one with ``samdp.pomdp.SOLVERS.register(name, SettingsClass)`` (tests/pomdp/
test_solver_protocol.py registers a toy one).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar, Literal, NamedTuple, Protocol, runtime_checkable

import numpy as np

from .alphas import AlphaArchive
from .certified import certified_bounds
from .compiled import CompiledPOMDP
from .lemma2 import AgentPOMDP
from .linsolve import SPLU_MAX
from .work import Clock

__all__ = ["PlanGraph", "ProgressRecord", "STATUSES", "SolveContext", "SolveResult", "Solver"]

Status = Literal["converged", "max_iter", "time_limit", "stalled"]
#: Why a solve stopped (``SolveResult.status``).
STATUSES: tuple[str, ...] = ("converged", "max_iter", "time_limit", "stalled")


class ProgressRecord(NamedTuple):
    """One progress report of a solve: seconds since its start and the bounds at b0 then."""

    time: float
    lower: float
    upper: float


@dataclass(frozen=True)
class SolveContext:
    """What :func:`samdp.pomdp.solve` gives a solver: the stopping rules and the reporting.

    Attributes
    ----------
    clock : Clock
        The time limit (``clock.out``; check it between iterations) and the elapsed time.
    target_gap : float
        Stop once ``upper - lower <= target_gap`` at b0 (reward units).
    progress : callable or None
        Receives a :class:`ProgressRecord` per :meth:`report`.
    """

    clock: Clock
    target_gap: float
    progress: Callable[[ProgressRecord], None] | None = None

    def report(self, row: tuple[float, float, float]) -> None:
        """Report ``(time, lower, upper)`` after an iteration."""
        if self.progress is not None:
            self.progress(ProgressRecord(*row))


@runtime_checkable
class Solver(Protocol):
    """A POMDP solver: its settings, a ``name`` and ``solve(model, ctx) -> SolveResult``."""

    name: ClassVar[str]

    def solve(self, model: CompiledPOMDP, ctx: SolveContext) -> SolveResult: ...


@dataclass(frozen=True, eq=False, repr=False)
class PlanGraph:
    """The conditional plans behind a solver's alpha vectors.

    Node i plays ``actions[i]`` and, after observation o, continues as node ``successors[i, o]``;
    its exact value is ``vectors[i]`` (S,). ``active`` are the ids forming the value function.

    Attributes
    ----------
    vectors : ndarray (M, S)
    actions : ndarray (M,) int
    successors : ndarray (M, O) int
    active : ndarray (K,) int
    """

    vectors: np.ndarray
    actions: np.ndarray
    successors: np.ndarray
    active: np.ndarray

    def __repr__(self) -> str:
        M, S = self.vectors.shape
        return f"PlanGraph({M} plans over {S} states, {self.active.size} active)"


@dataclass(frozen=True, eq=False, repr=False)
class SolveResult:
    """Outcome of :func:`solve`.

    Attributes
    ----------
    method : str
    lower_bound, upper_bound : float
        Valid bounds on the optimal value at the initial belief (``lower <= V*(b0) <= upper``);
        for an ``AgentPOMDP`` on its Lemma-2 value (observe, then act).
    alpha_vectors : ndarray (K, S)
        Lower-bound value function ``V(b) = max_k alpha_vectors[k] @ b`` (standard timing: about
        to act; for an ``AgentPOMDP`` over its hidden states, see :meth:`value`).
    actions : ndarray (K,) int
        Action of each alpha vector.
    elapsed : float
        Seconds spent (by ``timer``).
    history : ndarray (n, 3)
        Rows ``(time, lower, upper)``, one per iteration (trial / stage / sweep), time from start.
    converged : bool
        ``upper - lower <= target_gap`` (``status == "converged"``).
    message : str
        Why the solver stopped, in words.
    iterations : int
    beliefs : ndarray (n, S)
        The belief points the solver used (witness beliefs for policy-graph extraction).
    status : {"converged", "max_iter", "time_limit", "stalled"}
        Why the solver stopped (:data:`STATUSES`; ``converged`` and ``max_iter`` mean what they
        mean for :class:`samdp.dynamic_programming.MDPSolveResult`): the gap reached
        ``target_gap``; the iteration cap; the time limit; or the solver's own rule stopped it
        first (HSVI's trial found nothing to refine, a finite-horizon solve on sampled beliefs).
    plans : PlanGraph or None
        Plan structure of the vectors (None for finite-horizon results).
    horizon : int or None
    work : float or None
        Counted work: multiply-adds of the dominant products plus a fixed amount per vectorised
        call (the solver schedules its steps by it; about
        ``samdp.pomdp.work.WORK_PER_SECOND`` per CPU second). Machine-independent: equal
        for equal arguments unless the time limit stopped the solve. None for finite horizons.
    timing : {"standard", "lemma2"}
        "lemma2" when the problem was an ``AgentPOMDP``: bounds, ``history``, :meth:`value` and
        :meth:`fsc` are then in Lemma-2 timing; ``alpha_vectors`` and ``beliefs`` are over its
        hidden states (the prestep state dropped), ``plans`` stay those of its prestep POMDP.
    solver : object or None
        The solver's settings (e.g. ``HSVI(...)``) that produced the result.
    """

    method: str
    lower_bound: float
    upper_bound: float
    alpha_vectors: np.ndarray
    actions: np.ndarray
    elapsed: float
    history: np.ndarray
    converged: bool
    message: str
    iterations: int
    beliefs: np.ndarray
    status: Status
    plans: PlanGraph | None = None
    horizon: int | None = None
    work: float | None = None
    timing: str = "standard"
    solver: object = None
    _b0: np.ndarray = field(default=None, repr=False)
    _model: object = field(default=None, repr=False)
    _prestep: SolveResult | None = field(default=None, repr=False)
    _agent: AgentPOMDP | None = field(default=None, repr=False)

    @property
    def gap(self) -> float:
        """``upper_bound - lower_bound``."""
        return self.upper_bound - self.lower_bound

    def __repr__(self) -> str:
        state = "converged" if self.converged else f"not converged ({self.status})"
        size = f"{self.alpha_vectors.shape[0]} alpha vectors over {self.alpha_vectors.shape[1]} states"
        what = "Lemma-2 value (observe, then act)" if self.timing == "lemma2" else "value"
        hz = "" if self.horizon is None else f", horizon {self.horizon}"
        return (
            f"SolveResult({self.method}{hz}: {what} in [{self.lower_bound:.6g}, "
            f"{self.upper_bound:.6g}], gap {self.gap:.3g}, {state}; {self.iterations} iterations, "
            f"{size}, {self.elapsed:.3g} s; {self.message})"
        )

    @classmethod
    def from_archive(cls, model: CompiledPOMDP, alphas: AlphaArchive, history, *, method: str,
                     status: Status, message: str, beliefs: np.ndarray, clock: Clock,
                     solver: object = None) -> SolveResult:
        """The result of an infinite-horizon solver that kept its lower bound as an
        :class:`~samdp.pomdp.alphas.AlphaArchive` (plans) and its bounds at b0 per iteration
        in ``history`` (rows ``(time, lower, upper)``, the first before any iteration).

        The reported bounds are the certified ones (:func:`~samdp.pomdp.certified.
        certified_bounds`: true in floating point), from the archive and the last upper bound.
        """
        H = np.asarray(history, dtype=float)
        al = alphas
        n = al.n
        plans = PlanGraph(al.vec[:n].copy(), al.act[:n].copy(), al.succ[:n].copy(),
                          al.active.copy())
        lb, ub = certified_bounds(model, al, float(H[-1, 2]))  # true in floating point
        return cls(
            method=method,
            lower_bound=lb,
            upper_bound=ub,
            alpha_vectors=al.matrix.copy(),
            actions=al.act[al.active].copy(),
            elapsed=clock.elapsed,
            history=H,
            converged=status == "converged",
            message=message,
            iterations=len(H) - 1,
            beliefs=beliefs,
            status=status,
            plans=plans,
            work=float(al.work),
            solver=solver,
            _b0=model.b0.copy(),
            _model=model,
        )

    def to_json(self) -> dict[str, Any]:
        """The result's numbers as JSON-able values: the bounds, why and when it stopped, the
        settings, the bound history (rows ``[time, lower, upper]``) and the sizes of the value
        function (the arrays themselves are left out); non-finite numbers as None."""
        def num(x):
            return None if x is None or not math.isfinite(float(x)) else float(x)

        settings = (dataclasses.asdict(self.solver) if dataclasses.is_dataclass(self.solver)
                    else {})
        return {
            "method": self.method,
            "status": self.status,
            "converged": bool(self.converged),
            "message": self.message,
            "lower_bound": num(self.lower_bound),
            "upper_bound": num(self.upper_bound),
            "gap": num(self.gap),
            "iterations": int(self.iterations),
            "elapsed": num(self.elapsed),
            "work": num(self.work),
            "horizon": self.horizon,
            "timing": self.timing,
            "settings": {k: (num(v) if isinstance(v, float) else v) for k, v in settings.items()},
            "n_alpha_vectors": int(self.alpha_vectors.shape[0]),
            "n_states": int(self.alpha_vectors.shape[1]),
            "history": [[num(x) for x in row] for row in self.history.tolist()],
        }

    def value(self, belief: np.ndarray) -> np.ndarray:
        """Lower-bound value at ``belief`` (S,) or (n, S).

        For an ``AgentPOMDP`` (``timing == "lemma2"``), ``belief`` is over its hidden states
        before the first observation, and the value is the Lemma-2 one:
        ``sum_o max_k alpha_k @ (b * first_observation_matrix[:, o])``.
        """
        b = np.asarray(belief, dtype=np.float64)
        if self.timing == "lemma2":
            joint = b[..., :, None] * self._agent.first_observation_matrix  # (..., H, O)
            scores = np.einsum("...ho,kh->...ok", joint, self.alpha_vectors)
            return scores.max(axis=-1).sum(axis=-1)
        return (b @ self.alpha_vectors.T).max(axis=-1)

    def fsc(self, kind: str = "auto", pomdp=None):
        """Extract a finite-state controller.

        Parameters
        ----------
        kind : {"auto", "plans", "witness"}
            ``"plans"``: nodes are the conditional plans reachable from the best vector at b0; the
            controller's exact value at b0 equals ``lower_bound`` (up to round-off), but it can
            have many nodes (one per backup along the plan's depth).
            ``"witness"``: the standard policy-graph extraction (one node per alpha vector, edge
            per observation = best vector at the updated witness belief); small, but its value is
            not guaranteed to reach the lower bound.
            ``"auto"`` (default): the witness graph when its exact value is at least
            ``lower_bound`` (within 1e-9 relative), else the plan graph; the plan graph
            directly when the witness graph's system could exceed
            ``samdp.pomdp.linsolve.SPLU_MAX`` unknowns (alpha vectors x states: its
            extraction and Krylov evaluation can cost more than the solve's end game, see
            ``bench/RESULTS.md``, and the plan graph reaches ``lower_bound`` anyway).
        pomdp : TabularPOMDP, optional
            Not needed (the result keeps its compiled model); accepted for clarity.

        Returns
        -------
        FiniteStateController (unreachable nodes pruned); for an ``AgentPOMDP``, in Lemma-2
        timing (its start node is chosen by the first observation), from the controller of the
        prestep POMDP (:meth:`FiniteStateController.from_prestep`).
        """
        from .fsc import FiniteStateController

        if self.timing == "lemma2":
            return FiniteStateController.from_prestep(self._prestep.fsc(kind))

        if self.horizon is not None:
            raise ValueError(
                "a finite-horizon solution is not a stationary controller; solve with "
                "horizon=None (gamma < 1) to extract an FSC"
            )
        if kind == "plans":
            if self.plans is None:
                raise ValueError("this result carries no plan graph")
            pl = self.plans
            start = int(pl.active[int((pl.vectors[pl.active] @ self._b0).argmax())])
            return FiniteStateController.from_plans(pl.actions, pl.successors, start)
        model = pomdp if pomdp is not None else self._model
        if kind == "auto" and self.plans is not None and self.alpha_vectors.size > SPLU_MAX:
            return self.fsc("plans")
        if kind in ("witness", "auto"):
            w = FiniteStateController.from_alpha_vectors(
                model, self.alpha_vectors, self.actions, self.beliefs
            )
            if kind == "witness":
                return w
            if w.value(model) >= self.lower_bound - 1e-9 * (1.0 + abs(self.lower_bound)):
                return w
            return self.fsc("plans")
        raise ValueError(f'kind must be "auto", "plans" or "witness", got {kind!r}')

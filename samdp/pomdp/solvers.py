"""One entry point for the POMDP solvers: ``solve(problem, method=...)`` -> :class:`SolveResult`.

``problem`` is a :class:`~samdp.pomdp.model.TabularPOMDP` (standard timing: act, then observe) or
an :class:`~samdp.pomdp.lemma2.AgentPOMDP` (Lemma 2 timing: observe the perturbed state, then
act). For an ``AgentPOMDP`` the solver runs on its prestep POMDP and the result is given back in
Lemma-2 units: bounds on the Lemma-2 value, ``res.fsc()`` a Lemma-2 controller whose
``value(agent_pomdp)`` is that value (:mod:`samdp.pomdp.lemma2`).

Methods, the registry :data:`SOLVERS` (all infinite-horizon ones need ``gamma < 1``):

- ``"hsvi"``: heuristic search with lower alpha vectors and a sawtooth/FIB upper bound
  (:mod:`samdp.pomdp.hsvi`). The reported upper bound tightens over time.
- ``"pbvi"``: point-based value iteration with PBVI's belief expansion
  (:mod:`samdp.pomdp.pointbased`); upper bound = the fast informed bound (fixed).
- ``"perseus"``: randomised point-based backups over a random-walk belief set; upper bound = FIB.
- ``horizon=H``: finite-horizon value (``gamma <= 1``, ``gamma = 1`` allowed): exact by belief-tree
  enumeration when the tree is small, else point-based lower / finite-horizon FIB upper bound.

Both bounds are valid at the initial belief: the lower bound is the exact value of a policy (the
alpha vectors are conditional plans), the upper bound is a Bellman-monotone bound from above.

Determinism: every scheduling decision (which step runs next, when to prune, when a policy-graph
step runs, how long the HSVI burst lasts) depends on counted work (``SolveResult.work``), never on
the clock. A solve that stops on ``target_gap``, ``max_iter`` or a solver's own stopping rule is
bit-identical for the same arguments whatever the machine load; only a solve stopped by
``time_limit`` depends on the machine (how far it got).

Threads: a solve runs with one BLAS thread by default (``solve(..., blas_threads=1)``, through
``threadpoolctl`` when it is installed; the process's setting is restored afterwards). The
solvers' products are small (vectors x states, a batch of beliefs at a time), so further BLAS
threads mostly spin on other cores: they cost CPU time for little or no gain in bound per
wall-clock second, and the ``time_limit`` stop makes a result depend on how far it got. Pass
``blas_threads=None`` to keep the process's own setting (e.g. ``OMP_NUM_THREADS``), or a larger
number to allow more.
"""

from __future__ import annotations

import contextlib
import dataclasses
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import numpy as np

from .bounds import fast_informed_bound
from .certified import certified_bounds
from .compiled import compile_pomdp, require_discounted
from .lemma2 import AgentPOMDP
from .linsolve import SPLU_MAX
from .model import TabularPOMDP
from .pointbased import run_pointbased
from .work import Clock

__all__ = ["SolveResult", "PlanGraph", "solve", "SOLVERS"]

_THREADPOOLS: list = []  # the threadpoolctl controller, made on the first solve (it scans libraries)


@contextlib.contextmanager
def blas_thread_limit(n: int | None) -> Iterator[None]:
    """Limit the BLAS libraries loaded in the process to ``n`` threads inside the block.

    ``None``: no change. Needs ``threadpoolctl`` (without it, no change either). The controller
    that finds the libraries is made once per process (the scan of the loaded libraries costs
    more than a tiny solve); the limit itself is set and restored on every call.
    """
    if n is None:
        yield
        return
    if not _THREADPOOLS:
        try:
            from threadpoolctl import ThreadpoolController
        except ImportError:  # optional: without it the process's setting stays
            _THREADPOOLS.append(None)
        else:
            import scipy.linalg  # noqa: F401  (load scipy's BLAS before the scan)

            _THREADPOOLS.append(ThreadpoolController())
    ctl = _THREADPOOLS[0]
    if ctl is None:
        yield
        return
    with ctl.limit(limits=int(n), user_api="blas"):
        yield


def _hsvi(k, clock, target_gap, progress, max_iter, n_beliefs, batch, seed, options):
    from .hsvi import HSVIOptions, run_hsvi

    opts = options if options is not None else HSVIOptions()
    al, hist, converged, msg, B, _ = run_hsvi(k, clock, target_gap, progress, max_iter, opts)
    return al, hist, converged, msg, B


def _point_based(method: str):
    def run(k, clock, target_gap, progress, max_iter, n_beliefs, batch, seed, options):
        fib = fast_informed_bound(k, tol=1e-6 * max(1.0, float(np.abs(k.R).max())))
        upper = float(fib.value(k.b0))
        return run_pointbased(
            k, method, clock, target_gap, upper, progress, max_iter, n_beliefs, batch, seed
        )

    return run


SOLVERS: dict[str, Callable] = {
    "hsvi": _hsvi,
    "pbvi": _point_based("pbvi"),
    "perseus": _point_based("perseus"),
}
"""Registry of the infinite-horizon solvers: method name -> runner (internal signature)."""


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
        ``upper - lower <= target_gap``.
    message : str
        Why the solver stopped.
    iterations : int
    beliefs : ndarray (n, S)
        The belief points the solver used (witness beliefs for policy-graph extraction).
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
    plans: PlanGraph | None = None
    horizon: int | None = None
    work: float | None = None
    timing: str = "standard"
    _b0: np.ndarray = field(default=None, repr=False)
    _model: object = field(default=None, repr=False)
    _prestep: SolveResult | None = field(default=None, repr=False)
    _agent: AgentPOMDP | None = field(default=None, repr=False)

    @property
    def gap(self) -> float:
        """``upper_bound - lower_bound``."""
        return self.upper_bound - self.lower_bound

    def __repr__(self) -> str:
        state = "converged" if self.converged else "not converged"
        size = f"{self.alpha_vectors.shape[0]} alpha vectors over {self.alpha_vectors.shape[1]} states"
        what = "Lemma-2 value (observe, then act)" if self.timing == "lemma2" else "value"
        hz = "" if self.horizon is None else f", horizon {self.horizon}"
        return (
            f"SolveResult({self.method}{hz}: {what} in [{self.lower_bound:.6g}, "
            f"{self.upper_bound:.6g}], gap {self.gap:.3g}, {state}; {self.iterations} iterations, "
            f"{size}, {self.elapsed:.3g} s; {self.message})"
        )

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
            extraction and Krylov evaluation would cost more than the solve's end game, e.g.
            12 s on RockSample(7, 8), and the plan graph reaches ``lower_bound`` anyway).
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


def solve(
    problem: TabularPOMDP | AgentPOMDP,
    method: str = "hsvi",
    time_limit: float = 60.0,
    target_gap: float = 1e-3,
    progress: Callable[[tuple[float, float, float]], None] | None = None,
    horizon: int | None = None,
    *,
    max_iter: int = 1_000_000,
    n_beliefs: int = 2000,
    batch: int = 64,
    seed: int = 0,
    timer: Callable[[], float] = time.perf_counter,
    options=None,
    blas_threads: int | None = 1,
) -> SolveResult:
    """Solve a POMDP for its value at the initial belief, with valid lower and upper bounds.

    Parameters
    ----------
    problem : TabularPOMDP or AgentPOMDP
        A standard-timing POMDP, or Lemma 2's POMDP (``SAMDP.agent_pomdp(nu)``): then the
        bounds, ``target_gap``, ``progress`` and the controller are in Lemma-2 timing
        (module docstring); needs gamma > 0.
    method : {"hsvi", "pbvi", "perseus"}
        A key of :data:`SOLVERS`.
    time_limit : float
        Wall-clock budget in seconds (by ``timer``); checked between iterations. The only
        decision that reads the clock: a solve it stops depends on machine load, one that stops
        otherwise does not. (HSVI's initial burst gets a work budget of ``burst_share *
        time_limit`` nominal seconds, see :class:`~samdp.pomdp.hsvi.HSVIOptions`.)
    target_gap : float
        Stop when ``upper - lower <= target_gap`` (absolute, in reward units).
    progress : callable, optional
        Called with ``(time, lower, upper)`` after each iteration.
    horizon : int, optional
        Finite-horizon problem with H steps (allows gamma = 1); see the module docstring.
    max_iter : int
        Trials (hsvi), stages (perseus) or backup sweeps (pbvi).
    n_beliefs : int
        Belief-set size for perseus (random walks) and pbvi (cap of the expansion).
    batch : int
        Beliefs per batched backup (perseus).
    seed : int
        Seed of all randomness (belief collection, Perseus's order).
    timer : callable
        Clock, ``time.perf_counter`` by default (``time.process_time`` for CPU seconds).
    options : HSVIOptions, optional
        Settings of the heuristic-search solver.
    blas_threads : int or None
        BLAS threads during the solve (default 1; see the module docstring); None keeps the
        process's setting.

    Returns
    -------
    SolveResult

    Raises
    ------
    ValueError
        Unknown method, bad limits, gamma = 1 without a horizon, or gamma = 0 for an
        ``AgentPOMDP``.
    """
    if method not in SOLVERS:
        raise ValueError(f"method must be one of {tuple(SOLVERS)}, got {method!r}")
    if blas_threads is not None and not int(blas_threads) >= 1:
        raise ValueError(f"blas_threads must be None or >= 1, got {blas_threads}")
    kw = dict(method=method, time_limit=time_limit, target_gap=target_gap, progress=progress,
              horizon=horizon, max_iter=max_iter, n_beliefs=n_beliefs, batch=batch, seed=seed,
              timer=timer, options=options)
    with blas_thread_limit(blas_threads):
        if isinstance(problem, AgentPOMDP):
            return _solve_lemma2(problem, **kw)
        return _solve_standard(problem, **kw)


def _solve_lemma2(agent: AgentPOMDP, *, target_gap, progress, horizon, **kw) -> SolveResult:
    """Solve on the prestep POMDP (value gamma x Lemma-2 value) and convert the result."""
    g = agent.gamma
    if g == 0.0:
        raise ValueError("solve(AgentPOMDP) needs gamma > 0 (it solves the prestep POMDP)")
    if not target_gap >= 0:
        raise ValueError(f"target_gap must be >= 0, got {target_gap}")

    def scaled(row):
        t, lo, up = row
        progress((t, lo / g, up / g))

    res = _solve_standard(
        agent.prestep_pomdp(),
        target_gap=target_gap * g,
        progress=None if progress is None else scaled,
        horizon=None if horizon is None else int(horizon) + 1,
        **kw,
    )
    H = agent.n_hidden_states
    hist = res.history.copy()
    hist[:, 1:] /= g
    B = res.beliefs[res.beliefs[:, H] == 0.0][:, :H] if res.beliefs.size else res.beliefs
    return dataclasses.replace(
        res,
        lower_bound=res.lower_bound / g,
        upper_bound=res.upper_bound / g,
        alpha_vectors=res.alpha_vectors[:, :H].copy(),
        history=hist,
        beliefs=B,
        horizon=None if horizon is None else int(horizon),
        message=f"{res.message} (in prestep units: gamma x the Lemma-2 values)",
        timing="lemma2",
        _b0=agent.initial_belief.copy(),
        _prestep=res,
        _agent=agent,
    )


def _solve_standard(
    pomdp, *, method, time_limit, target_gap, progress, horizon, max_iter, n_beliefs, batch, seed,
    timer, options,
) -> SolveResult:
    if not time_limit > 0:
        raise ValueError(f"time_limit must be > 0 seconds, got {time_limit}")
    if not target_gap >= 0:
        raise ValueError(f"target_gap must be >= 0, got {target_gap}")
    clock = Clock(timer, float(time_limit))  # started first: model compilation counts
    k = compile_pomdp(pomdp, fresh=True)
    if horizon is not None:
        from .finite_horizon import finite_horizon

        vecs, acts, lo, up, exact, B = finite_horizon(k, int(horizon), n_beliefs, seed)
        t = clock.elapsed
        return SolveResult(
            method=method,
            lower_bound=lo,
            upper_bound=up,
            alpha_vectors=vecs,
            actions=acts,
            elapsed=t,
            history=np.array([[t, lo, up]]),
            converged=up - lo <= target_gap,
            message="exact belief-tree backup" if exact else "sampled beliefs, FIB upper bound",
            iterations=int(horizon),
            beliefs=B,
            plans=None,
            horizon=int(horizon),
            _b0=k.b0.copy(),
            _model=k,
        )
    require_discounted(k, f"solve(method={method!r})")

    al, hist, converged, msg, B = SOLVERS[method](
        k, clock, target_gap, progress, max_iter, n_beliefs, batch, seed, options
    )
    H = np.asarray(hist, dtype=float)
    vecs = al.matrix.copy()
    n = al.n
    plans = PlanGraph(al.vec[:n].copy(), al.act[:n].copy(), al.succ[:n].copy(), al.active.copy())
    lb, ub = certified_bounds(k, al, float(H[-1, 2]))  # true in floating point
    return SolveResult(
        method=method,
        lower_bound=lb,
        upper_bound=ub,
        alpha_vectors=vecs,
        actions=al.act[al.active].copy(),
        elapsed=clock.elapsed,
        history=H,
        converged=converged,
        message=msg,
        iterations=len(hist) - 1,
        beliefs=B,
        plans=plans,
        work=float(al.work),
        _b0=k.b0.copy(),
        _model=k,
    )

"""One entry point for the POMDP solvers: ``solve(problem, solver)`` -> :class:`SolveResult`.

``problem`` is a :class:`~samdp.pomdp.model.TabularPOMDP` (standard timing: act, then observe) or
an :class:`~samdp.pomdp.lemma2.AgentPOMDP` (Lemma 2 timing: observe the perturbed state, then
act). For an ``AgentPOMDP`` the solver runs on its prestep POMDP and the result is given back in
Lemma-2 units: bounds on the Lemma-2 value, ``res.fsc()`` a Lemma-2 controller whose
``value(agent_pomdp)`` is that value (:mod:`samdp.pomdp.lemma2`).

Solvers are settings objects (frozen dataclasses), registered by name in :data:`SOLVERS` (a
:class:`samdp.registry.Registry`; all infinite-horizon ones need ``gamma < 1``). Either form
works: ``solve(p, HSVI(zeta=0.3))`` or ``solve(p, "hsvi", zeta=0.3)`` (settings by keyword; a
keyword the solver does not take is refused, with the settings it does take):

- :class:`~samdp.pomdp.hsvi.HSVI` (``"hsvi"``): heuristic search with lower alpha vectors and a
  sawtooth/FIB upper bound. The reported upper bound tightens over time.
- :class:`~samdp.pomdp.pointbased.PBVI` (``"pbvi"``): point-based value iteration with PBVI's
  belief expansion; upper bound = the fast informed bound (fixed).
- :class:`~samdp.pomdp.pointbased.Perseus` (``"perseus"``): randomised point-based backups over
  a random-walk belief set; upper bound = FIB.
- ``horizon=H``: finite-horizon value (``gamma <= 1``, ``gamma = 1`` allowed), whatever the
  solver: exact by belief-tree enumeration when the tree is small, else point-based lower /
  finite-horizon FIB upper bound on sampled beliefs (``n_beliefs`` and ``seed``: keywords, or
  the solver's own settings of those names).

A new solver is a settings class with a ``name`` and ``solve(model, ctx) -> SolveResult``
(:mod:`samdp.pomdp.solver_api`) and one ``SOLVERS.register(name, cls)``.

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
import sys
import time
from collections.abc import Callable, Iterator, Mapping
from typing import Any

import numpy as np

from samdp.checks import did_you_mean
from samdp.registry import Registry

from .compiled import compile_pomdp, require_discounted
from .finite_horizon import finite_horizon
from .hsvi import HSVI
from .lemma2 import AgentPOMDP
from .model import TabularPOMDP
from .pointbased import N_BELIEFS, PBVI, Perseus
from .solver_api import PlanGraph, ProgressRecord, SolveContext, Solver, SolveResult
from .work import Clock

__all__ = ["SolveResult", "PlanGraph", "solve", "SOLVERS", "Solver", "SolveContext",
           "ProgressRecord", "HSVI", "PBVI", "Perseus"]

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


SOLVERS = Registry("solver")
"""The infinite-horizon solvers: name -> settings class (called with no arguments: the
defaults). ``SOLVERS.register(name, cls)`` adds one (:mod:`samdp.pomdp.solver_api`)."""
SOLVERS.register("hsvi", HSVI)
SOLVERS.register("pbvi", PBVI)
SOLVERS.register("perseus", Perseus)

#: Settings of the finite-horizon backup (``horizon=H``) and their defaults; a solver's own
#: settings of these names are used when it has them.
FINITE_HORIZON_SETTINGS = {"n_beliefs": N_BELIEFS, "seed": 0}


def settings_of(solver: Any) -> tuple[str, ...]:
    """The names of a solver's settings (its dataclass fields)."""
    return tuple(f.name for f in dataclasses.fields(solver)) if dataclasses.is_dataclass(
        solver) else ()


def make_solver(method: str | Solver, options: Any = None, horizon: int | None = None,
                **settings: Any) -> tuple[Solver, dict]:
    """The solver ``solve`` runs, and the finite-horizon settings taken from ``settings``.

    ``method``: a registered name (its class's defaults) or a solver object; ``options``
    (with a name): an object of that solver's class, or a mapping of its settings, to start
    from; ``settings``: settings to change. ``ValueError`` for an unknown name (with the
    closest ones), an ``options`` of another solver, or a setting the solver does not take.
    """
    if isinstance(method, str):
        cls = SOLVERS.get(method)
        if options is None:
            solver = cls()
        elif isinstance(options, Mapping):
            settings = {**options, **settings}
            solver = cls()
        elif isinstance(options, cls):
            solver = options
        else:
            raise ValueError(f"options={options!r} are not settings of solver {method!r}: pass "
                             f"a {cls.__name__}(...) or a dict of its settings "
                             f"({', '.join(settings_of(cls)) or 'none'})")
    else:
        if options is not None:
            raise ValueError("options= goes with a solver's name; a solver object carries its "
                             f"own settings: pass {type(method).__name__}(...) alone")
        if not callable(getattr(method, "solve", None)) or not isinstance(
                getattr(method, "name", None), str):
            raise ValueError(f"a solver is a registered name ({', '.join(SOLVERS.names())}) or "
                             f"an object with a name and solve(model, ctx); got {method!r}")
        solver = method
    fh = {}
    if horizon is not None:  # n_beliefs, seed: the finite-horizon backup's
        fh = {k: settings.pop(k, getattr(solver, k, d)) for k, d in FINITE_HORIZON_SETTINGS.items()}
    known = settings_of(solver)
    for key in settings:
        if key not in known:
            also = f" (with horizon=H also: {', '.join(FINITE_HORIZON_SETTINGS)})" if horizon is None else ""
            raise ValueError(
                f"solver {solver.name!r} takes no setting {key!r}{did_you_mean(key, known)}; its "
                f"settings: {', '.join(known) or 'none'}{also}")
    if settings:
        solver = dataclasses.replace(solver, **settings)
    return solver, fh


def progress_reporter(progress: bool | Callable | None, name: str = "solve"
                      ) -> Callable[[ProgressRecord], None] | None:
    """The package-wide ``progress`` rule: a callable receives each record; True prints each to
    stderr (one line: time, bounds, gap); False or None reports nothing."""
    if progress is None or progress is False:
        return None
    if progress is True:
        def show(r: ProgressRecord) -> None:
            print(f"{name}: {r.time:8.2f} s  lower {r.lower:.6g}  upper {r.upper:.6g}  gap "
                  f"{r.upper - r.lower:.3g}", file=sys.stderr, flush=True)
        return show
    if callable(progress):
        return progress
    raise ValueError(f"progress must be a bool or a callable, got {progress!r}")


def solve(
    problem: TabularPOMDP | AgentPOMDP,
    method: str | Solver = "hsvi",
    time_limit: float = 60.0,
    target_gap: float = 1e-3,
    progress: bool | Callable[[ProgressRecord], None] | None = None,
    horizon: int | None = None,
    *,
    timer: Callable[[], float] = time.perf_counter,
    options: Any = None,
    blas_threads: int | None = 1,
    **settings: Any,
) -> SolveResult:
    """Solve a POMDP for its value at the initial belief, with valid lower and upper bounds.

    Parameters
    ----------
    problem : TabularPOMDP or AgentPOMDP
        A standard-timing POMDP, or Lemma 2's POMDP (``SAMDP.agent_pomdp(nu)``): then the
        bounds, ``target_gap``, ``progress`` and the controller are in Lemma-2 timing
        (module docstring); needs gamma > 0.
    method : str or solver
        A solver object (``HSVI(...)``, ``PBVI(...)``, ``Perseus(...)``, or any registered
        kind) or the name of one in :data:`SOLVERS` (its defaults, changed by ``settings``).
    time_limit : float
        Wall-clock budget in seconds (by ``timer``); checked between iterations. The only
        decision that reads the clock: a solve it stops depends on machine load, one that stops
        otherwise does not. (HSVI's initial burst gets a work budget of ``burst_share *
        time_limit`` nominal seconds, see :class:`~samdp.pomdp.hsvi.HSVI`.)
    target_gap : float
        Stop when ``upper - lower <= target_gap`` (absolute, in reward units).
    progress : bool or callable, optional
        A callable receives a :class:`~samdp.pomdp.solver_api.ProgressRecord` ``(time, lower,
        upper)`` (a tuple) after each iteration; True prints them to stderr; False or None:
        silent.
    horizon : int, optional
        Finite-horizon problem with H steps (allows gamma = 1); see the module docstring.
    timer : callable
        Clock, ``time.perf_counter`` by default (``time.process_time`` for CPU seconds).
    options : solver settings or dict, optional
        With a solver's name: settings to start from, an object of its class (e.g.
        ``HSVIOptions(...)``, the former name of :class:`~samdp.pomdp.hsvi.HSVI`) or a dict.
    blas_threads : int or None
        BLAS threads during the solve (default 1; see the module docstring); None keeps the
        process's setting.
    **settings
        The solver's settings by name, e.g. ``max_iter`` (trials of hsvi, backup sweeps of
        pbvi, stages of perseus), ``n_beliefs``, ``batch``, ``seed`` (see each solver's class);
        with ``horizon``, ``n_beliefs`` and ``seed`` of the finite-horizon backup.

    Returns
    -------
    SolveResult

    Raises
    ------
    ValueError
        Unknown solver or setting (a setting the solver does not take included), bad limits,
        gamma = 1 without a horizon, or gamma = 0 for an ``AgentPOMDP``.
    """
    solver, fh = make_solver(method, options, horizon, **settings)
    report = progress_reporter(progress, solver.name)
    if blas_threads is not None and not int(blas_threads) >= 1:
        raise ValueError(f"blas_threads must be None or >= 1, got {blas_threads}")
    kw = dict(solver=solver, time_limit=time_limit, target_gap=target_gap, progress=report,
              horizon=horizon, finite=fh, timer=timer)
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
        progress(ProgressRecord(t, lo / g, up / g))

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


def _solve_standard(pomdp, *, solver, time_limit, target_gap, progress, horizon, finite, timer
                    ) -> SolveResult:
    if not time_limit > 0:
        raise ValueError(f"time_limit must be > 0 seconds, got {time_limit}")
    if not target_gap >= 0:
        raise ValueError(f"target_gap must be >= 0, got {target_gap}")
    clock = Clock(timer, float(time_limit))  # started first: model compilation counts
    k = compile_pomdp(pomdp, fresh=True)
    if horizon is not None:
        vecs, acts, lo, up, exact, B = finite_horizon(k, int(horizon), finite["n_beliefs"],
                                                      finite["seed"])
        t = clock.elapsed
        return SolveResult(
            method=solver.name,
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
            status="converged" if up - lo <= target_gap else "stalled",
            plans=None,
            horizon=int(horizon),
            solver=solver,
            _b0=k.b0.copy(),
            _model=k,
        )
    require_discounted(k, f"solve(method={solver.name!r})")
    res = solver.solve(k, SolveContext(clock, float(target_gap), progress))
    if not isinstance(res, SolveResult):
        raise TypeError(f"solver {solver.name!r} returned {type(res).__name__}, not a SolveResult")
    return res

"""Discounted evaluation systems ``(I - gamma M) x = r`` (M row-substochastic), with a certificate.

Every exact evaluation in the package (blind policies, the fast informed bound's policy
iteration, finite-state controllers) solves such a system. Three ways, chosen by size and
discount:

- ``"dense"``: LAPACK LU of the dense matrix, for at most ``DENSE_MAX`` unknowns (no sparse
  set-up cost: on a 4-state model it is 10-20x faster than a sparse LU), and for up to
  ``DENSE_FILL_MAX`` when the matrix is at least ``DENSE_FILL`` full (a sparse LU would fill in);
- ``"splu"``: sparse LU (SuperLU, COLAMD ordering), one iterative-refinement step;
- ``"krylov"``: BiCGSTAB, then GMRES, without preconditioner, at most ``50 + 200 / (1 -
  gamma)`` iterations each. On large systems (``n > KRYLOV_MIN``) "auto" first tries a short
  BiCGSTAB (``KRYLOV_SHORT`` iterations: cheap, and enough for most controllers), then the
  sparse LU, then the full Krylov solve: the iteration count can grow with ``1 / (1 - gamma)``
  (an unbounded BiCGSTAB on a controller at gamma 0.999 ran for minutes).

Every answer comes with its certified error (:class:`SolveReport`):
``||x - x*||_inf <= ||(I - gamma M) x - r||_inf / (1 - gamma)`` because
``||(I - gamma M)^-1||_inf <= 1 / (1 - gamma)``. A Krylov answer is accepted only when that
bound is at most ``rtol * (1 + ||x||_inf)``; an LU answer (backward stable: as accurate as
floating point allows, which near gamma = 1 the bound cannot always show) whenever it is finite.
If no way gives an accepted answer (out of memory, no convergence), :class:`EvaluationError` (a
``ValueError``) says what was tried and how far each got.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

__all__ = ["EvaluationError", "SolveReport", "solve_discounted"]

DENSE_MAX = 400
"""Largest number of unknowns always solved densely."""
DENSE_FILL_MAX = 2000
"""Up to this many unknowns, a system whose matrix has at least ``DENSE_FILL`` of its entries
nonzero is solved densely too (a sparse LU of it fills in to about dense, at several times the
cost of LAPACK's LU: e.g. the fast informed bound's (state, action) system when observations
are many and noisy)."""
DENSE_FILL = 1.0 / 16.0
"""Fill (nonzeros / n^2) from which a system of at most ``DENSE_FILL_MAX`` unknowns is dense."""
KRYLOV_MIN = 3000
"""Systems larger than this try the Krylov solvers first when the discount allows it."""
SPLU_MAX = 1_000_000
"""Largest system "auto" hands to the sparse LU (its fill-in can exhaust memory beyond)."""
KRYLOV_SHORT = 500
"""Iterations of the first, short BiCGSTAB try on large systems."""
RTOL = 1e-10
"""Default certified relative error."""


class EvaluationError(ValueError):
    """A discounted system could not be solved to the certified tolerance (message: the sizes,
    the ways tried and the certified error each reached)."""


@dataclass(frozen=True)
class SolveReport:
    """How a system was solved: ``method`` ("dense", "splu", "krylov"), the certified sup-norm
    error bound ``error`` and the ways tried before it (``tried``: (method, error or reason))."""

    method: str
    error: float
    tried: tuple[tuple[str, str], ...]


def _certified(A, x: np.ndarray, r: np.ndarray, gamma: float) -> float:
    res = A @ x - r
    return float(np.abs(res).max()) / (1.0 - gamma) if res.size else 0.0


def solve_discounted(
    M: sp.spmatrix | np.ndarray,
    r: np.ndarray,
    gamma: float,
    rtol: float = RTOL,
    method: str = "auto",
) -> tuple[np.ndarray, SolveReport]:
    """Solve ``(I - gamma M) x = r`` for a row-substochastic ``M`` (n, n), ``0 <= gamma < 1``.

    Parameters
    ----------
    M : sparse or dense (n, n)
    r : ndarray (n,)
    gamma : float
    rtol : float
        Accept a Krylov answer when its certified error is at most ``rtol * (1 + ||x||_inf)``
        (LU answers: whenever finite; their certified error is in the report).
    method : {"auto", "dense", "splu", "krylov"}
        "auto": dense up to ``DENSE_MAX`` unknowns (or ``DENSE_FILL_MAX`` when at least
        ``DENSE_FILL`` of the entries are nonzero); up to ``KRYLOV_MIN`` sparse LU, then Krylov;
        above, a short BiCGSTAB, the sparse LU (up to ``SPLU_MAX`` unknowns), then Krylov. A
        named method is the only one tried.

    Returns
    -------
    (x (n,), SolveReport)

    Raises
    ------
    EvaluationError
        When no way tried gives an accepted answer (LU out of memory or singular, Krylov short
        of the tolerance).
    ValueError
        For gamma outside [0, 1) or an unknown method.
    """
    if not 0.0 <= gamma < 1.0:
        raise ValueError(f"gamma must satisfy 0 <= gamma < 1, got {gamma}")
    n = r.size
    if method == "auto":
        nnz = M.nnz if sp.issparse(M) else np.count_nonzero(M)
        if n <= DENSE_MAX or (n <= DENSE_FILL_MAX and nnz >= DENSE_FILL * n * n):
            order = ("dense", "splu")
        elif n > SPLU_MAX:
            order = ("short", "krylov")
        elif n > KRYLOV_MIN:
            order = ("short", "splu", "krylov")
        else:
            order = ("splu", "krylov")
    elif method in ("dense", "splu", "krylov"):
        order = (method,)
    else:
        raise ValueError(f'method must be "auto", "dense", "splu" or "krylov", got {method!r}')
    tried: list[tuple[str, str]] = []
    for way in order:
        try:
            x, A = _WAYS[way](M, r, gamma, n)
        except (MemoryError, RuntimeError) as e:  # SuperLU: singular or out of memory
            tried.append((way, f"failed: {type(e).__name__}: {e}"))
            continue
        err = _certified(A, x, r, gamma)
        ok = err <= rtol * (1.0 + float(np.abs(x).max(initial=0.0)))
        if np.isfinite(err) and (ok or way in ("dense", "splu")):
            return x, SolveReport(way, err, tuple(tried))
        tried.append((way, f"certified error {err:.3g}"))
    raise EvaluationError(
        f"could not solve the {n}-unknown discounted system (gamma {gamma}) to a certified "
        f"relative error {rtol:g}: " + "; ".join(f"{w}: {m}" for w, m in tried)
        + ". A smaller controller, or Monte-Carlo simulation, are the alternatives"
    )


def _system(M, gamma: float, n: int):
    return (sp.identity(n, format="csr") - gamma * sp.csr_matrix(M)).tocsr()


def _dense(M, r, gamma, n):
    D = -gamma * (M.toarray() if sp.issparse(M) else np.asarray(M, dtype=np.float64))
    D.flat[:: n + 1] += 1.0
    x = np.linalg.solve(D, r)
    return x, D


def _splu(M, r, gamma, n):
    from scipy.sparse.linalg import splu

    A = _system(M, gamma, n)
    lu = splu(A.tocsc(), permc_spec="COLAMD")
    x = lu.solve(r)
    x = x + lu.solve(r - A @ x)  # one step of iterative refinement
    return x, A


def _short(M, r, gamma, n):
    return _krylov(M, r, gamma, n, maxiter=KRYLOV_SHORT, solvers=("bicgstab",))


def _krylov(M, r, gamma, n, maxiter=None, solvers=("bicgstab", "gmres")):
    import scipy.sparse.linalg as sla

    A = _system(M, gamma, n)
    if maxiter is None:
        maxiter = int(min(20 * n, 50 + 200 / (1.0 - gamma)))
    best = None
    for solver in (getattr(sla, name) for name in solvers):
        x, _ = solver(A, r, rtol=1e-14, atol=0.0, maxiter=maxiter)
        err = _certified(A, x, r, gamma)
        if best is None or err < best[0]:
            best = (err, x)
        if err <= RTOL * (1.0 + float(np.abs(x).max(initial=0.0))):
            break
    return best[1], A


_WAYS = {"dense": _dense, "splu": _splu, "krylov": _krylov, "short": _short}



FILL_GUESS = (8.0, 4000)
"""Fill ratio ``(nnz(L) + nnz(U)) / nnz(A)`` a :class:`BoundedSolver` assumes for a sparse LU
before it has factorised any block of the problem, and the size it is assumed at (sparse
transition models fill in 3-8x at a few thousand unknowns; the ratio is scaled up linearly
with the size above)."""


class BoundedSolver:
    """Solves ``(I - gamma M) x = r`` for the solvers' policy-graph steps, at a cost estimated
    before it starts, bounded by a work budget, and counted.

    A sparse LU's cost is set by its fill-in, not by the system's nonzeros: on a 16 x 16 maze at
    discount 0.999 the witness graph's large strongly connected blocks fill in 25-200x and a
    single LU costs 0.1-90 s, while on ``iff`` (104 states) blocks of the same size fill in 3-7x
    and cost 0.01-0.2 s. The LU of a block is therefore done only when its estimated work, about
    ``fill^2 / n + fill`` multiply-adds with ``fill = rho * (n / n_ref) * nnz``, is within
    ``budget`` (``rho``, ``n_ref``: the largest fill ratio measured so far in this solve, and the
    size it was measured at; ``FILL_GUESS`` before any; the fill ratio of such systems grows about
    linearly with their size). Otherwise, at most ``KRYLOV_SHORT`` BiCGSTAB iterations (tried
    first above ``KRYLOV_MIN`` unknowns, as in :func:`solve_discounted`, and kept when they
    certify the answer), whose answer is returned however far they got (the caller turns it
    into a valid lower bound, see :func:`samdp.pomdp.policy_graph.graph_lower_values`).
    ``work`` accumulates the factorisations' work: ``n^3 / 3`` for a dense LU above
    ``DENSE_MAX``, for a sparse one its multiply-adds (``sum_k nnz(L[:, k]) nnz(U[k, :])``, from
    its factors) plus ``sparse_cost * 4 fill`` for the solves;
    ``krylov_work`` that of the Krylov iterations, ``sparse_cost * 2 (nnz + n)`` each (bounded by
    construction, and within the callers' per-nonzero count, ``work.PG_EVAL_COST``, which was
    fitted with them; the callers count ``work`` on top). Deterministic: the same
    systems in the same order give the same answers, decisions and counts (no clock).
    """

    def __init__(self, budget: float = np.inf, sparse_cost: float = 4.0,
                 memory: dict | None = None) -> None:
        self.work = 0.0
        self.krylov_work = 0.0
        self.inexact = False  # some answer was an uncertified Krylov one
        self.budget = budget
        self.sparse_cost = sparse_cost
        self.memory = memory if memory is not None else {}  # "rho", "n": the fill measured

    def lu_estimate(self, n: int, nnz: int) -> float:
        """Estimated work of a sparse LU of an ``n``-unknown system with ``nnz`` nonzeros."""
        rho0, n0 = self.memory.get("rho", FILL_GUESS[0]), self.memory.get("n", FILL_GUESS[1])
        rho = rho0 * max(1.0, n / n0)
        fill = rho * nnz
        return fill * fill / n + self.sparse_cost * 4.0 * fill

    def __call__(self, M, r: np.ndarray, gamma: float) -> np.ndarray:
        n = r.size
        nnz = M.nnz if sp.issparse(M) else np.count_nonzero(M)
        if n <= DENSE_MAX or (n <= DENSE_FILL_MAX and nnz >= DENSE_FILL * n * n):
            if n > DENSE_MAX:  # (small ones: within the callers' per-nonzero count)
                self.work += n**3 / 3.0
            return _dense(M, r, gamma, n)[0]
        A = _system(M, gamma, n)
        x = None
        if n > KRYLOV_MIN:  # as solve_discounted: a short BiCGSTAB first (often enough)
            x = self._krylov(A, r, n)
            if _certified(A, x, r, gamma) <= RTOL * (1.0 + float(np.abs(x).max(initial=0.0))):
                return x
        if self.work + self.lu_estimate(n, A.nnz) <= self.budget:
            from scipy.sparse.linalg import splu

            try:
                lu = splu(A.tocsc(), permc_spec="COLAMD")
            except (MemoryError, RuntimeError):
                lu = None
            if lu is not None:
                fill = float(lu.L.nnz + lu.U.nnz)
                self.work += _lu_flops(lu, n) + self.sparse_cost * 4.0 * fill
                rho = fill / A.nnz
                if "rho" not in self.memory or rho / n > self.memory["rho"] / self.memory["n"]:
                    self.memory.update(rho=rho, n=n)
                y = lu.solve(r)
                y = y + lu.solve(r - A @ y)
                if np.isfinite(y).all():
                    return y
        if x is None:
            x = self._krylov(A, r, n)
        self.inexact = True
        return x

    def _krylov(self, A, r: np.ndarray, n: int) -> np.ndarray:
        import scipy.sparse.linalg as sla

        it = [0]

        def count(_x):
            it[0] += 1

        x, _ = sla.bicgstab(A, r, rtol=1e-14, atol=0.0, maxiter=KRYLOV_SHORT, callback=count)
        self.krylov_work += self.sparse_cost * 2.0 * (it[0] + 1) * (A.nnz + n)
        return x if np.isfinite(x).all() else np.zeros(n)


def _lu_flops(lu, n: int) -> float:
    """Multiply-adds of a sparse LU, from its factors: ``sum_k nnz(L[k+1:, k]) nnz(U[k, k+1:])``
    (the estimate before factorising, ``fill^2 / n``, is this for evenly spread fill)."""
    L, U = lu.L.tocsc(), lu.U.tocsr()
    lcol = np.diff(L.indptr).astype(np.float64) - 1.0
    urow = np.diff(U.indptr).astype(np.float64) - 1.0
    return float(np.maximum(lcol, 0.0) @ np.maximum(urow, 0.0)) if n else 0.0

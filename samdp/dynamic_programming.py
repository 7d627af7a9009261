"""Exact solvers for finite discounted MDPs: policy evaluation, value iteration, policy iteration.

All work on :class:`samdp.TabularMDP` in its CSR form ``(S*A, S)``; dense models are converted
once and cached on the model.

Error bounds that hold in floating point: both solvers report ``error_bound``, a bound on
``max|values - V*|`` that is true for the float64 vector they return, rounding included
(:func:`certified_error_bound`: the Bellman residual computed in extended precision, with a
rigorous bound on its own rounding, over ``1 - gamma``). When ``tol`` is below what float64 can
certify for the discount and reward scale (roughly ``eps * max|V| / (1 - gamma)``), the result
says so (``status="precision_limit"``) and returns the bound it can certify.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .mdp import TabularMDP
from .policy import as_policy_matrix, is_deterministic

__all__ = [
    "MDPSolveResult",
    "certified_error_bound",
    "evaluate_policy",
    "policy_matrix_and_reward",
    "value_iteration",
    "policy_iteration",
]

#: Above this many states, policy evaluation iterates the policy's Bellman operator with
#: MacQueen's span bounds instead of sparse LU (random sparse transition graphs fill in badly
#: under LU, and scipy's GMRES was 200x slower than the bounded iteration in our measurements).
DIRECT_SOLVE_MAX_STATES = 5000
#: Target sup-norm error of iterative policy evaluation (in exact arithmetic), relative to
#: max|r| / (1 - gamma); the solvers' reported bounds are certified separately.
ITERATIVE_EVAL_RTOL = 1e-13
#: Value iteration stops as precision-limited when its span bound has not reached a new minimum
#: for this many backups (in exact arithmetic the bound never increases; a flat bound is rounding).
STAGNATION_BACKUPS = 200

Status = Literal["converged", "max_iter", "precision_limit"]


@dataclass(frozen=True, repr=False)
class MDPSolveResult:
    """Result of an MDP solver.

    Attributes
    ----------
    values : ndarray (S,)
        State values of ``policy`` (PI: exact; VI: within ``tol`` of the optimum).
    policy : ndarray (S,) int
        Greedy (optimal) deterministic policy.
    q_values : ndarray (S, A)
        ``R + gamma P V``; masked actions are ``-inf``.
    iterations : int
    converged : bool
        VI: ``error_bound <= tol``; PI: the policy is stable.
    residual : float
        The final Bellman residual ``max|T V - V|`` as computed in float64.
    elapsed : float
        Seconds of wall time.
    message : str
    error_bound : float
        Certified ``max|values - V*|`` (:func:`certified_error_bound`), rounding included.
    status : {"converged", "max_iter", "precision_limit"}
        "precision_limit": value iteration's ``tol`` is below what float64 can certify for this
        gamma and reward scale; ``error_bound`` is what it can.
    """

    values: np.ndarray
    policy: np.ndarray
    q_values: np.ndarray
    iterations: int
    converged: bool
    residual: float
    elapsed: float
    message: str
    error_bound: float
    status: Status

    def to_json(self) -> dict:
        """The result as JSON-able values, with the basic fields of every solver result
        (``status``, ``converged``, ``message``, ``iterations``, ``elapsed``, as
        :meth:`samdp.pomdp.SolveResult.to_json`), the certificate and the values and policy
        (lists); non-finite numbers as None."""
        def num(x: float) -> float | None:
            x = float(x)
            return x if np.isfinite(x) else None

        return {
            "status": self.status,
            "converged": bool(self.converged),
            "message": self.message,
            "iterations": int(self.iterations),
            "elapsed": num(self.elapsed),
            "residual": num(self.residual),
            "error_bound": num(self.error_bound),
            "values": [num(v) for v in self.values],
            "policy": [int(a) for a in self.policy],
        }

    def __repr__(self) -> str:
        S, A = self.q_values.shape
        return (
            f"MDPSolveResult(S={S}, A={A}, {self.status}: max|V - V*| <= {self.error_bound:.3g}, "
            f"{self.iterations} iterations, {self.elapsed:.3g} s; {self.message})"
        )


def policy_matrix_and_reward(mdp: TabularMDP, policy: np.ndarray) -> tuple[sp.csr_matrix, np.ndarray]:
    """The Markov chain of a policy: ``P_pi (S, S)`` (CSR) and ``r_pi (S,)``.

    ``policy`` is ``(S,)`` int or ``(S, A)`` row-stochastic; it may not use masked actions.
    """
    S, A = mdp.n_states, mdp.n_actions
    P = mdp.transition_matrix
    if is_deterministic(policy):
        pi = np.asarray(policy)
        as_policy_matrix(pi, S, A, allowed=mdp.action_mask)  # validates
        rows = np.arange(S) * A + pi.astype(np.int64)
        P_pi = P[rows]
        r_pi = mdp.expected_rewards[np.arange(S), pi.astype(np.int64)]
    else:
        pi = as_policy_matrix(policy, S, A, allowed=mdp.action_mask)
        weights = sp.csr_matrix(
            (pi.ravel(), np.arange(S * A), np.arange(0, S * A + 1, A)), shape=(S, S * A)
        )
        P_pi = (weights @ P).tocsr()
        r_pi = (pi * mdp.expected_rewards).sum(axis=1)
    return P_pi, r_pi


def _solve_chain(P_pi: sp.csr_matrix, r_pi: np.ndarray, gamma: float, x0=None) -> np.ndarray:
    """Solve ``(I - gamma P_pi) v = r_pi``.

    Exactly by sparse LU for ``S <= DIRECT_SOLVE_MAX_STATES``; otherwise by iterating
    ``v <- r + gamma P v`` until MacQueen's bounds (Puterman 1994, Thm 6.6.6, which hold for a
    single policy as for the optimality operator) certify a sup-norm error below
    ``ITERATIVE_EVAL_RTOL * max|r| / (1 - gamma)``; BiCGSTAB if that takes too long.
    """
    S = P_pi.shape[0]
    if S <= DIRECT_SOLVE_MAX_STATES:
        M = (sp.identity(S, format="csc") - gamma * P_pi).tocsc()
        return np.asarray(spla.spsolve(M, r_pi)).ravel()
    scale = max(float(np.abs(r_pi).max()), 1e-300) / (1.0 - gamma)
    tol = ITERATIVE_EVAL_RTOL * scale
    c = gamma / (1.0 - gamma)
    v = np.zeros(S) if x0 is None else np.array(x0, dtype=np.float64)
    for _ in range(20_000):
        nv = r_pi + gamma * (P_pi @ v)
        d = nv - v
        lo, hi = d.min(), d.max()
        if 0.5 * c * (hi - lo) <= tol:
            return nv + 0.5 * c * (hi + lo)
        v = nv
    M = (sp.identity(S, format="csr") - gamma * P_pi).tocsr()
    v, info = spla.bicgstab(M, r_pi, x0=v, rtol=0.0, atol=tol * (1 - gamma), maxiter=100_000)
    if info != 0:
        raise RuntimeError(f"policy evaluation did not converge (BiCGSTAB info={info})")
    return v


def evaluate_policy(mdp: TabularMDP, policy: np.ndarray) -> np.ndarray:
    """Exact values ``V_pi (S,)`` of a policy by a sparse linear solve.

    Parameters
    ----------
    mdp : TabularMDP
    policy : ndarray (S,) int or (S, A) row-stochastic
    """
    P_pi, r_pi = policy_matrix_and_reward(mdp, policy)
    return _solve_chain(P_pi, r_pi, mdp.gamma)


def _greedy(q: np.ndarray) -> np.ndarray:
    return np.argmax(q, axis=1).astype(np.int64)


def certified_error_bound(mdp: TabularMDP, values: np.ndarray) -> float:
    """A bound on ``max|values - V*|`` that holds in floating point.

    ``||v - V*|| <= ||T v - v|| / (1 - gamma * rho)`` for the Bellman optimality operator T, a
    contraction of modulus ``gamma * rho`` (``rho`` = the largest row sum of the stored
    transition probabilities). The residual is computed in extended precision
    (``numpy.longdouble``, unit roundoff ``u``) and its rounding is bounded: each backup
    ``R + gamma sum_j P_j v_j`` of a row with ``k`` entries is off by at most
    ``(k + 3) u (max|R| + gamma rho max|v|)`` (any summation order), and so is each row sum.

    Parameters
    ----------
    mdp : TabularMDP
    values : ndarray (S,)
        Any vector of state values (float64).

    Returns
    -------
    float
        The bound (rounded up), ``inf`` if ``gamma * rho >= 1``.
    """
    v = np.asarray(values, dtype=np.float64)
    if v.shape != (mdp.n_states,):
        raise ValueError(f"values must have shape ({mdp.n_states},); got {v.shape}")
    if not np.all(np.isfinite(v)):
        return float("inf")
    ld = np.longdouble
    u = ld(np.finfo(ld).eps) / 2
    P = mdp.transition_matrix
    k = int(np.diff(P.indptr).max()) if P.nnz else 0
    grow = ld(1.01) * (k + 3) * u  # relative rounding of one row's sum, with margin
    Pl = P.astype(ld)
    rho = ld(Pl @ np.ones(mdp.n_states, dtype=ld)).max() if P.nnz else ld(0.0)
    rho = rho * (1 + grow)
    g = ld(mdp.gamma)
    denom = 1 - g * rho - 4 * u  # rounded down: g * rho and the subtraction err by <= 2u in all
    if not denom > 0:
        return float("inf")
    vl = v.astype(ld)
    R = np.where(mdp.action_mask, mdp.expected_rewards, 0.0).astype(ld)
    q = R + g * (Pl @ vl).reshape(mdp.n_states, mdp.n_actions)
    q = np.where(mdp.action_mask, q, ld(-np.inf))
    residual = np.abs(q.max(axis=1) - vl).max()
    rounding = grow * (np.abs(R).max() + g * rho * np.abs(vl).max()) + 2 * u * np.abs(vl).max()
    bound = (residual * (1 + 2 * u) + rounding) / denom * (1 + 8 * u)
    return float(np.nextafter(np.float64(bound), np.inf))


def value_iteration(
    mdp: TabularMDP,
    tol: float = 1e-10,
    max_iter: int = 100_000,
    v0: np.ndarray | None = None,
) -> MDPSolveResult:
    """Value iteration with MacQueen's span bounds and a certified final error bound.

    After a backup ``V' = T V`` with ``d = V' - V``, the optimum lies in
    ``[V' + c min d, V' + c max d]`` with ``c = gamma / (1 - gamma)`` (Puterman 1994, Thm 6.6.6,
    exact arithmetic). We iterate until half that interval is ``<= tol`` and
    :func:`certified_error_bound`, which bounds ``max|values - V*|`` for a float64 vector
    rounding included, is ``<= tol`` for its midpoint too, and return that midpoint
    (``converged`` is ``error_bound <= tol``). When the span bound stops shrinking first
    (``STAGNATION_BACKUPS`` backups without a new minimum: rounding noise), ``tol`` is below what
    float64 can certify: ``status = "precision_limit"`` and the message says so.

    Parameters
    ----------
    tol : float
        Wanted sup-norm error of ``values``.
    max_iter : int
        At most this many backups (``status = "max_iter"`` if reached first).
    v0 : ndarray (S,), optional
        Starting values (default zeros).
    """
    if tol <= 0:
        raise ValueError(f"tol must be positive, got {tol}")
    t0 = time.perf_counter()
    gamma = mdp.gamma
    c = gamma / (1.0 - gamma) if gamma > 0 else 0.0
    v = np.zeros(mdp.n_states) if v0 is None else np.array(v0, dtype=np.float64)
    if v.shape != (mdp.n_states,):
        raise ValueError(f"v0 must have shape ({mdp.n_states},); got {v.shape}")
    status: Status = "max_iter"
    best, since_best = np.inf, 0
    bound: float | None = None  # certified bound of the returned values, once computed
    it = 0
    for it in range(1, max_iter + 1):
        nv = mdp.q_from_values(v).max(axis=1)
        d = nv - v
        lo, hi = d.min(), d.max()
        span = 0.5 * c * (hi - lo)
        v = nv
        if span < best:
            best, since_best = span, 0
            # the span bound ignores rounding: stop once the certified bound of the extrapolated
            # values is within tol too (a few backups more than the span alone may need)
            if span <= tol:
                bound = certified_error_bound(mdp, nv + 0.5 * c * (hi + lo))
                if bound <= tol:
                    status = "converged"
        else:
            since_best += 1
            if since_best >= STAGNATION_BACKUPS:
                status = "precision_limit"
        if status != "max_iter":
            v = nv + 0.5 * c * (hi + lo)
            break
    if status != "converged":  # the bound above, if any, was of other values
        bound = certified_error_bound(mdp, v)
    q = mdp.q_from_values(v)
    residual = float(np.abs(q.max(axis=1) - v).max())
    converged = bound <= tol
    if converged:
        status = "converged"
        msg = f"converged: max|V - V*| <= {bound:.3g} after {it} backups"
    elif status == "precision_limit":
        msg = (
            f"tol={tol:.3g} is below what float64 can certify for gamma={gamma} and "
            f"max|R|={float(np.abs(mdp.expected_rewards).max()):.3g}: certified "
            f"max|V - V*| <= {bound:.3g} after {it} backups"
        )
    else:
        msg = f"max_iter={max_iter} reached; certified max|V - V*| <= {bound:.3g} > tol={tol:.3g}"
    return MDPSolveResult(v, _greedy(q), q, it, converged, residual, time.perf_counter() - t0, msg,
                          bound, status)


def policy_iteration(
    mdp: TabularMDP,
    policy0: np.ndarray | None = None,
    max_iter: int = 10_000,
) -> MDPSolveResult:
    """Howard's policy iteration with exact evaluation.

    An action only replaces the current one when it improves Q by more than a relative 1e-12,
    which rules out cycling between tied actions. Terminates in finitely many iterations. The
    final values' distance to ``V*`` is certified by :func:`certified_error_bound`
    (``error_bound``), which covers the linear solver's rounding too.
    """
    t0 = time.perf_counter()
    S = mdp.n_states
    if policy0 is None:
        pi = _greedy(np.where(mdp.action_mask, mdp.expected_rewards, -np.inf))
    else:
        pi = np.asarray(policy0).astype(np.int64)
        as_policy_matrix(pi, S, mdp.n_actions, allowed=mdp.action_mask)
    idx = np.arange(S)
    v = None
    converged = False
    it = 0
    for it in range(1, max_iter + 1):
        P_pi, r_pi = policy_matrix_and_reward(mdp, pi)
        v = _solve_chain(P_pi, r_pi, mdp.gamma, x0=v)
        q = mdp.q_from_values(v)
        best = _greedy(q)
        thresh = 1e-12 * max(1.0, np.abs(v).max())
        improve = q[idx, best] > q[idx, pi] + thresh
        if not improve.any():
            converged = True
            break
        pi = np.where(improve, best, pi)
    q = mdp.q_from_values(v)
    residual = float(np.abs(q.max(axis=1) - v).max())
    bound = certified_error_bound(mdp, v)
    msg = (
        f"converged: policy stable after {it} improvements; max|V - V*| <= {bound:.3g}"
        if converged
        else f"max_iter={max_iter} reached before the policy was stable"
    )
    return MDPSolveResult(v, pi, q, it, converged, residual, time.perf_counter() - t0, msg, bound,
                          "converged" if converged else "max_iter")

"""The compiled model every POMDP solver works on: :class:`CompiledPOMDP`, built once per solve
by :func:`compile_pomdp`, and the plan backup they share.

Layout note: internally each action's transitions are a CSR matrix ``T[a]`` of shape (S, S)
(``T[a][s, s']`` = P(s' | s, a)) and observations a dense ``Z[a, s', o]`` (action first, because
every kernel loops over actions); the public axis rule is unchanged at the door.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

__all__ = ["CompiledPOMDP", "compile_pomdp", "plan_backup", "require_discounted"]


@dataclass(frozen=True, eq=False)
class CompiledPOMDP:
    """Solver-side arrays of a POMDP (action-first layout, see the module docstring).

    Attributes
    ----------
    T : tuple of csr_matrix (S, S), one per action; ``T[a][s, s']`` = P(s' | s, a).
    TT : tuple of csr_matrix (S, S); ``TT[a] = T[a].T`` (for belief updates ``b @ T[a]``).
    T_stack : csr_matrix (A*S, S); rows ``a*S + s`` = ``T[a][s]`` (for all-action products).
    Z : ndarray (A, S, O); ``Z[a, s', o]`` = P(o | s', a).
    R : ndarray (S, A) expected immediate reward.
    """

    n_states: int
    n_actions: int
    n_observations: int
    gamma: float
    b0: np.ndarray
    T: tuple
    TT: tuple
    T_stack: sp.csr_matrix
    TT_stack: sp.csr_matrix
    Z: np.ndarray
    R: np.ndarray
    cache: dict = field(default_factory=dict)


def compile_pomdp(pomdp, fresh: bool = False) -> CompiledPOMDP:
    """Compile the solver arrays of ``pomdp``, cached on the model object (models are
    immutable); ``fresh=True`` compiles anew (and replaces the cache): ``solve`` does, so that
    its clock always includes the compilation."""
    if isinstance(pomdp, CompiledPOMDP):
        return pomdp
    if not fresh:
        cached = getattr(pomdp, "_compiled_kernel", None)
        if cached is not None:
            return cached
    k = _compile(pomdp)
    try:
        pomdp._compiled_kernel = k
    except AttributeError:  # a model type that takes no attributes: no cache
        pass
    return k


def _compile(pomdp) -> CompiledPOMDP:
    S, A, O = int(pomdp.n_states), int(pomdp.n_actions), int(pomdp.n_observations)
    T = []
    for a in range(A):
        Ta = sp.csr_matrix(pomdp.T(a), dtype=np.float64)
        Ta.sum_duplicates()
        Ta.eliminate_zeros()
        if Ta.shape != (S, S):
            raise ValueError(f"T({a}) has shape {Ta.shape}, expected ({S}, {S})")
        T.append(Ta)
    Z = np.stack([np.asarray(pomdp.Z(a), dtype=np.float64) for a in range(A)])
    if Z.shape != (A, S, O):
        raise ValueError(f"Z(a) must have shape ({S}, {O}); got stacked shape {Z.shape}")
    R = pomdp.R() if callable(pomdp.R) else pomdp.R
    R = np.asarray(R, dtype=np.float64)
    if R.shape != (S, A):
        raise ValueError(f"R must have shape ({S}, {A}), got {R.shape}")
    b0 = np.asarray(pomdp.initial_belief, dtype=np.float64).reshape(S)
    TT = tuple(sp.csr_matrix(t.T) for t in T)
    return CompiledPOMDP(
        n_states=S,
        n_actions=A,
        n_observations=O,
        gamma=float(pomdp.gamma),
        b0=b0,
        T=tuple(T),
        TT=TT,
        T_stack=sp.csr_matrix(sp.vstack(T)),
        TT_stack=sp.csr_matrix(sp.vstack(TT)),
        Z=Z,
        R=R,
    )


_PLAN_CHUNK = 1 << 22  # elements of a (plans, O, S) block of successor values gathered at once


def plan_backup(k: CompiledPOMDP, a: int, X: np.ndarray, succ: np.ndarray,
                 keep: np.ndarray | None = None) -> np.ndarray:
    """Values of plans that play ``a``, then continue as plan ``succ[i, o]`` after o.

    ``out[i] = R[:, a] + gamma * T[a] @ sum_o Z[a][:, o] * X[succ[i, o]]`` (n, S), for plan
    values ``X`` (M, S) and successors ``succ`` (n, O); ``keep`` (n, O) bool, optional, drops
    the terms of the observations where it is False. In memory-bounded chunks.
    """
    n, S, O = succ.shape[0], k.n_states, k.n_observations
    out = np.empty((n, S))
    step = max(1, _PLAN_CHUNK // max(1, O * S))
    for lo in range(0, n, step):
        V = X[succ[lo : lo + step]]  # (c, O, S)
        if keep is not None:
            V *= keep[lo : lo + step, :, None]
        W = np.einsum("ios,so->is", V, k.Z[a])
        out[lo : lo + step] = k.R[:, a][None, :] + k.gamma * np.asarray(k.T[a] @ W.T).T
    return out


def require_discounted(k: CompiledPOMDP, what: str) -> None:
    if not k.gamma < 1.0:
        raise ValueError(
            f"{what} is an infinite-horizon method and needs gamma < 1, got gamma={k.gamma}; "
            "for an undiscounted problem use solve(..., horizon=H)"
        )

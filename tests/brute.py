"""Independent brute-force references for the tabular tests (dense numpy, no samdp solver code)."""

from __future__ import annotations

import itertools

import numpy as np


def dense_model(mdp) -> tuple[np.ndarray, np.ndarray]:
    """(P (S, A, S), R (S, A)) computed straight from the constructor inputs."""
    if mdp.is_sparse:
        P = mdp.transitions.toarray().reshape(mdp.n_states, mdp.n_actions, -1)
    else:
        P = np.asarray(mdp.transitions)
    R = np.asarray(mdp.rewards, dtype=float)
    if R.ndim == 3:
        R = (P * R).sum(axis=2)
    return P, R


def values_of_effective_policies(P, R, gamma, pis) -> np.ndarray:
    """Exact values for a batch of stochastic policies pis (K, S, A) -> (K, S)."""
    S = P.shape[0]
    P_pi = np.einsum("ksa,sat->kst", pis, P)
    r_pi = np.einsum("ksa,sa->ks", pis, R)
    return np.linalg.solve(np.eye(S)[None] - gamma * P_pi, r_pi[..., None])[..., 0]


def all_deterministic(n_states: int, choices) -> np.ndarray:
    """All deterministic maps s -> choices[s] as an int array (K, S)."""
    return np.array(list(itertools.product(*[list(c) for c in choices])), dtype=np.int64).reshape(
        -1, n_states
    )


def one_hot(det: np.ndarray, n: int) -> np.ndarray:
    """(K, S) int -> (K, S, n) one-hot."""
    out = np.zeros(det.shape + (n,))
    np.put_along_axis(out, det[..., None], 1.0, axis=-1)
    return out


def brute_optimal_values(mdp) -> np.ndarray:
    """max over all deterministic policies of V_pi, componentwise (= V*)."""
    P, R = dense_model(mdp)
    S, A = R.shape
    pols = all_deterministic(S, [range(A)] * S)
    return values_of_effective_policies(P, R, mdp.gamma, one_hot(pols, A)).max(axis=0)


def brute_attacked_values(samdp, policy_matrix: np.ndarray) -> np.ndarray:
    """Agent values (K, S) under every deterministic adversary inside B(s)."""
    P, R = dense_model(samdp.mdp)
    S = samdp.n_states
    advs = all_deterministic(S, [np.flatnonzero(samdp.allowed[s]) for s in range(S)])
    nus = one_hot(advs, S)  # (K, S, S)
    pis = nus @ policy_matrix  # effective policies
    return values_of_effective_policies(P, R, samdp.mdp.gamma, pis)


def pomdp_horizon_value(pomdp, H: int) -> float:
    """Optimal H-step discounted value at b0 of a TabularPOMDP by full enumeration of the belief
    tree (dense numpy, recursion over actions and observations; no solver code)."""
    T = pomdp.transitions_dense()  # (S, A, S)
    Z = pomdp.observations_dense()  # (S, A, O)
    R = np.asarray(pomdp.R)
    g = pomdp.gamma

    def V(b, h):
        if h == 0:
            return 0.0
        best = -np.inf
        for a in range(pomdp.n_actions):
            q = b @ R[:, a]
            pred = b @ T[:, a, :]
            for o in range(pomdp.n_observations):
                un = pred * Z[:, a, o]
                p = un.sum()
                if p > 0:
                    q += g * p * V(un / p, h - 1)
            best = max(best, q)
        return best

    return V(np.asarray(pomdp.initial_belief, float), H)


def pomdp_value_interval(pomdp, H: int) -> tuple[float, float]:
    """[V_H + gamma^H Rmin/(1-gamma), V_H + gamma^H Rmax/(1-gamma)]: contains V*(b0)."""
    vh = pomdp_horizon_value(pomdp, H)
    R = np.asarray(pomdp.R)
    tail = pomdp.gamma**H / (1 - pomdp.gamma)
    return vh + tail * R.min(), vh + tail * R.max()


def lemma2_horizon_value(samdp, nu: np.ndarray, b0: np.ndarray, H: int) -> float:
    """Optimal H-step value of the agent against a fixed adversary ``nu`` (S, S) in SA-MDP timing
    (observe the shown state, then act), by enumerating the belief tree over true states straight
    from the SA-MDP's P, R and nu (no POMDP, no solver code)."""
    P, R = dense_model(samdp.mdp)
    g = samdp.mdp.gamma
    S, A = R.shape

    def V(b, h):
        if h == 0:
            return 0.0
        total = 0.0
        for shown in range(S):
            un = b * nu[:, shown]
            p = un.sum()
            if p <= 0:
                continue
            post = un / p
            total += p * max(post @ R[:, a] + g * V(post @ P[:, a, :], h - 1) for a in range(A))
        return total

    return V(np.asarray(b0, float), H)


def lemma2_value_interval(samdp, nu: np.ndarray, b0: np.ndarray, H: int) -> tuple[float, float]:
    """An interval that contains the optimal Lemma-2 value: the H-step value plus the range of
    the discounted tail ``gamma^H [Rmin, Rmax] / (1 - gamma)``."""
    vh = lemma2_horizon_value(samdp, nu, b0, H)
    _, R = dense_model(samdp.mdp)
    tail = samdp.mdp.gamma**H / (1 - samdp.mdp.gamma)
    return vh + tail * R.min(), vh + tail * R.max()

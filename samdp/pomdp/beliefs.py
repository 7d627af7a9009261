"""Belief sets: simulated belief steps and Perseus's random-walk collection."""

from __future__ import annotations

import numpy as np

from .alphas import next_beliefs
from .compiled import CompiledPOMDP, compile_pomdp

__all__ = ["collect_beliefs", "step_beliefs"]


def step_beliefs(
    k: CompiledPOMDP, B: np.ndarray, actions: np.ndarray, rng: np.random.Generator
) -> np.ndarray:
    """One simulated step from each belief (rows of B) with the given actions; sampled o."""
    n = B.shape[0]
    BT, p = next_beliefs(k, B)
    ar = np.arange(n)
    pa = p[ar, actions]  # (n, O)
    tot = pa.sum(axis=1, keepdims=True)
    pa = pa / np.where(tot > 0, tot, 1.0)
    u = rng.random((n, 1))
    o = np.minimum((pa.cumsum(axis=1) < u).sum(axis=1), k.n_observations - 1)
    nb = BT[actions, :, ar] * k.Z[actions, :, o]
    z = nb.sum(axis=1, keepdims=True)
    return nb / np.where(z > 0, z, 1.0)


def collect_beliefs(
    pomdp, n: int, seed: int = 0, reset_prob: float = 0.05, policy: np.ndarray | None = None
) -> np.ndarray:
    """Beliefs reached by random walks from the initial belief (Perseus's belief-set collection).

    Walks restart at ``initial_belief`` with probability ``reset_prob`` per step. Actions are
    uniform, or drawn from ``policy`` (A,) weights.

    Returns
    -------
    ndarray (n, S), deduplicated to 1e-9 (so possibly fewer rows), the initial belief first.
    """
    k = compile_pomdp(pomdp)
    rng = np.random.default_rng(seed)
    width = 32
    cur = np.repeat(k.b0[None], width, axis=0)
    out = [k.b0[None]]
    total = 1
    while total < n:
        acts = (
            rng.integers(k.n_actions, size=width)
            if policy is None
            else rng.choice(k.n_actions, size=width, p=policy)
        )
        cur = step_beliefs(k, cur, acts, rng)
        reset = rng.random(width) < reset_prob
        cur[reset] = k.b0
        out.append(cur.copy())
        total += width
    B = np.concatenate(out)[:n]
    _, keep = np.unique(np.round(B, 9), axis=0, return_index=True)
    keep.sort()
    return B[keep]

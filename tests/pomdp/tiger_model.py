"""Tiger (Kaelbling, Littman & Cassandra 1998, the model of ``tiger.95.POMDP``), the one copy the
POMDP tests and ``record_frozen.py`` build it from."""

from __future__ import annotations

import numpy as np

from samdp.pomdp.model import TabularPOMDP

NAMES = dict(state_names=["tiger-left", "tiger-right"],
             action_names=["listen", "open-left", "open-right"],
             observation_names=["tiger-left", "tiger-right"])


def tiger(gamma: float = 0.95, *, named: bool = False, **overrides) -> TabularPOMDP:
    """Tiger with discount ``gamma`` from the uniform belief; ``named``: with the file's state,
    action and observation names; ``overrides``: other :class:`TabularPOMDP` arguments (e.g.
    malformed ``transitions`` for a validation test)."""
    S, A, O = 2, 3, 2
    T = np.zeros((S, A, S))
    Z = np.zeros((S, A, O))
    R = np.zeros((S, A))
    T[:, 0, :] = np.eye(2)  # listening leaves the tiger where it is
    T[:, 1:, :] = 0.5  # opening a door resets the problem
    Z[:, 0, :] = [[0.85, 0.15], [0.15, 0.85]]
    Z[:, 1:, :] = 0.5
    R[:, 0] = -1
    R[:, 1] = [-100, 10]
    R[:, 2] = [10, -100]
    args = dict(transitions=T, observations=Z, rewards=R, gamma=gamma,
                initial_belief=np.array([0.5, 0.5]), **(NAMES if named else {}))
    args.update(overrides)
    return TabularPOMDP(**args)

"""``random``: uniform noise in the l_inf ball (ATLA paper's "Random" attack)."""

from __future__ import annotations

import numpy as np

from samdp.deep.attacks.attack_registry import AttackEntry, BuildContext, register_attack
from samdp.deep.attacks.protocol import BaseAttack

__all__ = ["RandomAttack"]


class RandomAttack(BaseAttack):
    """``s_hat = s + u``, ``u ~ U[-eps, eps]^D`` independently per step and dimension.

    Parameters
    ----------
    eps : float
        l_inf radius, normalised units.
    seed : int
        Seed of the noise (``reset(seed=...)`` reseeds).
    obs_dim : int, optional
        Checked against the observations when given.
    """

    name = "random"

    def _perturb(self, x: np.ndarray) -> np.ndarray:
        return x + self.rng.uniform(-self.eps, self.eps, size=x.shape).astype(np.float32)


def _build(ctx: BuildContext) -> RandomAttack:
    return RandomAttack(ctx.eps, ctx.seed, obs_dim=ctx.agent.obs_dim)


register_attack(AttackEntry(name="random", label="Random", build=_build, column=20))

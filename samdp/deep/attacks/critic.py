"""``critic``: descend the agent's own value function (Pattanaik et al. 2018,
https://arxiv.org/abs/1712.03632), as in the ATLA/SA-PPO reference.

From a random start ``s + U[-step, step]^D`` take ``steps`` signed-gradient steps of size ``step``
DOWN ``V(s_hat)``, projected onto the ball after each step (reference: 10 steps of ``eps / 10``).
For an LSTM agent the value net's state is the mirrored one (see :mod:`.victims`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from samdp.deep.attacks.attack_registry import AttackEntry, BuildContext, register_attack
from samdp.deep.attacks.capabilities import require
from samdp.deep.attacks.pgd import IterativeAttack, pgd_linf, pgd_linf_np, uniform
from samdp.deep.attacks.victims import AgentTarget

__all__ = ["CriticSettings", "CriticAttack"]


@dataclass(frozen=True)
class CriticSettings:
    """Settings of the critic attack.

    Attributes
    ----------
    steps : int
        Signed-gradient steps down ``V(s_hat)`` (reference: 10).
    step_eps : float or None
        Step size in normalised units; None: ``eps / steps``.
    """

    steps: int = 10
    step_eps: float | None = None


class CriticAttack(IterativeAttack):
    """Minimise ``V(s_hat)`` over the ball by PGD (see module docstring).

    Parameters
    ----------
    agent : samdp.deep.agents.agent.Agent
        The attacked agent (its value net is the critic).
    eps : float
        l_inf radius, normalised units.
    settings : CriticSettings, optional
    seed : int
    """

    name = "critic"

    def __init__(self, agent, eps: float, settings: CriticSettings | None = None,
                 seed: int = 0) -> None:
        require(agent, "critic")
        super().__init__(settings or CriticSettings(), eps, seed, AgentTarget(agent))

    def _perturb(self, x: np.ndarray) -> np.ndarray:
        st = self.step_eps
        v = self.target.np_value
        if v is not None:  # numpy fast path (MLP)
            ones = np.ones((x.shape[0], 1), np.float32)

            def grad(xa: np.ndarray) -> np.ndarray:
                _, hs = v.forward(xa)
                return v.vjp(hs, ones)

            x0 = x + self.rng.uniform(-st, st, x.shape).astype(np.float32)
            return pgd_linf_np(grad, x, self.eps, self.cfg.steps, st, x0, ascent=False)
        xt = torch.from_numpy(x)
        x0 = xt + uniform(self.gen, tuple(xt.shape), st)
        return pgd_linf(self.target.value, xt, self.eps, self.cfg.steps, st, x0,
                        ascent=False).numpy()

    def _settings(self) -> CriticSettings:
        return self.cfg


def _build(ctx: BuildContext) -> CriticAttack:
    return CriticAttack(ctx.agent, ctx.eps, ctx.settings, ctx.seed)


register_attack(AttackEntry(name="critic", label="Critic", build=_build, settings=CriticSettings,
                            needs=("value_function",),
                            column=10))

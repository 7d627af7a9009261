"""``mad``: maximal action difference (Zhang et al. 2020, SA-MDP, https://arxiv.org/abs/2003.08938).

Maximise ``sum_j ((mu_j(s_hat) - mu_j(s)) / sigma_j)^2`` over the ball, twice the KL divergence
between the Gaussian action distributions at ``s_hat`` and ``s`` (state-independent ``sigma``), with
SGLD-style signed steps as in the reference:

- start at ``s + step * sign(n)``, ``n ~ N(0, 2 * step)`` (the objective's gradient is 0 at ``s``);
- for ``i = 0 .. steps-1``: ``s_hat <- Proj(s_hat + step * sign(g + sqrt(2 step) / (i + 2) * z))``,
  ``g`` the objective's gradient, ``z ~ N(0, I)`` (noise that decays over the steps).

``sigma`` is divided by its mean (as the reference does) only for numerical scale; the maximiser is
unchanged. ``noise=False`` gives plain PGD from the same start. The same class runs MAD on any
differentiable policy (the Snooping attack runs it on an imitator, :mod:`.snooping`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from samdp.deep.attacks.attack_registry import AttackEntry, BuildContext, register_attack
from samdp.deep.attacks.capabilities import require
from samdp.deep.attacks.pgd import IterativeAttack, pgd_linf, pgd_linf_np, randn
from samdp.deep.attacks.victims import AgentTarget

__all__ = ["MADSettings", "MADAttack", "mad_objective"]


@dataclass(frozen=True)
class MADSettings:
    """Settings of MAD.

    Attributes
    ----------
    steps : int
        Signed steps up the action-difference objective (reference: 10).
    step_eps : float or None
        Step size in normalised units; None: ``eps / steps``.
    noise : bool
        SGLD noise on the gradient before the sign, decaying over the steps (reference: on);
        False: plain PGD from the same start.
    """

    steps: int = 10
    step_eps: float | None = None
    noise: bool = True


def mad_objective(mean_fn, x: torch.Tensor, sigma: torch.Tensor):
    """``x_adv -> sum(((mean_fn(x_adv) - mean_fn(x)) / sigma)^2, -1)``, shape (B,)."""
    with torch.no_grad():
        mu0 = mean_fn(x)
    sig = sigma / sigma.mean()

    def f(x_adv: torch.Tensor) -> torch.Tensor:
        return (((mean_fn(x_adv) - mu0) / sig) ** 2).sum(-1)

    return f


class MADAttack(IterativeAttack):
    """MAD (see module docstring).

    Parameters
    ----------
    agent : samdp.deep.agents.agent.Agent or None
        The attacked agent. Pass ``target`` instead to attack another policy (an imitator).
    eps : float
        l_inf radius, normalised units.
    settings : MADSettings, optional
    seed : int
    target : GradientTarget, optional
        Differentiable policy to maximise the divergence of (default: the agent's).
    """

    name = "mad"

    def __init__(self, agent, eps: float, settings: MADSettings | None = None, seed: int = 0,
                 target=None) -> None:
        if target is None:
            require(agent, "mad")
        super().__init__(settings or MADSettings(), eps, seed,
                         target if target is not None else AgentTarget(agent))

    def _perturb(self, x: np.ndarray) -> np.ndarray:
        st = self.step_eps
        m = getattr(self.target, "np_mean", None)
        if m is not None:  # numpy fast path (MLP): same algorithm, hand-written gradient
            mu0, _ = m.forward(x)
            sig = self.target.std().numpy()
            sig2 = (sig / sig.mean()) ** 2

            def grad(xa: np.ndarray) -> np.ndarray:
                mu, hs = m.forward(xa)
                return m.vjp(hs, 2.0 * (mu - mu0) / sig2)

            x0 = x + st * np.sign(self.rng.standard_normal(x.shape)).astype(np.float32)
            noise_np = None
            if self.cfg.noise:
                def noise_np(i: int) -> np.ndarray:
                    return (math.sqrt(2.0 * st) / (i + 2)
                            * self.rng.standard_normal(x.shape)).astype(np.float32)
            return pgd_linf_np(grad, x, self.eps, self.cfg.steps, st, x0, True, noise_np)
        xt = torch.from_numpy(x)
        shape = tuple(xt.shape)
        x0 = xt + st * torch.sign(randn(self.gen, shape))
        f = mad_objective(self.target.mean, xt, self.target.std())
        noise = None
        if self.cfg.noise:
            def noise(i: int) -> torch.Tensor:
                return math.sqrt(2.0 * st) / (i + 2) * randn(self.gen, shape)
        return pgd_linf(f, xt, self.eps, self.cfg.steps, st, x0, ascent=True,
                        noise=noise).numpy()

    def _settings(self) -> MADSettings:
        return self.cfg


def _build(ctx: BuildContext) -> MADAttack:
    return MADAttack(ctx.agent, ctx.eps, ctx.settings, ctx.seed)


register_attack(AttackEntry(name="mad", label="MAD", build=_build, settings=MADSettings,
                            needs=("action_gradients",),
                            column=30))

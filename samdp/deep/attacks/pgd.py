"""Projected gradient steps in the l_inf ball, in torch (:func:`pgd_linf`) and numpy
(:func:`pgd_linf_np`), their noise and step size, and :class:`IterativeAttack`, the base of the
gradient attacks (critic, MAD)."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from samdp.deep.attacks.projection import clamp_box, linf_bounds, project_linf
from samdp.deep.attacks.protocol import BaseAttack

__all__ = ["step_size", "randn", "uniform", "pgd_linf", "pgd_linf_np", "IterativeAttack"]


def step_size(step_eps: float | None, eps: float, steps: int) -> float:
    """The step of an iterative attack: ``step_eps`` if given, else ``eps / steps`` (reference)."""
    return step_eps if step_eps is not None else eps / max(steps, 1)


def randn(gen: torch.Generator, shape: tuple[int, ...]) -> torch.Tensor:
    """Standard normal noise from ``gen`` (float32)."""
    return torch.randn(shape, generator=gen, dtype=torch.float32)


def uniform(gen: torch.Generator, shape: tuple[int, ...], r: float) -> torch.Tensor:
    """Uniform noise in ``[-r, r]`` from ``gen`` (float32)."""
    return (torch.rand(shape, generator=gen, dtype=torch.float32) * 2.0 - 1.0) * r


def pgd_linf(objective, x: torch.Tensor, eps: float, steps: int, step_size: float,
             x_init: torch.Tensor, ascent: bool = True, noise=None) -> torch.Tensor:
    """Signed-gradient steps on ``objective`` inside the l_inf ball around ``x`` (PGD, Madry et al.
    2018, https://arxiv.org/abs/1706.06083).

    Parameters
    ----------
    objective : callable
        ``x_adv (B, D) -> (B,)``; row ``b`` may depend only on row ``b`` (the sum is differentiated).
    x : Tensor, shape (B, D)
        Ball centres (clean normalised observations).
    eps, step_size : float
        Radius and step size (normalised units).
    steps : int
        Number of signed steps.
    x_init : Tensor, shape (B, D)
        Start (projected onto the ball first).
    ascent : bool
        Maximise (True) or minimise (False).
    noise : callable, optional
        ``i -> Tensor (B, D)`` added to the gradient before the sign at step ``i`` (SGLD-style).

    Returns
    -------
    Tensor, shape (B, D)
        The final iterate, inside the ball, detached.
    """
    x_adv = project_linf(x_init.detach(), x, eps)
    sgn = 1.0 if ascent else -1.0
    for i in range(int(steps)):
        x_adv = x_adv.detach().requires_grad_(True)
        with torch.enable_grad():
            obj = objective(x_adv).sum()
            (g,) = torch.autograd.grad(obj, x_adv)
        if noise is not None:
            g = g + noise(i)
        x_adv = project_linf(x_adv.detach() + sgn * step_size * torch.sign(g), x, eps)
    return x_adv.detach()


class IterativeAttack(BaseAttack):
    """A gradient attack of ``cfg.steps`` signed steps of size ``step_eps`` (critic, MAD)."""

    def __init__(self, settings: Any, eps: float, seed: int, target: Any) -> None:
        if settings.steps < 0:
            raise ValueError(f"steps must be >= 0, got {settings.steps}")
        self.cfg = settings
        super().__init__(eps, seed, obs_dim=target.obs_dim)
        self.target = target
        self.reset(1, seed)

    @property
    def step_eps(self) -> float:
        return step_size(self.cfg.step_eps, self.eps, self.cfg.steps)



def pgd_linf_np(grad_fn, x: np.ndarray, eps: float, steps: int, step_size: float,
                x_init: np.ndarray, ascent: bool = True, noise=None) -> np.ndarray:
    """Numpy twin of :func:`pgd_linf`: ``grad_fn(x_adv (B, D)) -> gradient (B, D)``.

    The box's bounds are computed (and ``eps`` checked) once, each step clamps onto them
    (:func:`~.projection.clamp_box`: :func:`~.projection.project_linf` without its per-call
    checks; a PA-AD actor runs ten steps per environment step at batch 1).
    """
    lo, hi = linf_bounds(x, eps)
    x_adv = clamp_box(np.asarray(x_init, np.float32), lo, hi)
    sgn = 1.0 if ascent else -1.0
    for i in range(int(steps)):
        g = grad_fn(x_adv)
        if noise is not None:
            g = g + noise(i)
        x_hat = (x_adv + sgn * step_size * np.sign(g)).astype(np.float32)
        x_adv = clamp_box(x_hat, lo, hi)
    return x_adv

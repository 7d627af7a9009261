"""The SGLD state-adversarial regulariser of an MLP policy in numpy, for the numpy PPO step.

:func:`samdp.deep.methods.sa_reg.sa_regularizer_sgld` on a 64-sample minibatch makes about a hundred small
torch calls per minibatch (ten signed-gradient steps, each a forward and an autograd backward of
the policy mean, then the regulariser with its graph), and their fixed per-call overhead dominates
the arithmetic, as in the PPO step itself (:mod:`samdp.deep.engine.numpy_ppo`). :func:`sgld_regularizer`
is the same computation on the numpy step's flat parameters, with the backward passes written out:

* the same random draws from the same ``torch.Generator``, in the same order (the start
  ``u ~ U[0, 1)``, then one ``xi ~ N(0, I)`` per step), so a trainer's generator stays in step with
  the torch path;
* the same search: start ``s + (2u - 1) * step``, ``steps`` steps
  ``s' <- proj(s' + step * sign(grad + n_i * xi))`` with ``n_i = sqrt(2 * step * noise) / (i + 2)``
  and ``step = eps / steps``, the best iterate per observation kept (the start included);
* the same value ``mean_b sum_j ((mu(s'_b) - mu(s_b)) / sigma)_j^2`` with the clean mean detached
  (the reference SGLD variant's ``detach_center``) and its gradient with respect to the policy's
  parameters (``log_std`` too unless ``detach_std``).

Only the floating-point evaluation order differs from the torch path (BLAS kernels, summation
order), so values and gradients agree to float32 rounding; a signed step can differ where a
gradient component is within rounding of zero (tested against the torch path).
"""

from __future__ import annotations

import numpy as np
import torch

from samdp.deep.attacks.projection import clamp_box, linf_bounds
from samdp.deep.engine.numpy_nets import (
    FlatLayers,
    flat_mlp_backward,
    flat_mlp_forward,
    flat_mlp_input_grad,
)

__all__ = ["sgld_regularizer"]

def sgld_regularizer(layers: FlatLayers, log_std: np.ndarray, obs: np.ndarray, mu0: np.ndarray,
                     eps: float, steps: int, generator: torch.Generator, *, noise: float = 1e-5,
                     g_log_std: np.ndarray | None = None) -> float:
    """SA regulariser by SGLD of a tanh-MLP policy mean; writes its parameter gradient.

    Parameters
    ----------
    layers : list of (w, b, gw, gb)
        The mean network's linear layers, ``w`` (out, in) and ``b`` (out,) float32, tanh between
        them; ``gw``, ``gb`` (same shapes) receive the gradient (overwritten).
    log_std : ndarray, shape (A,)
        The policy's log-std (a constant of the search).
    obs : ndarray, shape (B, D), float32
        Normalised observations (ball centres).
    mu0 : ndarray, shape (B, A), float32
        The policy mean at ``obs`` (detached: no gradient flows through it).
    eps : float
        l_inf radius, normalised units (>= 0).
    steps : int
        Signed-gradient steps (>= 1), each ``eps / steps`` long.
    generator : torch.Generator
        Source of the start and the noise, drawn as by :func:`samdp.deep.methods.sa_reg.sgld_max_deviation`.
    noise : float
        SGLD noise scale (>= 0).
    g_log_std : ndarray, shape (A,), optional
        Receives the gradient with respect to ``log_std`` (overwritten); None: ``log_std`` detached.

    Returns
    -------
    float
        The regulariser (mean over the batch, squared units of the policy's standard deviation).
    """
    if int(steps) != steps or steps < 1:
        raise ValueError(f"steps must be a positive integer, got {steps}")
    if not eps >= 0 or noise < 0:
        raise ValueError(f"eps and noise must be >= 0, got eps={eps}, noise={noise}")
    f32 = np.float32
    x = obs
    e = torch.tensor(eps, dtype=torch.float32)
    step_t = e / int(steps)
    step, e_np = f32(step_t.item()), f32(e.item())
    lo, hi = linf_bounds(x, e_np)
    inv_sigma = np.exp(-log_std.astype(np.float32))
    inv_sigma2 = f32(2.0) * inv_sigma

    def draw(fn) -> np.ndarray:
        return fn(x.shape, generator=generator, dtype=torch.float32).numpy()

    n = (torch.sqrt(2 * step_t * noise)
         / torch.arange(2, int(steps) + 2, dtype=torch.float32)).numpy()  # n_i, i = 0..steps-1
    u = draw(torch.rand)
    x_adv = clamp_box(x + (f32(2.0) * u - f32(1.0)) * step, lo, hi)
    best_x, best_v = x_adv, None
    for i in range(int(steps)):
        acts = flat_mlp_forward(layers, x_adv)
        z = (acts[-1] - mu0) * inv_sigma
        v = np.add.reduce(z * z, axis=1)
        if best_v is None:
            best_x, best_v = x_adv, v
        else:
            better = v > best_v
            best_x = np.where(better[:, None], x_adv, best_x)
            best_v = np.where(better, v, best_v)
        g = flat_mlp_input_grad(layers, acts, z * inv_sigma2)
        xi = draw(torch.randn)
        x_adv = clamp_box(x_adv + np.sign(g + n[i] * xi) * step, lo, hi)
    acts = flat_mlp_forward(layers, x_adv)
    z = (acts[-1] - mu0) * inv_sigma
    v = np.add.reduce(z * z, axis=1)
    better = v > best_v
    best_x = np.where(better[:, None], x_adv, best_x)
    acts = flat_mlp_forward(layers, best_x)
    z = (acts[-1] - mu0) * inv_sigma
    B = x.shape[0]
    flat_mlp_backward(layers, acts, z * (inv_sigma2 * f32(1.0 / B)))
    zz = z * z
    if g_log_std is not None:
        g_log_std[...] = np.add.reduce(zz, axis=0) * f32(-2.0 / B)
    return float(np.add.reduce(zz, axis=None)) / B

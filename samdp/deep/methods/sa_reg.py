"""The SA regulariser of SA-PPO (Zhang et al., NeurIPS 2020) and its eps ramp.

The regulariser penalises how far the policy's action distribution can move inside the l_inf
ball of observations. For Gaussian policies with a state-independent std ``sigma`` the KL between
``pi(.|s)`` and ``pi(.|s')`` is ``0.5 * sum(((mu(s') - mu(s)) / sigma)^2)``; the reference uses
(without the 0.5)

    R(theta) = E_s [ max_{|s' - s|_inf <= eps} sum_j ((mu_j(s') - mu_j(s)) / sigma_j)^2 ],

added to the PPO loss with weight kappa (SA-PPO convex: 0.1, Ant 0.003; ATLA-LSTM+SA: the preset's
``kappa``). Two ways to compute the inner max:

* :func:`sa_regularizer_convex` -- an UPPER bound, from sound bounds ``lb <= mu(s') <= ub`` over
  the ball (:mod:`samdp.deep.methods.crown`): ``max_{y in [lb, ub]} (y - mu)^2 = max((ub - mu)^2,
  (lb - mu)^2)`` per action dimension (a convex function peaks at an endpoint). MLP policies only.
* :func:`sa_regularizer_sgld` -- a LOWER estimate, from projected signed-gradient ascent with
  decaying Gaussian noise (SGLD-style, as in the reference). Works for any differentiable
  ``mean_net`` (an LSTM policy through a closure over its hidden state).

Both return a differentiable scalar (``reduction="mean"``) or per-sample values
(``reduction="none"``). Gradients flow to the mean network's parameters through ``mu(s')`` and,
unless ``detach_center=True``, through ``mu(s)``; and to ``log_std`` unless ``detach_std=True``.

Usage in a PPO minibatch update (``t`` counts updates, ``T`` their total)::

    eps_t = linear_ramp(t, T, eps_final)                 # 0 -> eps over the first 75%
    beta_t = linear_ramp(t, T, 1.0)                      # reference: IBP weight ramps 0 -> 1 too
    reg = sa_regularizer_convex(policy_net, None, obs_mb, eps_t, ibp_weight=beta_t,
                                mean=mean_mb)            # SA-PPO (convex), MLP policy
    reg = sa_regularizer_sgld(policy_net, None, obs_mb, eps_t, steps=10)   # SA-PPO (SGLD)
    reg = sa_regularizer_sgld(lambda o: lstm_policy(o, state)[0], lstm_policy.log_std, obs_seq,
                              eps_t, steps=2, best_per="sequence", mask=real)  # ATLA-LSTM + SA
    loss = ppo_loss + kappa * reg

Differences from the reference (SA_PPO ``steps.py``, ``convex_relaxation.py``), all deliberate:

* SGLD keeps the best iterate per sample (the reference returns the last one), so the estimate
  never decreases with more steps and is at least the value at its random start.
* SGLD's gradient steps use ``torch.autograd.grad`` with respect to the observations only, so they
  leave the parameters' ``.grad`` untouched (the reference calls ``backward()`` and then
  ``zero_grad()``, which would also wipe gradients accumulated before the call).
* The reference detaches ``mu(s)`` in its SGLD variant but not in its convex one; here both default
  to the full gradient (``detach_center=False``); pass ``detach_center=True`` to match its SGLD.
* The reference's convex bound mixes ``beta * IBP + (1 - beta) * CROWN-IBP`` with beta ramped
  0 -> 1 alongside eps (``robust_ppo_beta``, same schedule); here ``ibp_weight`` is that beta, to
  be ramped with :func:`linear_ramp` by the caller.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Literal

import torch
from torch import Tensor, nn

from samdp.deep.methods.crown import Method, as_layers, compute_bounds, mlp_forward

__all__ = [
    "sa_regularizer_convex",
    "sa_regularizer_sgld",
    "sgld_max_deviation",
    "SGLDResult",
    "deviation",
    "linear_ramp",
]

MeanNet = nn.Module | Sequence[nn.Module] | Callable[[Tensor], Tensor]
Reduction = Literal["mean", "none"]


def linear_ramp(step: float, total: float, final: float, fraction: float = 0.75) -> float:
    """Linear schedule from 0 to ``final`` over the first ``fraction`` of ``total`` steps.

    The reference ramps the regulariser's eps (and its IBP weight) this way over the first 75% of
    training (``robust_ppo_eps_scheduler_opts = "start=1,length=732"`` of 976 iterations).

    Parameters
    ----------
    step : float
        Current step (iterations or minibatch updates, the caller's unit), >= 0.
    total : float
        Total number of steps, > 0.
    final : float
        Value reached at ``step = fraction * total`` and kept afterwards.
    fraction : float in (0, 1]
        Fraction of training spent ramping.

    Returns
    -------
    float
        ``final * min(1, step / (fraction * total))``.
    """
    if not total > 0:
        raise ValueError(f"total must be positive, got {total}")
    if not 0 < fraction <= 1:
        raise ValueError(f"fraction must lie in (0, 1], got {fraction}")
    if step < 0:
        raise ValueError(f"step must be non-negative, got {step}")
    return float(final) * min(1.0, float(step) / (fraction * float(total)))


def _sigma(mean_net: object, log_std: Tensor | None, detach: bool) -> Tensor:
    if log_std is None:
        log_std = getattr(mean_net, "log_std", None)
        if not isinstance(log_std, Tensor):
            raise ValueError("log_std is None and mean_net has no log_std tensor attribute")
    sigma = torch.exp(log_std)
    return sigma.detach() if detach else sigma


def _reduce(v: Tensor, reduction: Reduction) -> Tensor:
    if reduction == "mean":
        return v.mean()
    if reduction == "none":
        return v
    raise ValueError(f"reduction must be 'mean' or 'none', got {reduction!r}")


def deviation(mu_hat: Tensor, mu: Tensor, sigma: Tensor) -> Tensor:
    """``sum_j ((mu_hat_j - mu_j) / sigma_j)^2`` over the last (action) axis, shape (...)."""
    z = (mu_hat - mu) / sigma
    return (z * z).sum(-1)


def sa_regularizer_convex(mean_net: nn.Module | Sequence[nn.Module], log_std: Tensor | None,
                          obs_norm: Tensor, eps: float | Tensor, *,
                          method: Method = "crown-ibp", ibp_weight: float = 0.0,
                          mean: Tensor | None = None, detach_center: bool = False,
                          detach_std: bool = False, reduction: Reduction = "mean") -> Tensor:
    """Upper bound of the SA regulariser from convex-relaxation bounds of the policy mean.

    Parameters
    ----------
    mean_net : MLP accepted by :func:`samdp.deep.methods.crown.as_layers`
        The policy-mean network (e.g. ``MLPPolicyNet`` or its ``mean_net`` Sequential).
    log_std : Tensor, shape (k,) or (B, k), or None
        Log-std of the Gaussian policy; None takes ``mean_net.log_std``.
    obs_norm : Tensor, shape (B, d)
        Normalised observations (ball centres).
    eps : float or Tensor of shape (), (B,), (1, d) or (B, d)
        l_inf radius in normalised units (ramped by the caller, see :func:`linear_ramp`).
    method : {"ibp", "crown-ibp", "crown"}
        Bound algorithm (reference: CROWN-IBP mixed with IBP).
    ibp_weight : float in [0, 1]
        Weight of IBP in the convex mix of bounds (the reference's beta).
    mean : Tensor, shape (B, k), optional
        ``mu(obs_norm)`` if already computed (e.g. by the PPO loss); else computed here.
    detach_center, detach_std : bool
        Stop gradients through ``mu(s)`` / through ``log_std``.
    reduction : {"mean", "none"}
        Mean over the batch (scalar) or per-sample values (B,).

    Returns
    -------
    Tensor
        Scalar (or (B,)) ``>= max_{s' in ball} sum(((mu(s') - mu(s)) / sigma)^2)``; 0 at eps = 0.
    """
    sigma = _sigma(mean_net, log_std, detach_std)
    b = compute_bounds(mean_net, obs_norm, eps, method=method, ibp_weight=ibp_weight)
    mu = mlp_forward(mean_net, obs_norm) if mean is None else mean
    if mu.shape != b.lower.shape:
        raise ValueError(f"mean has shape {tuple(mu.shape)}, expected {tuple(b.lower.shape)}")
    if detach_center:
        mu = mu.detach()
    worst = torch.maximum((b.upper - mu).square(), (b.lower - mu).square())
    return _reduce((worst / sigma.square()).sum(-1), reduction)


@dataclass(frozen=True)
class SGLDResult:
    """Outcome of the SGLD inner maximisation.

    Attributes
    ----------
    obs_adv : Tensor, shape (..., d)
        Perturbed observations (detached), inside the ball.
    value : Tensor, shape (...)
        Objective ``sum(((mu(obs_adv) - mu(obs)) / sigma)^2)`` at ``obs_adv`` (detached).
    output : Tensor or None
        With ``output_graph``: ``mu(obs_adv)`` with its graph to the network's parameters, when
        ``obs_adv`` is the last iterate everywhere (else None: the best iterate is an earlier one
        somewhere, whose forward was not kept).
    """

    obs_adv: Tensor
    value: Tensor
    output: Tensor | None = None


def _mean_fn(mean_net: MeanNet) -> Callable[[Tensor], Tensor]:
    """A callable for the policy mean: lists run their layers, modules and callables are called.

    A module whose class does not define ``forward`` (a bare container) runs the MLP found in it
    by :func:`samdp.deep.methods.crown.as_layers`.
    """
    if isinstance(mean_net, list | tuple | nn.ModuleList) or (
            isinstance(mean_net, nn.Module) and type(mean_net).forward is nn.Module.forward):
        layers = as_layers(mean_net)

        def f(x: Tensor) -> Tensor:
            for m in layers:
                x = m(x)
            return x

        return f
    if callable(mean_net):
        return mean_net
    raise TypeError(f"mean_net must be a module, a list of modules or a callable, got "
                    f"{type(mean_net).__name__}")


def _eps_like(eps: float | Tensor, x: Tensor) -> Tensor:
    """eps as a tensor broadcastable to ``x`` (..., d).

    A 1-d eps whose length is ``x.shape[0]`` is one radius per sample (as in
    :func:`samdp.deep.methods.crown.linf_box`); other shapes must broadcast to ``x``.
    """
    e = torch.as_tensor(eps, dtype=x.dtype, device=x.device)
    if e.dim() == 1 and x.dim() >= 2 and e.shape[0] == x.shape[0]:
        e = e.reshape((-1,) + (1,) * (x.dim() - 1))
    try:
        torch.broadcast_shapes(e.shape, x.shape)
    except RuntimeError as err:
        raise ValueError(f"eps of shape {tuple(e.shape)} does not broadcast to observations "
                         f"{tuple(x.shape)}") from err
    with torch.no_grad():
        if bool(torch.isnan(e).any()) or bool((e < 0).any()):
            raise ValueError("eps must be non-negative and not NaN")
    return e.detach()


def sgld_max_deviation(mean_net: MeanNet, log_std: Tensor | None, obs_norm: Tensor,
                       eps: float | Tensor, steps: int = 10,
                       step_size: float | Tensor | None = None, noise: float = 1e-5, *,
                       generator: torch.Generator | None = None, keep_best: bool = True,
                       init: Literal["small", "uniform"] = "small",
                       best_per: Literal["element", "sequence"] = "element",
                       mean: Tensor | None = None, mask: Tensor | None = None,
                       output_graph: bool = False) -> SGLDResult:
    """Approximate ``argmax_{s' in ball} sum(((mu(s') - mu(s)) / sigma)^2)`` by SGLD.

    From a random start (``init="small"``: ``s + U[-step_size, step_size]``, near the reference's
    ``s + step_size * sign(noise)``; ``init="uniform"``: ``s + U[-eps, eps]``), take ``steps`` signed
    steps ``s' <- proj(s' + step_size * sign(grad + n_i * xi))`` with ``xi ~ N(0, I)`` and noise
    ``n_i = sqrt(2 * step_size * noise) / (i + 2)`` decaying as in the reference (its "beta" =
    ``noise`` = 1e-5), projecting onto the ball with
    :func:`samdp.deep.attacks.projection.project_linf` after every step (the same kind of loop as
    the MAD attack, :mod:`samdp.deep.attacks.mad`).

    Parameters
    ----------
    mean_net : module, list of modules, or any callable ``(..., d) -> (..., k)``
        Policy mean on normalised observations: a list runs its layers; a module is called (so
        ``MLPPolicyNet`` works); for an LSTM policy pass a closure, e.g.
        ``lambda o: net(o, state)[0]``.
    log_std : Tensor, shape (k,), or None
        Log-std (None takes ``mean_net.log_std``); treated as a constant here.
    obs_norm : Tensor, shape (..., d)
        Normalised observations.
    eps : float or Tensor
        l_inf radius: a scalar, (B,) per sample (B = ``obs_norm.shape[0]``, this reading wins
        when B = d), or any shape broadcastable to ``obs_norm``.
    steps : int
        Number of gradient steps (reference: 10 for SA-PPO SGLD, 2 for ATLA-LSTM+SA); 0 returns the
        random start.
    step_size : float or Tensor, optional
        Step length; default ``eps / steps``.
    noise : float
        SGLD noise scale (inverse temperature of the reference), >= 0.
    generator : torch.Generator, optional
        Source of the random start and noise (for determinism).
    keep_best : bool
        Return the best iterate per sample (including the start) instead of the last one.
    init : {"small", "uniform"}
        Random start. With ``init="uniform"`` and ``keep_best`` the result is never below the
        objective at the uniform random perturbation ``s + eps * (2 * torch.rand(obs.shape,
        generator=g) - 1)`` drawn first from the same generator state (the random attack's
        draw), by construction. With the default small start this holds in distribution only
        (measured on a 4-16-16-2 tanh net, eps 0.05-0.3: below one random point for 0.3-0.6% of
        states, mean 2.3x the best of 8 random points; 0% on an 11-64-64-3 policy).
    best_per : {"element", "sequence"}
        What ``keep_best`` selects over. "element": each observation independently (right for
        memoryless policies). "sequence": one iterate per leading index, on the value summed
        over the other axes -- use it for a recurrent ``mean_net`` on ``(B, T, d)``, where the
        value at one step depends on the perturbations of the earlier steps, so mixing iterates
        across a sequence would not reproduce the recorded values.
    mean : Tensor, optional
        ``mu(obs_norm)`` if already known.
    mask : Tensor of bool, shape ``obs_norm.shape[:-1]``, optional
        The real observations; the others (padding of a batch of sequences) are not states: they
        keep radius 0 (not perturbed), and the objective -- the keep-best score, the sum whose
        gradient the signed steps follow, and the returned value (0 there) -- counts real
        observations only. ``mean_net``'s outputs on masked-out slots are never read.
    output_graph : bool
        Evaluate the objective at the last iterate with gradients enabled and return that
        forward's output (:attr:`SGLDResult.output`) when the last iterate is the result
        everywhere, so that a caller differentiating ``mu`` at the result can reuse it instead of
        running the network again. The same values either way.

    Returns
    -------
    SGLDResult
        Detached perturbed observations and their objective values.

    Notes
    -----
    Random draws from ``generator``, in this order: the start ``u ~ U[0, 1)``, then one
    ``xi ~ N(0, I)`` per step (``steps`` draws). Each has the shape of ``obs_norm``, or with a
    ``mask`` shape ``(R, d)`` for the ``R`` real observations in row-major order (``obs_norm[mask]``
    order), so that padding changes no draw.
    """
    if int(steps) != steps or steps < 0:
        raise ValueError(f"steps must be a non-negative integer, got {steps}")
    if noise < 0:
        raise ValueError(f"noise must be non-negative, got {noise}")
    if init not in ("small", "uniform"):
        raise ValueError(f"init must be 'small' or 'uniform', got {init!r}")
    if best_per not in ("element", "sequence"):
        raise ValueError(f"best_per must be 'element' or 'sequence', got {best_per!r}")
    # imported here, not at module level: samdp.deep.attacks imports most of samdp.deep (PPO for
    # the learned adversary), which may import this module
    from samdp.deep.attacks.projection import project_linf

    f = _mean_fn(mean_net)
    x = obs_norm.detach()
    e = _eps_like(eps, x)
    step = e / max(int(steps), 1) if step_size is None else _eps_like(step_size, x)
    real = _check_mask(mask, x)
    if real is not None:  # padding: radius 0
        e, step = (t * real.unsqueeze(-1).to(x.dtype) for t in (e, step))
    sigma = _sigma(mean_net, log_std, detach=True)
    with torch.no_grad():
        mu0 = (f(x) if mean is None else mean).detach()

    def objective(o: Tensor) -> Tensor:
        v = deviation(f(o), mu0, sigma)
        return v if real is None else torch.where(real, v, torch.zeros_like(v))

    def draw(fn: Callable[..., Tensor]) -> Tensor:
        if real is None:
            return fn(x.shape, generator=generator, dtype=x.dtype, device=x.device)
        out = torch.zeros_like(x)
        out[real] = fn((int(real.sum()), x.shape[-1]), generator=generator, dtype=x.dtype,
                       device=x.device)
        return out

    with torch.no_grad():
        u = draw(torch.rand)
        x_adv = project_linf(x + (2 * u - 1) * (step if init == "small" else e), x, e)
    per_seq = best_per == "sequence"
    best_x, best_v = x_adv, None
    for i in range(int(steps)):
        x_req = x_adv.detach().requires_grad_(True)
        with torch.enable_grad():
            v = objective(x_req)
            (g,) = torch.autograd.grad(v.sum(), x_req)
        v = v.detach()
        if best_v is None or not keep_best:
            best_x, best_v = x_req.detach(), v
        else:
            best_x, best_v = _keep_better(best_x, best_v, x_req.detach(), v, per_seq)
        with torch.no_grad():
            n_i = torch.sqrt(2 * step * noise) / (i + 2)
            xi = draw(torch.randn)
            x_adv = project_linf(x_req.detach() + torch.sign(g + n_i * xi) * step, x, e)
    out_last = None
    if output_graph:  # the last forward, kept for the caller's gradient (same values)
        with torch.enable_grad():
            out_last = f(x_adv)
        with torch.no_grad():
            v = deviation(out_last.detach(), mu0, sigma)
            if real is not None:
                v = torch.where(real, v, torch.zeros_like(v))
    else:
        with torch.no_grad():
            v = objective(x_adv)
    if best_v is None or not keep_best:
        return SGLDResult(x_adv, v, out_last)
    better = _better(best_v, v, per_seq)
    if out_last is not None and not bool(better.all()):
        out_last = None  # an earlier iterate wins somewhere: its forward was not kept
    return SGLDResult(torch.where(better.unsqueeze(-1), x_adv, best_x),
                      torch.where(better, v, best_v), out_last)


def _check_mask(mask: Tensor | None, x: Tensor) -> Tensor | None:
    """``mask`` checked as a bool tensor of shape ``x.shape[:-1]`` with a real element."""
    if mask is None:
        return None
    if mask.dtype != torch.bool or tuple(mask.shape) != tuple(x.shape[:-1]):
        raise ValueError(f"mask must be a bool tensor of shape {tuple(x.shape[:-1])} (the "
                         f"observations without their last axis), got {mask.dtype} of shape "
                         f"{tuple(mask.shape)}")
    if not bool(mask.any()):
        raise ValueError("mask marks no real observation")
    return mask


def _better(best_v: Tensor, v: Tensor, per_sequence: bool) -> Tensor:
    """Where the new values ``v`` beat ``best_v``: elementwise, or (per_sequence) per leading
    index on the summed value, expanded to ``v``'s shape."""
    if per_sequence and v.dim() > 1:
        score_new = v.reshape(v.shape[0], -1).sum(1)
        score_old = best_v.reshape(v.shape[0], -1).sum(1)
        better = (score_new > score_old).reshape((-1,) + (1,) * (v.dim() - 1))
        return better.expand_as(v)
    return v > best_v


def _keep_better(best_x: Tensor, best_v: Tensor, x: Tensor, v: Tensor,
                 per_sequence: bool) -> tuple[Tensor, Tensor]:
    """Elementwise (or, per_sequence, per leading index on the summed value) best iterate."""
    better = _better(best_v, v, per_sequence)
    return torch.where(better.unsqueeze(-1), x, best_x), torch.where(better, v, best_v)


def sa_regularizer_sgld(mean_net: MeanNet, log_std: Tensor | None, obs_norm: Tensor,
                        eps: float | Tensor, steps: int = 10,
                        step_size: float | Tensor | None = None, noise: float = 1e-5, *,
                        generator: torch.Generator | None = None, keep_best: bool = True,
                        init: Literal["small", "uniform"] = "small",
                        best_per: Literal["element", "sequence"] = "element",
                        mean: Tensor | None = None, detach_center: bool = False,
                        detach_std: bool = False, reduction: Reduction = "mean",
                        mask: Tensor | None = None, reuse_forward: bool = False) -> Tensor:
    """SA regulariser with the inner max approximated by SGLD (a lower estimate of the max).

    The perturbed observations come from :func:`sgld_max_deviation` (no gradient through the
    search, by Danskin's theorem the gradient at the maximiser is the gradient of the max); the
    returned value is ``sum(((mu(s') - mu(s)) / sigma)^2)`` recomputed at them with gradients.

    Parameters
    ----------
    mean_net, log_std, obs_norm, eps, steps, step_size, noise, generator, keep_best, init, best_per
        As in :func:`sgld_max_deviation`.
    mean : Tensor, optional
        ``mu(obs_norm)`` with its graph (e.g. from the PPO loss); else computed here.
    detach_center, detach_std : bool
        Stop gradients through ``mu(s)`` / ``log_std`` (reference SGLD: ``detach_center=True``).
    reduction : {"mean", "none"}
        Mean over all leading axes (scalar) or per-observation values (shape ``obs_norm[..., 0]``);
        with a ``mask``, the mean over the real observations, and 0 on the others.
    mask : Tensor of bool, optional
        The real observations, as in :func:`sgld_max_deviation` (padding is not a state: it is
        neither perturbed nor counted).
    reuse_forward : bool
        Take ``mu(s')`` with its graph from the search's last forward where the last iterate is
        the maximiser everywhere (``output_graph`` of :func:`sgld_max_deviation`), instead of a
        forward of its own: one network pass fewer, the same values and gradients.

    Returns
    -------
    Tensor
        The regulariser, differentiable with respect to the network's parameters.
    """
    f = _mean_fn(mean_net)
    mu = f(obs_norm) if mean is None else mean
    res = sgld_max_deviation(mean_net, log_std, obs_norm, eps, steps, step_size, noise,
                             generator=generator, keep_best=keep_best, init=init,
                             best_per=best_per, mean=mu.detach(), mask=mask,
                             output_graph=reuse_forward)
    if detach_center:
        mu = mu.detach()
    sigma = _sigma(mean_net, log_std, detach_std)
    out = f(res.obs_adv) if res.output is None else res.output
    if mask is None:
        return _reduce(deviation(out, mu, sigma), reduction)
    v = deviation(out[mask], mu[mask], sigma)  # real observations only, (R,)
    if reduction == "none":
        return torch.zeros(mask.shape, dtype=v.dtype, device=v.device).masked_scatter(mask, v)
    return _reduce(v, reduction)

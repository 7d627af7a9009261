"""PPO's minibatch step for the MLP networks in numpy: forward, hand-written backward and Adam.

At batch 64 the two 64-64 tanh networks cost a few microseconds of arithmetic per layer, while each
torch call (forward op, autograd node, optimiser kernel) costs several microseconds of fixed
overhead; numpy's per-call overhead is a fraction of that. :class:`NumpyMLPStep` computes exactly
the losses of :meth:`samdp.deep.engine.ppo.PPOTrainer._losses` (clipped surrogate with per-minibatch
advantage normalisation, entropy bonus, optionally clipped value loss), their gradients by
backpropagation written out by hand, optional per-network gradient-norm clipping as
``torch.nn.utils.clip_grad_norm_``, and the update of ``torch.optim.Adam`` (two parameter groups with
their own learning rates), all in float32 on one flat parameter vector.

It is the same algorithm as the torch path; only the floating-point evaluation order differs
(BLAS kernels, summation order, fused vs. unfused Adam), so results agree to float32 rounding
(tested against autograd and against a full torch update).

The torch modules and the optimiser remain the training state: :meth:`NumpyMLPStep.load` copies
parameters and Adam moments in before an update, :meth:`NumpyMLPStep.store` writes them back.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from samdp.deep.engine.numpy_nets import flat_mlp_backward, flat_mlp_forward

__all__ = ["LossSettings", "NumpyMLPStep", "adam_state_in", "adam_state_out"]

_LOG_2PI = math.log(2.0 * math.pi)
_sum = np.add.reduce  # ndarray.sum without the Python-level wrapper (axis 0 by default)


@dataclass(frozen=True)
class LossSettings:
    """The PPO loss and optimiser settings the numpy step needs (from a :class:`PPOConfig`)."""

    clip_eps: float
    clip_value: bool
    value_clip_eps: float
    entropy_coef: float
    normalize_advantages: bool
    max_grad_norm: float
    adam_eps: float
    betas: tuple[float, float] = (0.9, 0.999)


def _linears(net: nn.Module) -> list[nn.Linear]:
    return [m for m in net.modules() if isinstance(m, nn.Linear)]


class NumpyMLPStep:
    """One PPO minibatch step of an MLP policy/value pair, in numpy.

    Parameters
    ----------
    policy_net : MLPPolicyNet
        Tanh MLP mean and a ``log_std`` parameter (see :mod:`samdp.deep.engine.networks`).
    value_net : MLPValueNet
        Tanh MLP with one output.
    optimizer : torch.optim.Adam
        The trainer's optimiser: group 0 the policy's parameters, group 1 the value net's.
    settings : LossSettings
        Loss and Adam settings.

    Notes
    -----
    Layout of the flat vector: the policy's parameters in ``policy_net.parameters()`` order, then
    the value net's; ``P`` entries belong to the policy.
    """

    def __init__(self, policy_net: nn.Module, value_net: nn.Module,
                 optimizer: torch.optim.Optimizer, settings: LossSettings) -> None:
        self.s = settings
        self.optimizer = optimizer
        self.params = [p for g in optimizer.param_groups for p in g["params"]]
        pol_ids = {id(p) for p in policy_net.parameters()}
        if [id(p) for p in optimizer.param_groups[0]["params"]] != [id(p) for p in
                                                                    policy_net.parameters()]:
            raise ValueError("optimizer group 0 must hold the policy's parameters in order")
        sizes = [p.numel() for p in self.params]
        self.offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
        n = int(self.offsets[-1])
        self.P = int(sum(p.numel() for p in self.params if id(p) in pol_ids))
        self.theta = np.zeros(n, np.float32)
        self.grad = np.zeros(n, np.float32)
        self.m = np.zeros(n, np.float32)
        self.v = np.zeros(n, np.float32)
        self.t = 0
        views = {id(p): (self.theta[o:o + p.numel()].reshape(p.shape),
                         self.grad[o:o + p.numel()].reshape(p.shape))
                 for p, o in zip(self.params, self.offsets[:-1], strict=True)}

        def layers(net):
            return [(views[id(m.weight)][0], views[id(m.bias)][0], views[id(m.weight)][1],
                     views[id(m.bias)][1]) for m in _linears(net)]

        self.pol_layers = layers(policy_net)
        self.val_layers = layers(value_net)
        self.log_std, self.g_log_std = views[id(policy_net.log_std)]
        self._pol_linear_ids = [(id(m.weight), id(m.bias)) for m in _linears(policy_net)]
        self._log_std_id = id(policy_net.log_std)
        self._torch_views = [p.detach().numpy().reshape(-1) for p in self.params]

    def policy_views(self, grad: np.ndarray) -> tuple[list[tuple[np.ndarray, ...]], np.ndarray]:
        """The policy's layers ``(w, b, gw, gb)`` with their gradients viewed in ``grad`` instead of
        the step's own gradient, and the ``log_std`` gradient's view in it.

        Parameters
        ----------
        grad : ndarray, shape (P,), float32
            A flat policy-gradient buffer in the layout of the first ``P`` entries of
            :attr:`theta` (``policy_net.parameters()`` order).
        """
        if grad.shape != (self.P,) or grad.dtype != np.float32:
            raise ValueError(f"grad must be a float32 array of shape ({self.P},), got "
                             f"{grad.dtype} {grad.shape}")
        by_id = {id(p): (self.theta[o:o + p.numel()].reshape(p.shape),
                         grad[o:o + p.numel()].reshape(p.shape))
                 for p, o in zip(self.params, self.offsets[:-1], strict=True) if o < self.P}
        layers = [(by_id[w][0], by_id[b][0], by_id[w][1], by_id[b][1])
                  for w, b in self._pol_linear_ids]
        return layers, by_id[self._log_std_id][1]

    # -- state in and out ---------------------------------------------------------------------
    def load(self) -> None:
        """Copy the torch parameters and the optimiser's Adam moments into the flat arrays."""
        for p, o, tv in zip(self.params, self.offsets[:-1], self._torch_views, strict=True):
            self.theta[o:o + p.numel()] = tv
        self.t = adam_state_in(self.optimizer, self.params, self.offsets, self.m, self.v)

    def store(self) -> None:
        """Write parameters and Adam moments back into the torch modules and optimiser."""
        self.store_params()
        adam_state_out(self.optimizer, self.params, self.offsets, self.m, self.v, self.t)

    def store_params(self) -> None:
        """Write only the parameters back into the torch modules."""
        for p, o, tv in zip(self.params, self.offsets[:-1], self._torch_views, strict=True):
            tv[:] = self.theta[o:o + p.numel()]

    # -- forward / backward -------------------------------------------------------------------
    _forward = staticmethod(flat_mlp_forward)
    _backward = staticmethod(flat_mlp_backward)

    def mean(self, obs: np.ndarray) -> np.ndarray:
        """Policy mean ``(B, act_dim)`` of normalised ``obs (B, obs_dim)`` at the flat parameters."""
        return self._forward(self.pol_layers, obs)[-1]

    def loss_and_grad(self, obs: np.ndarray, act: np.ndarray, old_logp: np.ndarray,
                      adv: np.ndarray, old_v: np.ndarray, ret: np.ndarray,
                      extra_grad=None, want_stats: bool = False) -> dict[str, float]:
        """PPO losses on one minibatch; writes their gradient into ``self.grad``.

        Parameters
        ----------
        obs (B, D), act (B, A), old_logp (B,), adv (B,), old_v (B,), ret (B,) : ndarray float32
            The minibatch.
        extra_grad : callable, optional
            ``extra_grad(mean (B, A)) -> (d_mean (B, A), d_theta (P,), value)``, each part None
            or an array: an extra policy loss evaluated elsewhere (SA-PPO's regulariser in torch),
            its gradient through the clean mean and its direct gradient w.r.t. the policy's part
            of the flat vector; both are added to the PPO gradient.
        want_stats : bool
            Also return the diagnostics of ``_losses`` (approx_kl, clip_frac, ratio_dev) and the
            loss values.
        """
        s = self.s
        B = obs.shape[0]
        pa = self._forward(self.pol_layers, obs)
        va = self._forward(self.val_layers, obs)
        mean, v = pa[-1], va[-1][:, 0]
        ls = self.log_std
        inv_std = np.exp(-ls)
        z = (act - mean) * inv_std
        logp = np.float32(-0.5) * _sum(z * z, axis=1) - (_sum(ls) + np.float32(0.5 * _LOG_2PI
                                                                            * act.shape[-1]))
        log_ratio = logp - old_logp
        ratio = np.exp(log_ratio)
        if s.normalize_advantages and B > 1:  # torch's unbiased std
            c = adv - _sum(adv) * np.float32(1.0 / B)
            adv = c / (np.float32(math.sqrt(float(np.dot(c, c)) / (B - 1))) + np.float32(1e-8))
        lo, hi = np.float32(1.0 - s.clip_eps), np.float32(1.0 + s.clip_eps)
        surr1 = ratio * adv
        surr2 = np.minimum(np.maximum(ratio, lo), hi) * adv
        # torch's min/max send the gradient to the selected branch, half to each at a tie; the
        # clamped branch passes it only inside the clip range
        inside = ((ratio >= lo) & (ratio <= hi)).astype(np.float32)
        w1 = (surr1 < surr2) + np.float32(0.5) * (surr1 == surr2)
        d_ratio = (w1 + (1.0 - w1) * inside) * adv * np.float32(-1.0 / B)
        d_logp = d_ratio * ratio                                  # (B,)
        # logp = -0.5 sum z^2 - sum log_std: dz = -z d_logp; d_mean = -dz inv_std
        d_mean = (d_logp[:, None] * z) * inv_std                  # (B, A)
        g_ls = _sum(d_logp[:, None] * (z * z)) - _sum(d_logp) - np.float32(s.entropy_coef)
        if s.clip_value:
            dv_raw = v - old_v
            v_clip = old_v + np.minimum(np.maximum(dv_raw, np.float32(-s.value_clip_eps)),
                                        np.float32(s.value_clip_eps))
            e1, e2 = (v - ret) ** 2, (v_clip - ret) ** 2
            v_in = ((dv_raw >= -s.value_clip_eps) & (dv_raw <= s.value_clip_eps)).astype(np.float32)
            w1 = (e1 > e2) + np.float32(0.5) * (e1 == e2)
            d_v = (w1 * (v - ret) + (1.0 - w1) * v_in * (v_clip - ret)) * np.float32(1.0 / B)
            v_loss = 0.5 * np.maximum(e1, e2).mean()
        else:
            d_v = (v - ret) * np.float32(1.0 / B)
            v_loss = 0.5 * ((v - ret) ** 2).mean()
        extra_val, g_extra = None, None
        if extra_grad is not None:
            dm_extra, g_extra, extra_val = extra_grad(mean)
            if dm_extra is not None:
                d_mean = d_mean + dm_extra
        self._backward(self.pol_layers, pa, d_mean)
        self._backward(self.val_layers, va, d_v[:, None])
        self.g_log_std[...] = g_ls
        if g_extra is not None:
            self.grad[:self.P] += g_extra
        if not want_stats:
            return {}
        pg = -np.minimum(surr1, surr2).mean()
        ent = float((ls + 0.5 * (1.0 + _LOG_2PI)).sum())
        r1 = ratio - 1.0
        out = {"pg_loss": float(pg), "v_loss": float(v_loss), "entropy": ent,
               "approx_kl": float((r1 - log_ratio).mean()),
               "clip_frac": float((np.abs(r1) > s.clip_eps).mean()),
               "ratio_dev": float(np.abs(r1).max())}
        if extra_val is not None:
            out["extra"] = float(extra_val)
        return out

    # -- optimiser ----------------------------------------------------------------------------
    def _clip_grads(self) -> None:
        mx = self.s.max_grad_norm
        for k in (slice(0, self.P), slice(self.P, None)):
            g = self.grad[k]
            norm = float(np.sqrt(np.dot(g, g)))
            coef = mx / (norm + 1e-6)
            if coef < 1.0:
                g *= np.float32(coef)

    def adam_step(self, lr_policy: float, lr_value: float) -> None:
        """``torch.optim.Adam`` on the flat vector (group learning rates ``lr_policy``, ``lr_value``)."""
        if self.s.max_grad_norm > 0:
            self._clip_grads()
        b1, b2 = self.s.betas
        self.t += 1
        g, m, v = self.grad, self.m, self.v
        m += (g - m) * np.float32(1.0 - b1)
        v *= np.float32(b2)
        v += (g * g) * np.float32(1.0 - b2)
        bc1 = 1.0 - b1 ** self.t
        bc2_sqrt = math.sqrt(1.0 - b2 ** self.t)
        denom = np.sqrt(v)
        denom /= np.float32(bc2_sqrt)
        denom += np.float32(self.s.adam_eps)
        upd = m / denom
        self.theta[:self.P] -= upd[:self.P] * np.float32(lr_policy / bc1)
        self.theta[self.P:] -= upd[self.P:] * np.float32(lr_value / bc1)


def adam_state_in(optimizer: torch.optim.Optimizer, params: list[torch.Tensor],
                  offsets: list[int], m: np.ndarray, v: np.ndarray) -> int:
    """Copy ``optimizer``'s Adam moments of ``params`` into the flat arrays ``m``, ``v``
    (parameter ``i`` at ``offsets[i]:offsets[i] + numel``; zeros before the first step) and
    return the common step count; ``ValueError`` when the parameters' counts differ."""
    steps = set()
    for p, o in zip(params, offsets[:-1], strict=True):
        k = slice(o, o + p.numel())
        st = optimizer.state.get(p)
        m[k] = st["exp_avg"].reshape(-1).numpy() if st else 0.0
        v[k] = st["exp_avg_sq"].reshape(-1).numpy() if st else 0.0
        steps.add(int(float(st["step"])) if st else 0)
    if len(steps) != 1:
        raise ValueError(f"Adam step counts differ between parameters: {sorted(steps)}")
    return steps.pop()


def adam_state_out(optimizer: torch.optim.Optimizer, params: list[torch.Tensor],
                   offsets: list[int], m: np.ndarray, v: np.ndarray, t: int) -> None:
    """The inverse of :func:`adam_state_in`: the flat moments and step count ``t`` into
    ``optimizer``'s state (created where the optimiser has not stepped yet)."""
    for p, o in zip(params, offsets[:-1], strict=True):
        k = slice(o, o + p.numel())
        st = optimizer.state.setdefault(p, {})
        if not st:
            st["step"] = torch.tensor(0.0)
            st["exp_avg"] = torch.zeros_like(p, memory_format=torch.preserve_format)
            st["exp_avg_sq"] = torch.zeros_like(p, memory_format=torch.preserve_format)
        st["step"].fill_(float(t))
        st["exp_avg"].view(-1).copy_(torch.from_numpy(m[k]))
        st["exp_avg_sq"].view(-1).copy_(torch.from_numpy(v[k]))

"""PPO's update of the MLP networks, for :class:`samdp.deep.engine.ppo.PPOTrainer`: GAE targets
from a rollout, then epochs of minibatch steps, in numpy (:mod:`samdp.deep.engine.numpy_ppo`, the
default) or by autograd (the reference it is tested against, ``update_backend = "torch"``)."""

from __future__ import annotations

import numpy as np
import torch

from samdp.deep.engine.networks import gaussian_log_prob
from samdp.deep.engine.numpy_ppo import LossSettings, NumpyMLPStep
from samdp.deep.engine.rollout import RolloutBuffer, compute_gae

__all__ = ["MLPUpdate"]


class MLPUpdate:
    """The MLP update of :class:`~samdp.deep.engine.ppo.PPOTrainer` (a mixin: it reads the
    trainer's ``config``, networks, ``optimizer``, ``rng``, ``_losses``, ``_step``,
    ``_wants_stats`` and ``_update_stats``)."""

    def extra_policy_loss(self, obs: torch.Tensor, mean: torch.Tensor) -> torch.Tensor | None:
        """Extra loss on a minibatch (SA-PPO's regulariser); None for PPO."""
        return None


    def _prepare_mlp(self, buf: RolloutBuffer) -> dict[str, torch.Tensor]:
        T, N = buf.r_t.shape
        obs = torch.from_numpy(buf.obs.reshape(T * N, -1))
        act = torch.from_numpy(buf.act.reshape(T * N, -1))
        with torch.no_grad():
            v = self.value_net(obs)
            v_next = self.value_net(torch.from_numpy(buf.next_obs.reshape(T * N, -1)))
            old_logp = gaussian_log_prob(act, self.policy_net(obs), self.policy_net.log_std)
        adv, ret = compute_gae(buf.r_t, v.numpy().reshape(T, N), v_next.numpy().reshape(T, N),
                               buf.terminated_t, buf.done_t, self.config.gamma,
                               self.config.gae_lambda)
        return {"obs": obs, "act": act, "old_logp": old_logp, "old_v": v,
                "adv": torch.from_numpy(adv.reshape(-1)), "ret": torch.from_numpy(ret.reshape(-1))}

    def _update_mlp(self, buf: RolloutBuffer) -> dict[str, float]:
        if self.update_backend == "numpy":
            return self._update_mlp_numpy(buf)
        if self.update_backend != "torch":
            raise ValueError(f"update_backend must be 'numpy' or 'torch', got {self.update_backend!r}")
        return self._update_mlp_torch(buf)

    def _numpy_step(self) -> NumpyMLPStep:
        if self._np_step is None:
            cfg = self.config
            self._np_step = NumpyMLPStep(
                self.policy_net, self.value_net, self.optimizer,
                LossSettings(clip_eps=cfg.clip_eps, clip_value=cfg.clip_value,
                             value_clip_eps=cfg.value_clip_eps, entropy_coef=cfg.entropy_coef,
                             normalize_advantages=cfg.normalize_advantages,
                             max_grad_norm=cfg.max_grad_norm, adam_eps=cfg.adam_eps,
                             betas=tuple(self.optimizer.param_groups[0]["betas"])))
        return self._np_step

    def _extra_grad_fn(self, obs: np.ndarray, step: NumpyMLPStep):
        """The :meth:`extra_policy_loss` hook for the numpy step: evaluated in torch at the current
        parameters, returned as gradients (see :meth:`NumpyMLPStep.loss_and_grad`)."""
        params = list(self.policy_net.parameters())

        def f(mean: np.ndarray):
            step.store_params()
            mean_t = torch.from_numpy(mean).requires_grad_(True)
            extra = self.extra_policy_loss(torch.from_numpy(obs), mean_t)
            if extra is None:
                return None, None, None
            grads = torch.autograd.grad(extra, [mean_t, *params], allow_unused=True)
            flat = np.concatenate([np.zeros(p.numel(), np.float32) if g is None
                                   else g.reshape(-1).numpy() for p, g in zip(params, grads[1:],
                                                                              strict=True)])
            dm = None if grads[0] is None else grads[0].numpy()
            return dm, flat, float(extra.detach())

        return f

    def _update_mlp_numpy(self, buf: RolloutBuffer) -> dict[str, float]:
        """:meth:`_update_mlp_torch` with the minibatch step in numpy (same minibatches, same
        order, same losses; float32 rounding aside)."""
        cfg = self.config
        d = self._prepare_mlp(buf)
        B, D = d["obs"].shape
        A = d["act"].shape[1]
        data = np.concatenate([d["obs"].numpy(), d["act"].numpy(),
                               np.stack([d[k].numpy() for k in ("old_logp", "adv", "old_v", "ret")],
                                        axis=1)], axis=1)
        step = self._numpy_step()
        step.load()
        hook = type(self).extra_policy_loss is not MLPUpdate.extra_policy_loss
        lr_p, lr_v = (g["lr"] for g in self.optimizer.param_groups)
        first: dict[str, float] = {}
        st: dict[str, float] = {}
        for epoch in range(cfg.epochs):
            perm = self.rng.permutation(B)
            for k, mb in enumerate(np.array_split(perm, cfg.num_minibatches)):
                x = data[mb]
                obs = np.ascontiguousarray(x[:, :D])
                want = self._wants_stats(epoch, k, cfg.num_minibatches)
                st = step.loss_and_grad(obs, x[:, D:D + A], x[:, D + A], x[:, D + A + 1],
                                        x[:, D + A + 2], x[:, D + A + 3],
                                        extra_grad=self._extra_grad_fn(obs, step) if hook else None,
                                        want_stats=want)
                step.adam_step(lr_p, lr_v)
                if epoch == 0 and k == 0:
                    first = st
        step.store()
        return self._update_stats(first, st)

    def _update_mlp_torch(self, buf: RolloutBuffer) -> dict[str, float]:
        """The autograd reference of the MLP update (``update_backend = "torch"``)."""
        cfg = self.config
        d = self._prepare_mlp(buf)
        B = d["obs"].shape[0]
        first: dict[str, float] = {}
        st: dict[str, float] = {}
        for epoch in range(cfg.epochs):
            perm = torch.from_numpy(self.rng.permutation(B))
            for k, mb in enumerate(torch.tensor_split(perm, cfg.num_minibatches)):
                obs = d["obs"][mb]
                mean = self.policy_net(obs)
                v = self.value_net(obs)
                pg, vl, ent, st = self._losses(
                    mean, self.policy_net.log_std, d["act"][mb], d["old_logp"][mb], d["adv"][mb],
                    v, d["old_v"][mb], d["ret"][mb],
                    want_stats=self._wants_stats(epoch, k, cfg.num_minibatches))
                self._step(pg + vl - cfg.entropy_coef * ent, self.extra_policy_loss(obs, mean))
                if epoch == 0 and k == 0:
                    first = st
        return self._update_stats(first, st)

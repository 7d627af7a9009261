"""WocaR-PPO (Liang et al., NeurIPS 2022, "Efficient adversarial training without attacking:
worst-case-aware robust reinforcement learning").

Instead of training against a learned attacker, the agent learns a worst-attack critic and
prefers actions whose value under the worst attack is high. Three parts, on top of PPO (MLP policies only):

1. A worst-attack critic ``Q_w(s, a)`` (:class:`WorstCaseQNet`), trained by TD on each batch
   (MSE, ``wocar_q_epochs`` epochs, its own Adam) toward

       y = r + gamma * (1 - terminated) * Q_w_target(s', a~'),
       a~' = argmin_{a in A_eps(s')} Q_w(s', a),

   where ``A_eps(s')`` is the box of policy means the agent can output when its observation moves
   in the l_inf ball of radius ``eps`` around ``s'`` (sound bounds of the policy network by
   :func:`samdp.deep.methods.crown.compute_bounds`; IBP at radius 0.01 by default, as the released
   code: :class:`WocaRConfig`), and the argmin is approximated by
   signed-gradient PGD inside the box (:func:`worst_action`). ``Q_w_target`` is a Polyak copy
   (``tau`` per gradient step). Time-limit truncations bootstrap from the true final observation
   (the rollout's ``next_obs``); only termination stops the bootstrap, as in the PPO core.
2. The policy's advantage is mixed with the worst-attack value: ``A~ = z(A_GAE) + w_t *
   z(Q_w_target(s, a))`` (:func:`mix_advantages`, ``z`` standardises over the batch), with
   ``w_t`` ramped linearly from 0 (:meth:`WocaRTrainer.wocar_weight`).
3. The SA state-smoothness regulariser of SA-PPO (:class:`samdp.deep.methods.sa_ppo.SARegularizerMixin`,
   SGLD by default, as the released code).

Rewards are PPO's scaled rewards, so ``Q_w`` is in the same units as the value network.

Implementation choices (not stated by the paper; the released code's are in the presets'
``_comment``):

* ``Q_w`` is trained before the policy update of the same iteration, on that iteration's batch,
  and the advantage mix uses the updated ``Q_w_target``.
* ``a~'`` is recomputed once per ``Q_w`` epoch for the whole batch with the online ``Q_w`` at the
  start of the epoch (not per minibatch): the same maths up to the within-epoch drift of ``Q_w``,
  with ``1 / num_minibatches`` of the PGD passes, each on the whole batch.
* PGD starts at the box centre and returns whichever of its last iterate and the centre has the
  lower ``Q_w``, so ``Q_w(s', a~') <= Q_w(s', centre)`` always.
* With ``normalize_advantages`` PPO re-standardises ``A~`` per minibatch (a positive rescaling and
  a near-zero shift of the batch-standardised mix).
* ``Q_w`` has the value network's architecture (tanh MLP, widths ``hidden``) on ``[s, a]`` and a
  constant learning rate.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

from samdp.deep.attacks.pgd import pgd_linf, pgd_linf_np
from samdp.deep.engine.networks import MLPValueNet
from samdp.deep.engine.numpy_nets import NumpyMLP, flat_mlp_backward, flat_mlp_forward
from samdp.deep.engine.numpy_ppo import adam_state_in, adam_state_out
from samdp.deep.engine.ppo import PPOTrainer
from samdp.deep.engine.rollout import RolloutBuffer
from samdp.deep.methods.crown import BOUND_METHODS, Bounds, Method, compute_bounds
from samdp.deep.methods.sa_ppo import RobustPPOConfig, SARegularizerMixin
from samdp.deep.methods.sa_reg import linear_ramp

__all__ = ["WocaRConfig", "WocaRTrainer", "WorstCaseQNet", "action_box", "worst_action",
           "worst_case_td_target", "mix_advantages", "polyak_update"]

QFn = Callable[[Tensor, Tensor], Tensor]


@dataclass(frozen=True)
class WocaRConfig(RobustPPOConfig):
    """:class:`samdp.deep.methods.sa_ppo.RobustPPOConfig` plus the worst-attack critic and its mix.

    Defaults follow the released Hopper configuration (SGLD SA regulariser with ``kappa = 0.1``
    and 10 steps; critic learning rate 4e-4, 10 epochs, ``tau`` 0.001; 50 PGD steps; weight ramped
    to 0.8; the box by IBP at observation radius 0.01, which the released training call
    hard-codes). The paper defines the box at the attack's radius: ``wocar_eps=-1`` (with
    ``wocar_bound="crown"``, nearly tight there) gives that; on Hopper-v5 it trained worse
    (``bench/RESULTS.md``, "WocaR-PPO's action box"), and at eps 0.15 its boxes span more than
    the action range.

    Attributes
    ----------
    wocar_eps : float
        l_inf radius of the observation ball whose policy-output box ``Q_w`` is minimised over, in
        normalised-observation units (default 0.01, the released code's). Negative:
        :attr:`attack_eps` (the paper's definition).
    wocar_bound : str
        Bound algorithm of the box: "ibp" (default, the released code's; at radius 0.01 about as
        wide as CROWN at the attack's 0.075 on Hopper policies, several times the sampled output
        range, ``bench/wocar_boxes.py``), "crown-ibp" or "crown" (nearly tight).
    wocar_weight : float
        Final weight ``w`` of the standardised worst-attack value in the advantage (>= 0).
    wocar_ramp_fraction : float
        Fraction of the iterations over which ``w`` ramps linearly from 0, in (0, 1].
    wocar_q_lr : float
        Adam learning rate of ``Q_w`` (constant).
    wocar_q_epochs : int
        TD epochs of ``Q_w`` over each batch (minibatches: ``num_minibatches``).
    wocar_q_tau : float
        Polyak rate of the target critic per gradient step, in (0, 1].
    wocar_pgd_steps : int
        Signed-gradient steps of the inner minimisation, each ``(upper - lower) / steps`` long.
    """

    kappa: float = 0.1
    sa_method: str = "sgld"
    sa_sgld_steps: int = 10
    wocar_eps: float = 0.01
    wocar_bound: str = "ibp"
    wocar_weight: float = 0.8
    wocar_ramp_fraction: float = 1.0
    wocar_q_lr: float = 4e-4
    wocar_q_epochs: int = 10
    wocar_q_tau: float = 0.001
    wocar_pgd_steps: int = 50

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.network != "mlp":
            raise ValueError(f"wocar-ppo bounds MLP policies only (network='mlp'), got "
                             f"network={self.network!r}")
        if not math.isfinite(self.wocar_eps):
            raise ValueError(f"wocar_eps must be finite (negative: eps), got {self.wocar_eps}")
        if self.wocar_bound not in BOUND_METHODS:
            raise ValueError(f"wocar_bound must be one of {BOUND_METHODS}, got {self.wocar_bound!r}")
        if not (self.wocar_weight >= 0 and math.isfinite(self.wocar_weight)):
            raise ValueError(f"wocar_weight must be a finite weight >= 0, got {self.wocar_weight}")
        if not 0 < self.wocar_ramp_fraction <= 1:
            raise ValueError(f"wocar_ramp_fraction must lie in (0, 1], got "
                             f"{self.wocar_ramp_fraction}")
        if not self.wocar_q_lr > 0:
            raise ValueError(f"wocar_q_lr must be > 0, got {self.wocar_q_lr}")
        if self.wocar_q_epochs < 1 or self.wocar_pgd_steps < 1:
            raise ValueError(f"wocar_q_epochs and wocar_pgd_steps must be >= 1, got "
                             f"{self.wocar_q_epochs}, {self.wocar_pgd_steps}")
        if not 0 < self.wocar_q_tau <= 1:
            raise ValueError(f"wocar_q_tau must lie in (0, 1], got {self.wocar_q_tau}")

    @property
    def box_eps(self) -> float:
        """Radius of the critic's observation ball (``wocar_eps``, or :attr:`attack_eps`)."""
        return float(self.wocar_eps) if self.wocar_eps >= 0 else self.attack_eps


class WorstCaseQNet(nn.Module):
    """``Q_w(s, a)``: a tanh MLP (:class:`samdp.deep.engine.networks.MLPValueNet`) on ``[s, a]``.

    Parameters
    ----------
    obs_dim, act_dim : int
        Observation and action dimensions.
    hidden : sequence of int
        Hidden widths.
    """

    def __init__(self, obs_dim: int, act_dim: int, hidden: tuple[int, ...] = (64, 64)) -> None:
        super().__init__()
        self.obs_dim, self.act_dim = int(obs_dim), int(act_dim)
        self.body = MLPValueNet(self.obs_dim + self.act_dim, hidden)

    def forward(self, obs: Tensor, act: Tensor) -> Tensor:
        """``Q_w`` of normalised ``obs (B, D)`` and actions ``act (B, A)``: shape (B,)."""
        return self.body(torch.cat([obs, act], dim=-1))


def action_box(policy_net: nn.Module, obs: Tensor, eps: float,
               method: Method = "crown") -> Bounds:
    """Box of policy means over the l_inf ball of radius ``eps`` around each row of ``obs``.

    Parameters
    ----------
    policy_net : MLP policy (see :func:`samdp.deep.methods.crown.as_layers`)
    obs : Tensor, shape (B, D)
        Normalised observations (ball centres).
    eps : float
        Radius, normalised units.
    method : {"ibp", "crown-ibp", "crown"}
        Bound algorithm.

    Returns
    -------
    Bounds
        Detached ``lower <= mu(s~) <= upper`` of shape (B, A) for every ``|s~ - obs|_inf <= eps``.
    """
    with torch.no_grad():
        b = compute_bounds(policy_net, obs, eps, method=method)
    return Bounds(b.lower.detach(), b.upper.detach())


def worst_action(q_fn: QFn, obs: Tensor, box: Bounds, steps: int = 50,
                 numpy: bool | None = None) -> Tensor:
    """Approximate ``argmin_{a in box} q_fn(obs, a)`` by signed-gradient PGD.

    ``steps`` steps of length ``(upper - lower) / steps`` per action dimension from the box centre
    (:func:`samdp.deep.attacks.pgd.pgd_linf` in descent mode, the box being the l_inf ball of
    per-dimension radius ``(upper - lower) / 2`` around its centre); returns the last iterate or
    the centre, whichever has the lower ``q_fn``. On a :class:`WorstCaseQNet` the steps run in
    float32 numpy on a copy of its weights (:func:`samdp.deep.attacks.pgd.pgd_linf_np`, the
    observations' part of the first layer computed once): the same algorithm, faster
    (``bench/RESULTS.md``; ``numpy=False`` forces autograd, ``True`` requires the numpy path).

    Parameters
    ----------
    q_fn : callable
        ``(obs (B, D), act (B, A)) -> (B,)``; row ``b`` may depend on row ``b`` only. Its parameters'
        ``.grad`` are left untouched.
    obs : Tensor, shape (B, D)
        Observations.
    box : Bounds
        Action box, (B, A).
    steps : int
        Number of PGD steps (>= 1).

    Returns
    -------
    Tensor, shape (B, A)
        Detached actions inside the box with ``q_fn(obs, a) <= q_fn(obs, box.center)``.
    """
    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    if numpy is None:
        numpy = isinstance(q_fn, WorstCaseQNet)
    elif numpy and not isinstance(q_fn, WorstCaseQNet):
        raise TypeError(f"the numpy path needs a WorstCaseQNet, got {type(q_fn).__name__}")
    obs = obs.detach()
    centre, radius = box.center.detach(), (0.5 * box.width).detach()
    if numpy:
        grad = _action_grad_np(q_fn, obs.numpy())  # type: ignore[arg-type]
        c, rad = centre.numpy(), radius.numpy()
        a = torch.from_numpy(pgd_linf_np(grad, c, rad, steps, 2.0 * rad / steps, c,
                                         ascent=False))
    else:
        a = pgd_linf(lambda act: q_fn(obs, act), centre, radius, steps, 2.0 * radius / steps,
                     centre, ascent=False)
    lo, hi = box.lower.detach(), box.upper.detach()
    a = torch.minimum(torch.maximum(a, lo), hi)  # centre +- radius may round outside the box
    with torch.no_grad():
        better = q_fn(obs, a) <= q_fn(obs, centre)
    return torch.where(better[:, None], a, centre)


def _action_grad_np(q_net: WorstCaseQNet, obs: np.ndarray
                    ) -> Callable[[np.ndarray], np.ndarray]:
    """``act (B, A) -> d sum_b Q_w(obs_b, act_b) / d act`` in float32 numpy (a weight copy):
    :meth:`NumpyMLP.fixed_vjp` of the critic with its first layer cut to the action's rows and
    the observations' part ``obs @ W_obs + b`` computed once, as a per-row bias."""
    mlp = NumpyMLP(q_net.body.net)
    w1, b1 = mlp.layers[0]
    d = q_net.obs_dim
    mlp.layers[0] = (w1[d:], np.asarray(obs, np.float32) @ w1[:d] + b1)
    return mlp.fixed_vjp(np.ones((len(obs), 1), np.float32))


def worst_case_td_target(q_net: QFn, q_target: QFn, next_obs: Tensor, r: Tensor,
                         terminated: Tensor, gamma: float, box: Bounds,
                         pgd_steps: int = 50) -> Tensor:
    """TD target ``r + gamma * (1 - terminated) * q_target(s', argmin_{a in box} q_net(s', a))``.

    Parameters
    ----------
    q_net, q_target : callable ``(obs, act) -> (B,)``
        Online critic (minimised by :func:`worst_action`) and target critic (evaluated).
    next_obs : Tensor, shape (B, D)
        Successor observations (the true final one where an episode was truncated).
    r : Tensor, shape (B,)
        Rewards (scaled).
    terminated : Tensor of bool, shape (B,)
        True where ``s'`` is terminal (no bootstrap).
    gamma : float
        Discount.
    box : Bounds
        Action box of each ``s'`` (:func:`action_box`), (B, A).
    pgd_steps : int
        PGD steps.

    Returns
    -------
    Tensor, shape (B,)
        Detached targets.
    """
    a = worst_action(q_net, next_obs, box, pgd_steps)
    with torch.no_grad():
        boot = q_target(next_obs, a)
        return r + gamma * (~terminated).to(boot.dtype) * boot


def _standardise(x: Tensor) -> Tensor:
    return (x - x.mean()) / (x.std() + 1e-8) if x.numel() > 1 else x - x.mean()


def mix_advantages(adv: Tensor, q_worst: Tensor, weight: float) -> Tensor:
    """The advantage of WocaR-PPO's policy loss: ``z(adv) + weight * z(q_worst)``.

    Parameters
    ----------
    adv : Tensor, shape (B,)
        GAE advantages of the batch.
    q_worst : Tensor, shape (B,)
        Worst-attack values ``Q_w_target(s, a)`` of the same steps.
    weight : float
        Weight ``w_t`` of the worst-attack value (>= 0).

    Returns
    -------
    Tensor, shape (B,)
        ``z`` standardises over the batch (mean 0, std 1; a single element only centres).
    """
    if adv.shape != q_worst.shape:
        raise ValueError(f"adv {tuple(adv.shape)} and q_worst {tuple(q_worst.shape)} differ")
    return _standardise(adv) + float(weight) * _standardise(q_worst)


def polyak_update(target: nn.Module, source: nn.Module, tau: float) -> None:
    """``target <- (1 - tau) * target + tau * source``, parameter by parameter, in place."""
    with torch.no_grad():
        for pt, p in zip(target.parameters(), source.parameters(), strict=True):
            pt.lerp_(p, tau)


class _NumpyCriticStep:
    """The critic's TD minibatch steps in float32 numpy: the MSE loss, its gradient by hand
    (:func:`samdp.deep.engine.numpy_nets.flat_mlp_backward`), ``torch.optim.Adam``'s update and the Polyak
    step of the target (``lerp_``), on flat copies of ``q_net``, ``q_target`` and the Adam
    moments: the same steps as the torch path, float32 rounding aside (tested). :meth:`load`
    copies the torch state in, :meth:`store_params` writes the parameters back (the PGD and
    the targets read them), :meth:`store` the Adam state too.
    """

    def __init__(self, q_net: WorstCaseQNet, q_target: WorstCaseQNet,
                 optimizer: torch.optim.Optimizer, tau: float) -> None:
        self.optimizer, self.tau = optimizer, np.float32(tau)
        self.params = list(q_net.parameters())
        if [id(p) for p in optimizer.param_groups[0]["params"]] != [id(p) for p in self.params]:
            raise ValueError("the critic's optimizer must hold q_net's parameters in order")
        sizes = [p.numel() for p in self.params]
        self.offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
        n = int(self.offsets[-1])
        self.theta, self.grad = np.zeros(n, np.float32), np.zeros(n, np.float32)
        self.m, self.v = np.zeros(n, np.float32), np.zeros(n, np.float32)
        self.target = np.zeros(n, np.float32)
        self.t = 0
        views = {id(p): (self.theta[o:o + p.numel()].reshape(p.shape),
                         self.grad[o:o + p.numel()].reshape(p.shape))
                 for p, o in zip(self.params, self.offsets[:-1], strict=True)}
        linears = [m for m in q_net.body.net if isinstance(m, nn.Linear)]
        self.layers = [(views[id(m.weight)][0], views[id(m.bias)][0], views[id(m.weight)][1],
                        views[id(m.bias)][1]) for m in linears]
        self._q_views = [p.detach().numpy().reshape(-1) for p in self.params]
        self._t_views = [p.detach().numpy().reshape(-1) for p in q_target.parameters()]

    def load(self) -> None:
        """Copy the critic's and the target's parameters and the Adam state in."""
        for p, o, qv, tv in zip(self.params, self.offsets[:-1], self._q_views, self._t_views,
                                strict=True):
            k = slice(o, o + p.numel())
            self.theta[k], self.target[k] = qv, tv
        self.t = adam_state_in(self.optimizer, self.params, self.offsets, self.m, self.v)

    def store_params(self) -> None:
        """Write the critic's and the target's parameters back into the torch modules."""
        for o, qv, tv in zip(self.offsets[:-1], self._q_views, self._t_views, strict=True):
            qv[:] = self.theta[o:o + qv.size]
            tv[:] = self.target[o:o + tv.size]

    def store(self) -> None:
        """:meth:`store_params`, and the Adam moments and step count into the optimizer."""
        self.store_params()
        adam_state_out(self.optimizer, self.params, self.offsets, self.m, self.v, self.t)

    def step(self, x: np.ndarray, y: np.ndarray) -> float:
        """One TD step on the minibatch ``x = [s, a]`` ``(B, D + A)``, targets ``y`` ``(B,)``;
        returns its loss (before the step)."""
        acts = flat_mlp_forward(self.layers, x)
        diff = acts[-1][:, 0] - y
        loss = float(np.dot(diff, diff)) / len(y)
        flat_mlp_backward(self.layers, acts, (diff * np.float32(2.0 / len(y)))[:, None])
        g = self.optimizer.param_groups[0]
        b1, b2 = g["betas"]
        self.t += 1
        m, v = self.m, self.v
        m += (self.grad - m) * np.float32(1.0 - b1)
        v *= np.float32(b2)
        v += (self.grad * self.grad) * np.float32(1.0 - b2)
        denom = np.sqrt(v)
        denom /= np.float32(math.sqrt(1.0 - b2 ** self.t))
        denom += np.float32(g["eps"])
        self.theta -= (m / denom) * np.float32(g["lr"] / (1.0 - b1 ** self.t))
        self.target += (self.theta - self.target) * self.tau
        return loss


class WocaRTrainer(SARegularizerMixin, PPOTrainer):
    """WocaR-PPO: PPO + worst-attack critic in the advantage + SA regulariser (module docstring).

    Parameters
    ----------
    config : WocaRConfig

    Notes
    -----
    Each iteration's stats gain ``wocar_weight``, ``q_loss`` (TD loss of the last epoch),
    ``q_worst`` (mean ``Q_w_target(s, a)`` on the batch, scaled-reward units), ``box_width``
    (mean width of the action box) and ``wocar_s`` (seconds spent on the critic), besides the SA
    regulariser's ``sa_eps``, ``sa_beta`` and ``sa_reg``. Hooks into PPO by overriding
    ``_prepare_mlp`` (the batch tensors and advantages of the MLP update).
    """

    config_cls = WocaRConfig
    config: WocaRConfig
    #: with ``update_backend = "numpy"``: the critic's TD steps in numpy (:class:`_NumpyCriticStep`);
    #: False keeps them in torch (the reference they are tested against)
    numpy_critic = True

    def __init__(self, config: WocaRConfig) -> None:
        super().__init__(config)
        self._sa_setup()
        cfg = config
        self.q_net = WorstCaseQNet(self.obs_dim, self.act_dim, cfg.hidden)
        self.q_target = copy.deepcopy(self.q_net).requires_grad_(False)
        self.q_optimizer = torch.optim.Adam(self.q_net.parameters(), lr=cfg.wocar_q_lr,
                                            eps=cfg.adam_eps)
        self._q_rng = np.random.default_rng(int(cfg.seed) + 7_919)
        self._wocar_stats: dict[str, float] = {}
        self._np_critic: _NumpyCriticStep | None = None  # the numpy TD steps, made on first use

    def wocar_weight(self, iteration: int | None = None) -> float:
        """Weight ``w_t`` of the worst-attack value at ``iteration`` (default: the current one).

        :func:`samdp.deep.methods.sa_reg.linear_ramp` from 0 to ``wocar_weight`` over the first
        ``wocar_ramp_fraction`` of ``num_iterations``; the current iteration is the number of
        completed ones.
        """
        cfg = self.config
        i = self.iteration if iteration is None else iteration
        return linear_ramp(i, cfg.num_iterations, cfg.wocar_weight, cfg.wocar_ramp_fraction)

    def train_worst_q(self, buf: RolloutBuffer) -> dict[str, float]:
        """TD epochs of ``Q_w`` on one batch (module docstring, part 1).

        Parameters
        ----------
        buf : RolloutBuffer
            The iteration's rollout (scaled rewards, normalised observations, successors).

        Returns
        -------
        dict
            ``q_loss`` (mean TD loss of the last epoch, squared scaled-reward units) and
            ``box_width`` (mean width of the successors' action boxes, action units).
        """
        cfg = self.config
        T, N = buf.r_t.shape
        obs = torch.from_numpy(buf.obs.reshape(T * N, -1))
        act = torch.from_numpy(buf.act.reshape(T * N, -1))
        nxt = torch.from_numpy(buf.next_obs.reshape(T * N, -1))
        r = torch.from_numpy(buf.r_t.reshape(-1).astype(np.float32))
        term = torch.from_numpy(buf.terminated_t.reshape(-1))
        box = action_box(self.policy_net, nxt, cfg.box_eps, cfg.wocar_bound)
        if self.update_backend == "numpy" and self.numpy_critic:
            return self._train_worst_q_numpy(obs, act, nxt, r, term, box)
        losses: list[Tensor] = []
        for _ in range(cfg.wocar_q_epochs):
            y = worst_case_td_target(self.q_net, self.q_target, nxt, r, term, cfg.gamma, box,
                                     cfg.wocar_pgd_steps)
            perm = torch.from_numpy(self._q_rng.permutation(T * N))
            losses = []
            for mb in torch.tensor_split(perm, cfg.num_minibatches):
                loss = (self.q_net(obs[mb], act[mb]) - y[mb]).square().mean()
                self.q_optimizer.zero_grad(set_to_none=True)
                loss.backward()
                self.q_optimizer.step()
                polyak_update(self.q_target, self.q_net, cfg.wocar_q_tau)
                losses.append(loss.detach())
        return {"q_loss": float(torch.stack(losses).mean()),
                "box_width": float(box.width.mean())}

    def _train_worst_q_numpy(self, obs: Tensor, act: Tensor, nxt: Tensor, r: Tensor,
                             term: Tensor, box: Bounds) -> dict[str, float]:
        """:meth:`train_worst_q`'s epochs with the TD steps in numpy (:class:`_NumpyCriticStep`;
        the same minibatches, targets and order as the torch path)."""
        cfg = self.config
        if self._np_critic is None:
            self._np_critic = _NumpyCriticStep(self.q_net, self.q_target, self.q_optimizer,
                                               cfg.wocar_q_tau)
        crit = self._np_critic
        crit.load()
        x = np.ascontiguousarray(torch.cat([obs, act], dim=-1).numpy(), dtype=np.float32)
        losses: list[float] = []
        for _ in range(cfg.wocar_q_epochs):
            crit.store_params()  # the PGD and the target critic read the torch modules
            y = worst_case_td_target(self.q_net, self.q_target, nxt, r, term, cfg.gamma, box,
                                     cfg.wocar_pgd_steps).numpy()
            perm = torch.from_numpy(self._q_rng.permutation(len(x)))
            losses = [crit.step(x[mb], y[mb]) for mb in
                      (m.numpy() for m in torch.tensor_split(perm, cfg.num_minibatches))]
        crit.store()
        return {"q_loss": float(np.mean(np.asarray(losses, np.float32))),
                "box_width": float(box.width.mean())}

    # -- PPOTrainer hooks ---------------------------------------------------------------------
    def _prepare_mlp(self, buf: RolloutBuffer) -> dict[str, Tensor]:
        d = super()._prepare_mlp(buf)
        t0 = time.perf_counter()
        stats = self.train_worst_q(buf)
        with torch.no_grad():
            q = self.q_target(d["obs"], d["act"])
        d["adv"] = mix_advantages(d["adv"], q, self.wocar_weight())
        stats.update(q_worst=float(q.mean()), wocar_s=time.perf_counter() - t0)
        self._wocar_stats = stats
        return d

    def iterate(self) -> dict[str, float]:
        """:meth:`PPOTrainer.iterate` with the critic's and the regulariser's stats."""
        w = self.wocar_weight()
        self._wocar_stats = {}
        stats = super().iterate()
        stats.update(self._wocar_stats, wocar_weight=w)
        return stats

    def state_dict(self) -> dict[str, Any]:
        d = super().state_dict()
        d.update(self._sa_state())
        d["wocar"] = {"q": self.q_net.state_dict(), "q_target": self.q_target.state_dict(),
                      "q_optimizer": self.q_optimizer.state_dict(),
                      "q_rng": self._q_rng.bit_generator.state}
        return d

    def load_state_dict(self, d: dict[str, Any]) -> None:
        if "wocar" not in d:
            raise ValueError("checkpoint has no worst-attack critic ('wocar' entry): it was not "
                             "written by wocar-ppo")
        super().load_state_dict(d)
        self._sa_load(d)
        w = d["wocar"]
        self.q_net.load_state_dict(w["q"])
        self.q_target.load_state_dict(w["q_target"])
        self.q_optimizer.load_state_dict(w["q_optimizer"])
        self._q_rng.bit_generator.state = w["q_rng"]

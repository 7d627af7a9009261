"""SA-PPO (Zhang et al., NeurIPS 2020, https://arxiv.org/abs/2003.08938): PPO + the SA regulariser.

The policy loss gets ``kappa * R(theta)`` with

    R(theta) = E_s [ max_{|s' - s|_inf <= eps} sum_j ((mu_j(s') - mu_j(s)) / sigma_j)^2 ]

(:mod:`samdp.deep.methods.sa_reg`), the inner max either bounded from above by convex relaxation
(``sa_method="convex"``: interval + CROWN linear bounds of the policy mean over the ball, MLP
policies only; the SA-PPO method) or estimated from below by SGLD (``sa_method="sgld"``; the
regulariser of ATLA-PPO (LSTM) + SA Reg, :mod:`samdp.deep.methods.atla_ppo`).

Schedules, as in the reference (``robust_ppo_eps_scheduler_opts = "start=1,length=732"`` of 976
iterations, ``robust_ppo_beta_scheduler_opts = "same"``): the regulariser's eps ramps linearly from
0 to its final value over the first ``sa_ramp_fraction`` (75%) of the iterations, and so does the
IBP weight of the convex bound's mix (``ibp_weight * IBP + (1 - ibp_weight) * CROWN-IBP``, final
weight ``sa_beta`` = the reference's ``robust_ppo_beta`` = 1). Both follow
:func:`samdp.deep.methods.sa_reg.linear_ramp` of the iteration index (the reference also interpolates
within an iteration, per minibatch; here the value is constant within an iteration).

The mixin :class:`SARegularizerMixin` plugs into :class:`samdp.deep.engine.ppo.PPOTrainer` through its
``extra_policy_loss`` hook (MLP minibatches) and ``extra_policy_loss_seq`` hook (LSTM minibatches
of BPTT chunks, :func:`sa_regularizer_lstm`: SGLD perturbs every real step of a chunk and runs the
LSTM from the chunk's entering state, as the reference runs its LSTM over perturbed whole
sequences; the padding after an episode's end is not a state, so it is neither perturbed nor
counted, and the LSTM runs on chunks cut to their real length).

Configuration (:class:`RobustPPOConfig`, shared with ATLA and the Pattanaik baseline) adds
``eps`` (the attack / perturbation radius) and the ``kappa`` / ``sa_*`` fields to
:class:`samdp.deep.engine.config.PPOConfig`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from samdp.deep.engine.config import PPOConfig
from samdp.deep.engine.lstm_update import forward_trimmed
from samdp.deep.engine.networks import LSTMState
from samdp.deep.engine.numpy_ppo import NumpyMLPStep
from samdp.deep.engine.ppo import PPOTrainer
from samdp.deep.methods.numpy_convex import NUMPY_BOUNDS, convex_regularizer
from samdp.deep.methods.numpy_sa import sgld_regularizer
from samdp.deep.methods.sa_reg import linear_ramp, sa_regularizer_convex, sa_regularizer_sgld

__all__ = ["RobustPPOConfig", "SAPPOConfig", "SARegularizerMixin", "SAPPOTrainer",
           "SASchedule", "resolve_eps", "sa_regularizer_lstm", "SA_METHODS"]

SA_METHODS = ("convex", "sgld")


def resolve_eps(eps: float, env_id: str) -> float:
    """``eps`` itself if ``>= 0``, else the paper's radius for ``env_id`` (Hopper 0.075, ...).

    Raises ``ValueError`` for a negative ``eps`` on an environment without a default radius.
    """
    if eps >= 0:
        return float(eps)
    from samdp.deep.attacks.protocol import default_eps

    try:
        return default_eps(env_id)
    except ValueError:
        raise ValueError(f"no default perturbation radius for {env_id!r}: set eps explicitly "
                         f"(--set eps=0.1), in normalised-observation units") from None


def sa_regularizer_lstm(net: torch.nn.Module, x: torch.Tensor, state: LSTMState,
                        mean: torch.Tensor, mask: torch.Tensor, eps: float, *, steps: int,
                        generator: torch.Generator | None = None,
                        detach_std: bool = False, reuse_forward: bool = False) -> torch.Tensor:
    """SA regulariser of an LSTM policy on padded BPTT chunks, over their real steps only.

    ``E_s[max_{s' in ball} sum(((mu(s') - mu(s)) / sigma)^2)]`` with the expectation over the
    real steps (states) of the chunks: SGLD (:func:`samdp.deep.methods.sa_reg.sa_regularizer_sgld`,
    ``best_per="sequence"``, ``mask``) perturbs the real steps of a chunk together, its keep-best
    score and signed-gradient steps sum the divergence over them, and ``mu(s)`` is detached (the
    reference's SGLD). Padded slots (after an episode's end, or a rollout's) are neither perturbed
    nor counted; the LSTM being causal, they cannot change the real steps' values, so every
    forward runs the chunks in groups of similar real length cut after their longest real step
    (:func:`samdp.deep.engine.lstm_update.forward_trimmed`), with the same values on the real
    steps as the whole padded chunks.

    Parameters
    ----------
    net : LSTMPolicyNet
        ``net(o (n, L, D), LSTMState) -> (mean (n, L, A), LSTMState)``, with ``net.log_std``.
    x : Tensor, shape (M, C, D)
        Chunks of normalised observations.
    state : LSTMState
        Policy state entering each chunk, ``h``, ``c`` of shape ``(1, M, H)`` (detached).
    mean : Tensor, shape (M, C, A)
        ``mu`` along the clean chunks (read on the real steps only).
    mask : Tensor of bool, shape (M, C)
        Real steps: a prefix of each chunk, at least one in the batch.
    eps : float
        l_inf radius, normalised units.
    steps : int
        SGLD steps.
    generator : torch.Generator, optional
        Draws, in order: ``U[0, 1)`` of shape ``(R, D)`` for the random start, then
        ``N(0, 1)`` of shape ``(R, D)`` per step, ``R = mask.sum()`` real steps in row-major
        ``(chunk, step)`` order -- independent of the padding and of the grouping.
    detach_std : bool
        Stop the gradient through ``log_std``.
    reuse_forward : bool
        ``reuse_forward`` of :func:`samdp.deep.methods.sa_reg.sa_regularizer_sgld` (the same value and
        gradient, one LSTM pass fewer when the last SGLD iterate wins on every chunk).

    Returns
    -------
    Tensor
        Scalar, the mean over real steps, differentiable to ``net``'s parameters.
    """
    if mask.dim() != 2 or tuple(mask.shape) != tuple(x.shape[:2]):
        raise ValueError(f"mask must have shape {tuple(x.shape[:2])} (chunks, steps), got "
                         f"{tuple(mask.shape)}")
    if bool((mask[:, 1:] & ~mask[:, :-1]).any()):
        raise ValueError("the real steps of every chunk must be a prefix of it (padding last)")
    lengths = mask.sum(1)

    def mean_fn(o: torch.Tensor) -> torch.Tensor:
        return forward_trimmed(net, o, state, lengths)[0]

    return sa_regularizer_sgld(mean_fn, net.log_std, x, eps, steps=steps, generator=generator,
                               best_per="sequence", mean=mean, detach_center=True,
                               detach_std=detach_std, mask=mask, reuse_forward=reuse_forward)


@dataclass(frozen=True)
class RobustPPOConfig(PPOConfig):
    """PPO settings plus a perturbation radius and the SA regulariser (off by default).

    Attributes
    ----------
    eps : float
        l_inf radius of state perturbations, in normalised-observation units (attacks during
        training and the regulariser's final radius). Negative: the paper's per-environment value
        (Hopper 0.075, Walker2d 0.05, HalfCheetah 0.15, Ant 0.15; see :attr:`attack_eps`).
    kappa : float
        Weight of the SA regulariser in the policy loss (0: off). Reference: SA-PPO convex 0.1
        (Ant 0.003); ATLA-LSTM+SA Hopper 0.3, Walker2d 0.3, HalfCheetah 0.03, Ant 0.1.
    sa_method : str
        Inner maximisation: "convex" (upper bound by convex relaxation, MLP only) or "sgld"
        (lower estimate by SGLD; MLP or LSTM).
    sa_eps : float
        Final radius of the regulariser, normalised units; negative: ``eps``.
    sa_ramp_fraction : float
        Fraction of the iterations over which the regulariser's eps (and the IBP weight) ramp
        linearly from 0 to their final values (reference: 0.75).
    sa_beta : float
        Final IBP weight of the convex bound's mix with CROWN-IBP (reference ``robust_ppo_beta``
        1.0), in [0, 1].
    sa_bound : str
        Bound algorithm of the convex method: "crown-ibp" (reference), "crown" or "ibp".
    sa_sgld_steps : int
        SGLD steps of the "sgld" method (reference: 10 for SA-PPO SGLD, 2 for ATLA-LSTM+SA).
    sa_detach_std : bool
        Stop the regulariser's gradient through the policy log-std (reference
        ``robust_ppo_detach_stdev``, false).
    """

    eps: float = -1.0
    kappa: float = 0.0
    sa_method: str = "convex"
    sa_eps: float = -1.0
    sa_ramp_fraction: float = 0.75
    sa_beta: float = 1.0
    sa_bound: str = "crown-ibp"
    sa_sgld_steps: int = 10
    sa_detach_std: bool = False

    def __post_init__(self) -> None:
        super().__post_init__()
        if not math.isfinite(self.eps) or not math.isfinite(self.sa_eps):
            raise ValueError(f"eps and sa_eps must be finite, got {self.eps}, {self.sa_eps}")
        if not self.kappa >= 0 or not math.isfinite(self.kappa):
            raise ValueError(f"kappa must be a finite weight >= 0, got {self.kappa}")
        if self.sa_method not in SA_METHODS:
            raise ValueError(f"sa_method must be one of {SA_METHODS}, got {self.sa_method!r}")
        if self.sa_method == "convex" and self.network != "mlp" and self.kappa > 0:
            raise ValueError("sa_method='convex' bounds MLP policies only; use sa_method='sgld' "
                             "for network='lstm'")
        if not 0 < self.sa_ramp_fraction <= 1:
            raise ValueError(f"sa_ramp_fraction must lie in (0, 1], got {self.sa_ramp_fraction}")
        if not 0 <= self.sa_beta <= 1:
            raise ValueError(f"sa_beta must lie in [0, 1], got {self.sa_beta}")
        if self.sa_bound not in ("ibp", "crown-ibp", "crown"):
            raise ValueError(f"sa_bound must be 'ibp', 'crown-ibp' or 'crown', got "
                             f"{self.sa_bound!r}")
        if self.sa_sgld_steps < 0:
            raise ValueError(f"sa_sgld_steps must be >= 0, got {self.sa_sgld_steps}")
        if self.eps < 0 or (self.kappa > 0 and self.sa_eps < 0):
            resolve_eps(self.eps, self.env_id)  # fail here, at the door, if there is no default

    @property
    def attack_eps(self) -> float:
        """The perturbation radius in use (``eps``, or the environment's default)."""
        return resolve_eps(self.eps, self.env_id)

    @property
    def reg_eps(self) -> float:
        """Final radius of the SA regulariser (``sa_eps``, or :attr:`attack_eps`)."""
        return float(self.sa_eps) if self.sa_eps >= 0 else self.attack_eps


@dataclass(frozen=True)
class SAPPOConfig(RobustPPOConfig):
    """:class:`RobustPPOConfig` with SA-PPO's defaults: convex regulariser, ``kappa = 0.1``."""

    kappa: float = 0.1
    sa_method: str = "convex"


@dataclass(frozen=True)
class SASchedule:
    """The regulariser's settings at one iteration: ``eps`` (radius, normalised units) and
    ``ibp_weight`` (IBP's weight in the convex bound's mix)."""

    eps: float
    ibp_weight: float


class SARegularizerMixin:
    """Adds ``kappa * R(theta)`` to a :class:`PPOTrainer`'s policy loss (see module docstring).

    Use before the trainer in the bases (``class T(SARegularizerMixin, PPOTrainer)``) and call
    :meth:`_sa_setup` at the end of ``__init__``. Each iteration's stats gain the regulariser's
    schedule and values (``sa_eps``, ``sa_beta``, ``sa_kappa``, ``sa_reg``, ``sa_reg_ibp``,
    ``sa_reg_crown``; see :meth:`iterate`), which the run's ``log.csv`` records.
    """

    config: RobustPPOConfig
    policy_net: torch.nn.Module
    iteration: int
    #: the LSTM hook reads real steps only (see :attr:`PPOTrainer.seq_loss_masks_padding`)
    seq_loss_masks_padding = True
    #: True (default): the numpy update computes the regulariser in numpy (SGLD by
    #: :mod:`samdp.deep.methods.numpy_sa`, IBP / CROWN-IBP by :mod:`samdp.deep.methods.numpy_convex`); False:
    #: through torch autograd inside the numpy step (the reference it is tested against)
    numpy_regularizer = True
    #: True (default): the LSTM regulariser takes ``mu(s')`` with its graph from SGLD's last
    #: forward where the last iterate is the maximiser of every chunk (one LSTM pass fewer, the
    #: same values); False: a forward of its own at the maximiser (the reference path)
    sgld_reuse_forward = True

    def _sa_setup(self) -> None:
        self._sa_gen = torch.Generator().manual_seed(int(self.config.seed) + 4_242)
        self._sa_values: list[float] = []
        self._sa_parts: list[tuple[float, float]] = []  # convex: (IBP alone, CROWN-IBP alone)
        self._sa_np_views: tuple[Any, ...] | None = None  # numpy step -> its gradient buffer

    # -- schedule -----------------------------------------------------------------------------
    def sa_schedule(self, iteration: int | None = None) -> SASchedule:
        """The regulariser's :class:`SASchedule` at ``iteration`` (default: the current one).

        Both ramp by :func:`linear_ramp` from 0 over the first ``sa_ramp_fraction`` of
        ``num_iterations``; the current iteration is the number of completed ones.
        """
        cfg = self.config
        i = self.iteration if iteration is None else iteration
        total = cfg.num_iterations
        return SASchedule(linear_ramp(i, total, cfg.reg_eps, cfg.sa_ramp_fraction),
                          linear_ramp(i, total, cfg.sa_beta, cfg.sa_ramp_fraction))

    def _sa_active(self) -> tuple[bool, float, float]:
        sch = self.sa_schedule()
        return self.config.kappa > 0 and sch.eps > 0, sch.eps, sch.ibp_weight

    # -- the regulariser ----------------------------------------------------------------------
    def sa_regularizer(self, obs: torch.Tensor, mean: torch.Tensor | None = None,
                       eps: float | None = None, beta: float | None = None) -> torch.Tensor:
        """``R(theta)`` (without kappa) on MLP observations ``obs`` ``(B, D)``, differentiable.

        ``mean`` is ``mu(obs)`` with its graph if already computed; ``eps`` and ``beta`` default
        to the current schedule.
        """
        cfg = self.config
        sch = self.sa_schedule()
        eps = sch.eps if eps is None else eps
        beta = sch.ibp_weight if beta is None else beta
        if cfg.sa_method == "convex":
            return sa_regularizer_convex(self.policy_net, None, obs, eps, method=cfg.sa_bound,
                                         ibp_weight=beta, mean=mean,
                                         detach_std=cfg.sa_detach_std)
        # the reference's SGLD variant detaches mu(s) (get_state_kl_bound_sgld)
        return sa_regularizer_sgld(self.policy_net, None, obs, eps, steps=cfg.sa_sgld_steps,
                                   generator=self._sa_gen, mean=mean, detach_center=True,
                                   detach_std=cfg.sa_detach_std)

    def sa_regularizer_seq(self, x: torch.Tensor, state: LSTMState, mean: torch.Tensor,
                           mask: torch.Tensor, eps: float | None = None) -> torch.Tensor:
        """``R(theta)`` of an LSTM policy on BPTT chunks: :func:`sa_regularizer_lstm` with this
        trainer's policy, SGLD steps, generator and ``sa_detach_std``.

        Parameters
        ----------
        x : Tensor, shape (M, C, D)
            Chunks of (normalised) observations.
        state : LSTMState
            Policy state entering each chunk, ``(1, M, H)`` (detached).
        mean : Tensor, shape (M, C, A)
            ``mu`` along the clean chunks (read on the real steps only).
        mask : Tensor of bool, shape (M, C)
            Real steps, a prefix of each chunk (the rest is padding: not perturbed, not counted).
        eps : float, optional
            Radius; default the current schedule's.
        """
        cfg = self.config
        eps = self.sa_schedule().eps if eps is None else eps
        return sa_regularizer_lstm(self.policy_net, x, state, mean, mask, eps,
                                   steps=cfg.sa_sgld_steps, generator=self._sa_gen,
                                   detach_std=cfg.sa_detach_std,
                                   reuse_forward=self.sgld_reuse_forward)

    # -- PPOTrainer hooks ---------------------------------------------------------------------
    def extra_policy_loss(self, obs: torch.Tensor, mean: torch.Tensor) -> torch.Tensor | None:
        active, eps, beta = self._sa_active()
        if not active:
            return None
        reg = self.sa_regularizer(obs, mean, eps, beta)
        self._sa_values.append(float(reg.detach()))
        if self.config.sa_method == "convex":
            self._sa_parts.append(self._convex_parts(obs, mean, eps, beta))
        return self.config.kappa * reg

    def _convex_parts(self, obs: torch.Tensor, mean: torch.Tensor, eps: float,
                      beta: float) -> tuple[float, float]:
        """The convex regulariser by IBP alone and by the configured bound alone (NaN where the
        mix does not use it), for the log; no gradient."""
        cfg = self.config
        with torch.no_grad():
            def value(method: str) -> float:
                return float(sa_regularizer_convex(self.policy_net, None, obs, eps, method=method,
                                                   mean=mean.detach()))
            ibp = value("ibp")
            tight = value(cfg.sa_bound) if cfg.sa_bound != "ibp" and beta < 1 else math.nan
        return ibp, tight

    def _extra_grad_fn(self, obs: np.ndarray, step: NumpyMLPStep):
        """The numpy update's hook: the regulariser in numpy, the same computation as
        :meth:`extra_policy_loss` without torch's per-call overhead -- SGLD by
        :mod:`samdp.deep.methods.numpy_sa` (the same generator draws), the convex bounds (IBP, CROWN-IBP
        and their mix) by :mod:`samdp.deep.methods.numpy_convex`; full CROWN goes through torch."""
        cfg = self.config
        convex = cfg.sa_method == "convex"
        if not self.numpy_regularizer or (convex and cfg.sa_bound not in NUMPY_BOUNDS):
            return super()._extra_grad_fn(obs, step)  # type: ignore[misc]
        active, eps, beta = self._sa_active()  # constant within the iteration's update
        if not active:
            return lambda mean: (None, None, None)
        cache = self._sa_np_views
        if cache is None or cache[0] is not step:  # one buffer per numpy step, every entry
            grad = np.zeros(step.P, np.float32)   # rewritten by each call (log_std's stays 0
            cache = (step, grad, *step.policy_views(grad))  # when detached)
            self._sa_np_views = cache
        _, grad, layers, g_log_std = cache
        g_std = None if cfg.sa_detach_std else g_log_std
        kappa = np.float32(cfg.kappa)

        def f(mean: np.ndarray):
            d_mean = None
            if convex:
                reg, d_mean, parts = convex_regularizer(layers, step.log_std, obs, mean, eps,
                                                        ibp_weight=beta, method=cfg.sa_bound,
                                                        g_log_std=g_std)
                self._sa_parts.append((parts.ibp, parts.crown))
                d_mean *= kappa
            else:
                reg = sgld_regularizer(layers, step.log_std, obs, mean, eps, cfg.sa_sgld_steps,
                                       self._sa_gen, g_log_std=g_std)
            self._sa_values.append(reg)
            np.multiply(grad, kappa, out=grad)
            return d_mean, grad, cfg.kappa * reg

        return f

    def extra_policy_loss_seq(self, x: torch.Tensor, state: LSTMState, mean: torch.Tensor,
                              mask: torch.Tensor) -> torch.Tensor | None:
        active, eps, _ = self._sa_active()
        if not active:
            return None
        if self.config.sa_method != "sgld":
            raise ValueError("an LSTM policy needs sa_method='sgld'")
        reg = self.sa_regularizer_seq(x, state, mean, mask, eps)
        self._sa_values.append(float(reg.detach()))
        return self.config.kappa * reg

    def _sa_stats(self, eps: float, beta: float) -> dict[str, float]:
        """The regulariser's log entries of one iteration (see :meth:`iterate`)."""
        vals, self._sa_values = self._sa_values, []
        parts, self._sa_parts = self._sa_parts, []
        on = self.config.kappa > 0

        def mean(xs: list[float]) -> float:
            return float(np.mean(xs)) if xs and not all(map(math.isnan, xs)) else math.nan

        out = {"sa_eps": eps if on else 0.0, "sa_beta": beta if on else 0.0,
               "sa_kappa": float(self.config.kappa), "sa_reg": mean(vals)}
        if self.config.sa_method == "convex":
            out.update(sa_reg_ibp=mean([p[0] for p in parts]),
                       sa_reg_crown=mean([p[1] for p in parts]))
        return out

    def iterate(self) -> dict[str, float]:
        """:meth:`PPOTrainer.iterate`, plus the regulariser's entries: ``sa_eps`` (its radius
        this iteration, normalised units; 0 when ``kappa`` is 0), ``sa_beta`` (the IBP weight of
        the convex mix), ``sa_kappa`` (its weight in the loss; no schedule), ``sa_reg`` (its
        mean value over the iteration's minibatches, squared policy-std units; NaN while off)
        and, for the convex method only, ``sa_reg_ibp`` and ``sa_reg_crown``: the value on the same
        minibatches by IBP alone and by ``sa_bound`` alone (NaN where the mix does not compute
        it: IBP weight 1, or ``sa_bound="ibp"``)."""
        sch = self.sa_schedule()
        self._sa_values = []
        self._sa_parts = []
        stats = super().iterate()  # type: ignore[misc]
        stats.update(self._sa_stats(sch.eps, sch.ibp_weight))
        return stats

    def _sa_state(self) -> dict[str, Any]:
        return {"sa_gen": self._sa_gen.get_state()}

    def _sa_load(self, d: dict[str, Any]) -> None:
        if "sa_gen" in d:
            self._sa_gen.set_state(d["sa_gen"])


class SAPPOTrainer(SARegularizerMixin, PPOTrainer):
    """SA-PPO: PPO whose policy loss adds ``kappa`` times the SA regulariser (module docstring).

    Parameters
    ----------
    config : SAPPOConfig
    """

    config_cls = SAPPOConfig

    def __init__(self, config: SAPPOConfig) -> None:
        super().__init__(config)
        self._sa_setup()

    def state_dict(self) -> dict[str, Any]:
        d = super().state_dict()
        d.update(self._sa_state())
        return d

    def load_state_dict(self, d: dict[str, Any]) -> None:
        super().load_state_dict(d)
        self._sa_load(d)

"""``rs``: the Robust Sarsa attack (Zhang et al. 2020, SA-MDP, https://arxiv.org/abs/2003.08938).

1. Learn ``Q(s, a)`` of the FIXED agent by SARSA: a 64-64 tanh MLP on ``[s, a]``, smooth-L1 TD loss
   toward ``r_t + gamma * (1 - terminated_t) * Q(s_{t+1}, a_{t+1})``, 30 iterations of 2048 agent
   steps (10 epochs of 32 minibatches each), with a robustness regulariser
   ``reg * mean(max(ub - Q, Q - lb)^2)`` where ``[lb, ub]`` bound ``Q`` over the l_inf ball of
   radius ``sarsa_eps`` around the input (interval bound propagation,
   :func:`samdp.deep.methods.crown.compute_bounds`; ``sarsa_eps`` ramps linearly from 0 over training).
2. Attack: minimise ``Q(s, mu(s_hat))`` over ``s_hat`` in the ball by PGD (10 steps of ``eps/10``
   from a random start), ``s`` the clean state.

Reported RS result: the strongest of 30 settings, ``sarsa_eps`` in {0.02, 0.05, 0.1, 0.15, 0.2, 0.3}
x ``reg`` in {0.1, 0.3, 1, 3, 10} (:data:`RS_GRID`).

Difference from the reference (a flaw there): the reference shuffles the transitions, then pairs
``Q`` of minibatch row ``i`` with ``Q`` of row ``i + 1`` as its "successor" (``q[:-1]`` vs
``q[1:]`` of the SHUFFLED minibatch), i.e. a random other sample. Here each transition stores its
own successor ``(s_{t+1}, a_{t+1})`` (for a time-limit truncation: the true final observation and
an action sampled there, bootstrapped; for a termination: no bootstrap), and minibatches shuffle
the indices of whole transitions (:func:`td_targets`; tested).

The data come from the agent's own stochastic policy (SARSA evaluates ``pi``, and the sampled
actions cover a neighbourhood of the mean action); rewards are scaled by the running std of the
discounted return, as the reference's reward filter does.
"""

from __future__ import annotations

import itertools
from dataclasses import asdict, dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from samdp.deep.attacks.attack_registry import AttackEntry, BuildContext, register_attack
from samdp.deep.attacks.capabilities import require
from samdp.deep.attacks.pgd import pgd_linf, pgd_linf_np, step_size, uniform
from samdp.deep.attacks.protocol import BaseAttack
from samdp.deep.attacks.victims import AgentTarget
from samdp.deep.engine.networks import MLPValueNet
from samdp.deep.engine.normalize import RewardScaler
from samdp.deep.engine.numpy_nets import NumpyMLP
from samdp.deep.methods.crown import compute_bounds

__all__ = ["SarsaData", "RSSettings", "RS_GRID", "collect_sarsa_data", "td_targets",
           "minibatch_indices", "train_robust_sarsa", "RSAttack"]

RS_GRID: tuple[tuple[float, float], ...] = tuple(itertools.product(
    (0.02, 0.05, 0.1, 0.15, 0.2, 0.3), (0.1, 0.3, 1.0, 3.0, 10.0)))


@dataclass(frozen=True)
class SarsaData:
    """Transitions of the fixed agent, one row per step ``t`` (``N`` rows).

    ``s_t (N, D)`` clean normalised states; ``a_t (N, A)`` the actions taken (unclipped Gaussian
    samples); ``r_t (N,)`` scaled rewards; ``terminated_t (N,)`` whether ``s_{t+1}`` is terminal;
    ``s_next_t (N, D)`` and ``a_next_t (N, A)`` the TRUE successor state and the action taken (or,
    after a truncation or at the end of the data, sampled) there.
    """

    s_t: np.ndarray
    a_t: np.ndarray
    r_t: np.ndarray
    terminated_t: np.ndarray
    s_next_t: np.ndarray
    a_next_t: np.ndarray

    def __len__(self) -> int:
        return int(self.r_t.shape[0])

    def slice(self, lo: int, hi: int) -> SarsaData:
        return SarsaData(*(x[lo:hi] for x in (self.s_t, self.a_t, self.r_t, self.terminated_t,
                                                self.s_next_t, self.a_next_t)))


def collect_sarsa_data(agent: Any, steps: int, env_id: str | None = None, seed: int = 0,
                       gamma: float = 0.99) -> SarsaData:
    """Run the agent's stochastic policy for ``steps`` steps (one env, episodes back to back)."""
    require(agent, "rs")
    env_id = env_id or agent.meta.get("env_id")
    env = gym.make(env_id)
    rng = np.random.default_rng(seed)
    std = agent.policy_std().detach().numpy()
    scaler = RewardScaler(1, gamma)

    def sample(o: np.ndarray, state):
        with torch.no_grad():
            m, state = agent.policy_mean(torch.from_numpy(o[None]), state)
        return m[0].numpy() + std * rng.standard_normal(std.shape).astype(np.float32), state

    D, A = agent.obs_dim, agent.act_dim
    S, Act = np.zeros((steps, D), np.float32), np.zeros((steps, A), np.float32)
    R, Term = np.zeros(steps, np.float32), np.zeros(steps, bool)
    Sn, An = np.zeros((steps, D), np.float32), np.zeros((steps, A), np.float32)
    obs, _ = env.reset(seed=seed)
    o = agent.normalize(obs)
    state = agent.initial_state(1)
    a, state = sample(o, state)
    for t in range(steps):
        obs2, r, term, trunc, _ = env.step(np.clip(a, agent.action_low, agent.action_high))
        S[t], Act[t] = o, a
        R[t] = scaler(np.array([r]), np.array([term or trunc]))[0]
        Term[t] = term
        o2 = agent.normalize(obs2)
        a2, state2 = sample(o2, state)  # the action taken at s_{t+1} (or sampled at final obs)
        Sn[t], An[t] = o2, a2
        if term or trunc:
            obs, _ = env.reset(seed=seed + 1 + t)
            o = agent.normalize(obs)
            state = agent.initial_state(1)
            a, state = sample(o, state)
        else:
            o, a, state = o2, a2, state2
    env.close()
    return SarsaData(S, Act, R, Term, Sn, An)


def minibatch_indices(n: int, num_minibatches: int, rng: np.random.Generator) -> list[np.ndarray]:
    """Shuffle the indices of whole transitions and split them into minibatches."""
    return list(np.array_split(rng.permutation(n), num_minibatches))


def td_targets(q_net: torch.nn.Module, data: SarsaData, idx: np.ndarray,
               gamma: float) -> torch.Tensor:
    """SARSA targets ``r_t + gamma (1 - terminated_t) Q(s_{t+1}, a_{t+1})`` for rows ``idx``
    (each row's own successor, however ``idx`` was shuffled), detached, shape ``(len(idx),)``."""
    with torch.no_grad():
        x_next = torch.from_numpy(np.concatenate([data.s_next_t[idx], data.a_next_t[idx]], 1))
        q_next = q_net(x_next)
        not_term = torch.from_numpy(1.0 - data.terminated_t[idx].astype(np.float32))
        return torch.from_numpy(data.r_t[idx]) + gamma * not_term * q_next


@dataclass(frozen=True)
class RSSettings:
    """Robust Sarsa training and attack settings.

    Attributes
    ----------
    sarsa_eps : float
        Radius of the regulariser's ball (on the whole input ``[s, a]``, as the reference).
    reg : float
        Weight of the robustness regulariser.
    iterations : int
        Training iterations (reference: 30) of ``steps_per_iteration`` transitions.
    steps_per_iteration : int
        2048.
    epochs, num_minibatches : int
        10 epochs of 32 minibatches per iteration.
    lr : float
        Adam learning rate, annealed linearly to 0 (reference: the value-net lr).
    gamma : float
        Discount (0.99).
    bound_method : str
        "ibp" (interval bounds), "crown-ibp" or "crown" (:mod:`samdp.deep.methods.crown`).
    attack_steps : int
        PGD steps at attack time (step ``eps / attack_steps``).
    """

    sarsa_eps: float = 0.02
    reg: float = 0.1
    iterations: int = 30
    steps_per_iteration: int = 2048
    epochs: int = 10
    num_minibatches: int = 32
    lr: float = 2.5e-4
    gamma: float = 0.99
    bound_method: str = "ibp"
    attack_steps: int = 10


def train_robust_sarsa(data: SarsaData, settings: RSSettings | None = None, seed: int = 0,
                       hidden: tuple[int, ...] = (64, 64)) -> tuple[MLPValueNet, list[dict]]:
    """Fit ``Q(s, a)`` on ``data`` (consumed ``steps_per_iteration`` rows per iteration).

    Returns the Q network (an :class:`MLPValueNet` on ``[s, a]``) and per-iteration losses.
    """
    c = settings or RSSettings()
    D, A = data.s_t.shape[1], data.a_t.shape[1]
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    q_net = MLPValueNet(D + A, hidden)
    opt = torch.optim.Adam(q_net.parameters(), lr=c.lr, eps=1e-5)
    loss_fn = torch.nn.SmoothL1Loss()
    per_it = c.steps_per_iteration
    n_it = max(1, min(c.iterations, len(data) // per_it))
    log = []
    total_mb = n_it * c.epochs * c.num_minibatches
    k = 0
    for it in range(n_it):
        for g in opt.param_groups:
            g["lr"] = c.lr * (1.0 - it / n_it)
        chunk = data.slice(it * per_it, (it + 1) * per_it)
        for _ in range(c.epochs):
            for idx in minibatch_indices(len(chunk), c.num_minibatches, rng):
                k += 1
                x = torch.from_numpy(np.concatenate([chunk.s_t[idx], chunk.a_t[idx]], 1))
                y = td_targets(q_net, chunk, idx, c.gamma)
                q = q_net(x)
                td = loss_fn(q, y)
                loss = td
                eps_now = c.sarsa_eps * k / total_mb
                if c.reg > 0 and eps_now > 0:
                    b = compute_bounds(q_net.net, x, eps_now, method=c.bound_method)
                    lb, ub = b.lower[:, 0], b.upper[:, 0]
                    diff = torch.maximum(ub - q, q - lb)
                    reg_loss = c.reg * (diff * diff).mean()
                    loss = loss + reg_loss
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
        log.append({"iteration": it + 1, "td_loss": td.item(), "loss": loss.item()})
    q_net.eval()
    for p in q_net.parameters():
        p.requires_grad_(False)
    return q_net, log


class RSAttack(BaseAttack):
    """Minimise the learned ``Q(s, mu(s_hat))`` over the ball by PGD.

    Parameters
    ----------
    agent : samdp.deep.agents.agent.Agent
    q_net : torch.nn.Module
        ``[s, a] (B, D + A) -> Q (B,)`` from :func:`train_robust_sarsa`.
    eps : float
    steps : int
        PGD steps, from a random start ``U[-step, step]``.
    step_eps : float, optional
        Step size (default ``eps / steps``, the reference's).
    seed : int
    meta : dict, optional
        Training settings to report in :meth:`settings`.
    """

    name = "rs"

    def __init__(self, agent: Any, q_net: torch.nn.Module, eps: float, steps: int = 10,
                 seed: int = 0, meta: dict | None = None, step_eps: float | None = None) -> None:
        require(agent, "rs")
        self.q_net = q_net.eval()
        for p in self.q_net.parameters():
            p.requires_grad_(False)
        self.steps = int(steps)
        self.step_eps = step_eps
        self.meta = dict(meta or {})
        super().__init__(eps, seed, obs_dim=agent.obs_dim)
        self.target = AgentTarget(agent)
        self.np_q = NumpyMLP.maybe(self.q_net)
        self.reset(1, seed)

    def _perturb(self, x: np.ndarray) -> np.ndarray:
        st = step_size(self.step_eps, self.eps, self.steps)
        m, qn = self.target.np_mean, self.np_q
        if m is not None and qn is not None:  # numpy fast path (MLP agent and Q)
            D = x.shape[1]
            ones = np.ones((x.shape[0], 1), np.float32)

            def grad(xa: np.ndarray) -> np.ndarray:
                mu, hs = m.forward(xa)
                _, hq = qn.forward(np.concatenate([x, mu], 1))
                g_a = qn.vjp(hq, ones)[:, D:]
                return m.vjp(hs, g_a)

            x0 = x + self.rng.uniform(-st, st, x.shape).astype(np.float32)
            return pgd_linf_np(grad, x, self.eps, self.steps, st, x0, ascent=False)
        xt = torch.from_numpy(x)

        def q_of(x_adv: torch.Tensor) -> torch.Tensor:
            return self.q_net(torch.cat([xt, self.target.mean(x_adv)], dim=-1))

        x0 = xt + uniform(self.gen, tuple(xt.shape), st)
        return pgd_linf(q_of, xt, self.eps, self.steps, st, x0, ascent=False).numpy()

    def settings(self) -> dict[str, Any]:
        d = dict(self.meta)
        d.update(eps=self.eps, seed=self.seed, attack_steps=self.steps)
        return d


def _build(ctx: BuildContext) -> RSAttack:
    """Collect the agent's transitions (once per ``ctx.cache``: a whole scan shares them), fit
    the robust Q function (saved as ``rs_q_eps*_reg*.pt``), attack with it."""
    s = ctx.settings
    need = s.iterations * s.steps_per_iteration
    data: SarsaData | None = ctx.cache.get("rs_data")
    if data is None or len(data) < need:
        ctx.log(f"rs: collecting {need} transitions of the agent")
        data = collect_sarsa_data(ctx.agent, need, ctx.env_id, seed=ctx.seed + 7, gamma=s.gamma)
        ctx.cache["rs_data"] = data
    ctx.log(f"rs: training Q (sarsa_eps={s.sarsa_eps}, reg={s.reg}, {s.iterations} iterations)")
    q_net, hist = train_robust_sarsa(data, s, seed=ctx.seed)
    meta = {**asdict(s), "final_td_loss": hist[-1]["td_loss"]}
    if ctx.out_dir is not None:
        torch.save({"state_dict": q_net.state_dict(), "settings": asdict(s)},
                   ctx.out_dir / f"rs_q_eps{s.sarsa_eps:g}_reg{s.reg:g}.pt")
    return RSAttack(ctx.agent, q_net, ctx.eps, steps=s.attack_steps, seed=ctx.seed, meta=meta)


register_attack(AttackEntry(
    name="rs", label="RS", build=_build, settings=RSSettings, training="fitted",
    needs=("action_gradients", "stochastic"),
    budget_field="iterations", budget_unit=RSSettings().steps_per_iteration,
    grid=tuple({"sarsa_eps": e, "reg": r} for e, r in RS_GRID), column=50))

"""``snooping``: a black-box transfer attack through an imitator (Inkawhich et al. 2020,
"Snooping Attacks on Deep Reinforcement Learning", https://arxiv.org/abs/1905.11832), as in the ATLA
paper's appendix: record the victim's (state, action) pairs, fit an "imitator" of the same network
family by regression, run MAD on the imitator and feed the result to the victim.

The imitator sees only what the victim sees (normalised states) and its mean actions; it never
touches the victim's weights. An LSTM victim gets an LSTM imitator, fitted on whole episodes
(sequences from zero state, BPTT over the episode); its hidden state is mirrored like the victim's.
The imitator's log-std is not fitted (it stays 0), so MAD weighs all action dimensions equally.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from samdp.deep.attacks.attack_registry import AttackEntry, BuildContext, register_attack
from samdp.deep.attacks.mad import MADAttack, MADSettings
from samdp.deep.attacks.victims import StatefulTarget
from samdp.deep.engine.networks import LSTMPolicyNet, MLPPolicyNet
from samdp.deep.workflows.episodes import EVAL_SEED

__all__ = ["SnoopingSettings", "record_episodes", "fit_imitator", "SnoopingAttack"]


@dataclass(frozen=True)
class SnoopingSettings:
    """Settings of the Snooping attack.

    Attributes
    ----------
    episodes : int
        Recorded natural episodes of the victim (the reference code: 50; the paper's appendix
        says 100).
    epochs, lr, batch_size : int, float, int
        Epochs, Adam learning rate and batch size of the imitator's regression (MSE on the
        victim's mean actions).
    mad : MADSettings
        The MAD settings run on the imitator.
    """

    episodes: int = 50
    epochs: int = 30
    lr: float = 1e-3
    batch_size: int = 256
    mad: MADSettings = MADSettings()


def record_episodes(agent: Any, episodes: int, env_id: str | None = None, seed: int = EVAL_SEED,
                    max_steps: int = 1000) -> list[tuple[np.ndarray, np.ndarray]]:
    """The victim's natural deterministic episodes: a list of ``(obs (T, D), mean_action (T, A))``."""
    env_id = env_id or agent.meta.get("env_id")
    env = gym.make(env_id)
    out = []
    for e in range(episodes):
        obs, _ = env.reset(seed=seed + e)
        state = agent.initial_state(1)
        O, M = [], []
        for _ in range(max_steps):
            o = agent.normalize(obs)
            with torch.no_grad():
                m, state = agent.policy_mean(torch.from_numpy(o[None]), state)
            m = m[0].numpy()
            O.append(o)
            M.append(m)
            obs, _, term, trunc, _ = env.step(np.clip(m, agent.action_low, agent.action_high))
            if term or trunc:
                break
        out.append((np.stack(O), np.stack(M)))
    env.close()
    return out


def fit_imitator(agent: Any, episodes: list[tuple[np.ndarray, np.ndarray]],
                 settings: SnoopingSettings | None = None, seed: int = 0) -> torch.nn.Module:
    """Regress an imitator of the victim's network family on recorded ``(obs, action)``."""
    c = settings or SnoopingSettings()
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    arch = agent.arch
    hidden = arch["hidden"] if isinstance(arch["hidden"], list | tuple) else [arch["hidden"]]
    D, A = agent.obs_dim, agent.act_dim
    if agent.recurrent:
        net: torch.nn.Module = LSTMPolicyNet(D, A, int(hidden[0]))
        L = max(len(o) for o, _ in episodes)
        X = np.zeros((len(episodes), L, D), np.float32)
        Y = np.zeros((len(episodes), L, A), np.float32)
        mask = np.zeros((len(episodes), L), bool)
        for i, (o, m) in enumerate(episodes):
            X[i, :len(o)], Y[i, :len(o)], mask[i, :len(o)] = o, m, True
        Xt, Yt, Mt = torch.from_numpy(X), torch.from_numpy(Y), torch.from_numpy(mask)
        opt = torch.optim.Adam(net.parameters(), lr=c.lr)
        bs = max(1, min(len(episodes), c.batch_size // 100 or 1))
        for _ in range(c.epochs):
            for idx in np.array_split(rng.permutation(len(episodes)),
                                      max(1, len(episodes) // bs)):
                mean, _ = net(Xt[idx])
                loss = (((mean - Yt[idx]) ** 2).sum(-1) * Mt[idx]).sum() / Mt[idx].sum()
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
    else:
        net = MLPPolicyNet(D, A, tuple(int(h) for h in hidden))
        X = torch.from_numpy(np.concatenate([o for o, _ in episodes]))
        Y = torch.from_numpy(np.concatenate([m for _, m in episodes]))
        opt = torch.optim.Adam(net.parameters(), lr=c.lr)
        n = X.shape[0]
        for _ in range(c.epochs):
            for idx in np.array_split(rng.permutation(n), max(1, n // c.batch_size)):
                loss = ((net(X[idx]) - Y[idx]) ** 2).sum(-1).mean()
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
    net.eval()
    return net


class SnoopingAttack(MADAttack):
    """MAD on the imitator, transferred to the victim (see module docstring).

    Parameters
    ----------
    imitator : torch.nn.Module
        From :func:`fit_imitator`.
    eps : float
    settings : SnoopingSettings, optional
    seed : int
    """

    name = "snooping"

    def __init__(self, imitator: torch.nn.Module, eps: float,
                 settings: SnoopingSettings | None = None, seed: int = 0) -> None:
        self.snoop = settings or SnoopingSettings()
        super().__init__(None, eps, self.snoop.mad, seed, target=StatefulTarget(imitator))

    def settings(self) -> dict[str, Any]:
        d = asdict(self.snoop)
        d.update(eps=self.eps, seed=self.seed)
        return d


def _build(ctx: BuildContext) -> SnoopingAttack:
    """Record the victim's episodes, fit the imitator (saved as ``imitator.pt``), attack."""
    s = ctx.settings
    ctx.log(f"snooping: recording {s.episodes} victim episodes, fitting the imitator")
    recorded = record_episodes(ctx.agent, s.episodes, ctx.env_id, seed=ctx.seed + 100_000)
    imit = fit_imitator(ctx.agent, recorded, s, seed=ctx.seed)
    if ctx.out_dir is not None:
        torch.save({"state_dict": imit.state_dict(), "settings": asdict(s)},
                   ctx.out_dir / "imitator.pt")
    return SnoopingAttack(imit, ctx.eps, s, ctx.seed)


register_attack(AttackEntry(name="snooping", label="Snooping", build=_build,
                            settings=SnoopingSettings, training="fitted", column=40))

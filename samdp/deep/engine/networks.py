"""Policy and value networks: 64-64 tanh MLPs and the LSTM variant.

All networks act on NORMALISED observations (see :mod:`samdp.deep.engine.normalize`).

Initialisation follows the reference PPO (Engstrom et al. 2020; SA_PPO ``initialize_weights``):
orthogonal weights with gain sqrt(2) on hidden layers, 0.01 on the policy-mean output, 1.0 on the
value output, zero biases; the LSTM layer itself keeps torch's default initialisation. The policy's
log-std is a state-independent parameter vector.

Shapes: MLP networks take ``(..., obs_dim)``; LSTM networks take ``(B, T, obs_dim)`` batch-first
sequences with a state ``(h, c)``, each ``(1, B, hidden)``.

Their float32 numpy forms (the rollout loop's snapshots, the numpy PPO step's forward and
backward, the attacks' copies with vector-Jacobian products) live in
:mod:`samdp.deep.engine.numpy_nets`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import torch
from torch import nn

__all__ = [
    "LSTMState",
    "MLPPolicyNet",
    "MLPValueNet",
    "LSTMPolicyNet",
    "LSTMValueNet",
    "make_networks",
    "gaussian_log_prob",
    "gaussian_entropy",
]

_LOG_2PI = math.log(2.0 * math.pi)


class LSTMState(NamedTuple):
    """Recurrent state of an LSTM network: ``h`` and ``c``, each ``(1, B, hidden)`` float32."""

    h: torch.Tensor
    c: torch.Tensor


def _ortho(layer: nn.Linear, gain: float) -> nn.Linear:
    nn.init.orthogonal_(layer.weight, gain=gain)
    nn.init.zeros_(layer.bias)
    return layer


def _mlp(in_dim: int, hidden: Sequence[int], out_dim: int, out_gain: float) -> nn.Sequential:
    layers: list[nn.Module] = []
    d = in_dim
    for h in hidden:
        layers += [_ortho(nn.Linear(d, h), math.sqrt(2.0)), nn.Tanh()]
        d = h
    layers.append(_ortho(nn.Linear(d, out_dim), out_gain))
    return nn.Sequential(*layers)


class MLPPolicyNet(nn.Module):
    """Gaussian policy: tanh-MLP mean and state-independent log-std.

    Parameters
    ----------
    obs_dim, act_dim : int
        Observation and action dimensions.
    hidden : sequence of int
        Hidden layer widths (reference: 64, 64).
    init_log_std : float
        Initial log-std of every action dimension (reference: 0; HalfCheetah log(0.5)).
    """

    recurrent = False

    def __init__(self, obs_dim: int, act_dim: int, hidden: Sequence[int] = (64, 64),
                 init_log_std: float = 0.0) -> None:
        super().__init__()
        self.obs_dim, self.act_dim, self.hidden = int(obs_dim), int(act_dim), tuple(hidden)
        self.mean_net = _mlp(self.obs_dim, self.hidden, self.act_dim, out_gain=0.01)
        self.log_std = nn.Parameter(torch.full((self.act_dim,), float(init_log_std)))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Action mean ``(..., act_dim)`` for normalised ``obs`` ``(..., obs_dim)``."""
        return self.mean_net(obs)


class MLPValueNet(nn.Module):
    """State-value tanh-MLP: normalised ``obs`` ``(..., obs_dim)`` -> ``V`` ``(...)``."""

    recurrent = False

    def __init__(self, obs_dim: int, hidden: Sequence[int] = (64, 64)) -> None:
        super().__init__()
        self.obs_dim, self.hidden = int(obs_dim), tuple(hidden)
        self.net = _mlp(self.obs_dim, self.hidden, 1, out_gain=1.0)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net(obs).squeeze(-1)


class _LSTMCore(nn.Module):
    """Linear embedding (no activation) -> one LSTM layer -> linear head."""

    def __init__(self, obs_dim: int, out_dim: int, hidden: int, out_gain: float) -> None:
        super().__init__()
        self.obs_dim, self.hidden_size = int(obs_dim), int(hidden)
        self.embed = _ortho(nn.Linear(self.obs_dim, self.hidden_size), math.sqrt(2.0))
        self.lstm = nn.LSTM(self.hidden_size, self.hidden_size, num_layers=1, batch_first=True)
        self.head = _ortho(nn.Linear(self.hidden_size, out_dim), out_gain)

    def initial_state(self, batch: int = 1) -> LSTMState:
        z = torch.zeros(1, batch, self.hidden_size)
        return LSTMState(z, z.clone())

    def core(self, obs: torch.Tensor, state: LSTMState | None,
             lengths: torch.Tensor | None = None) -> tuple[torch.Tensor, LSTMState]:
        """Run ``(B, T, obs_dim)`` from ``state`` (zeros if None); returns head output, new state.

        With ``lengths`` ``(B,)`` (each >= 1), row ``b`` is only run for its first ``lengths[b]``
        steps (a packed sequence); outputs beyond are zeros passed through the head, and the
        returned state is the one after each row's last valid step. (Measured slower than padding
        for PPO's chunks on CPU, so training does not use it.)
        """
        if obs.dim() != 3:
            raise ValueError(f"LSTM networks take (B, T, obs_dim) sequences, got {tuple(obs.shape)}")
        if state is None:
            state = self.initial_state(obs.shape[0])
        x = self.embed(obs)
        if lengths is None:
            out, (h, c) = self.lstm(x, (state.h, state.c))
        else:
            packed = nn.utils.rnn.pack_padded_sequence(x, lengths.cpu(), batch_first=True,
                                                       enforce_sorted=False)
            out, (h, c) = self.lstm(packed, (state.h, state.c))
            out, _ = nn.utils.rnn.pad_packed_sequence(out, batch_first=True,
                                                      total_length=obs.shape[1])
        return self.head(out), LSTMState(h, c)

    def chunk_states(self, obs: torch.Tensor, chunk: int,
                     state: LSTMState | None = None) -> list[LSTMState]:
        """States at the start of each ``chunk``-step piece of ``obs`` ``(B, T, obs_dim)``.

        Runs without gradient from ``state`` (zeros if None); entry ``k`` is the state after
        ``k * chunk`` steps, which is what truncated BPTT carries (detached) into chunk ``k``.
        """
        states = []
        with torch.no_grad():
            st = self.initial_state(obs.shape[0]) if state is None else state
            x = self.embed(obs)
            for k in range(0, obs.shape[1], chunk):
                states.append(st)
                _, (h, c) = self.lstm(x[:, k:k + chunk], (st.h, st.c))
                st = LSTMState(h, c)
        return states


class LSTMPolicyNet(_LSTMCore):
    """Recurrent Gaussian policy: embed -> LSTM(64) -> linear mean; state-independent log-std."""

    recurrent = True

    def __init__(self, obs_dim: int, act_dim: int, hidden: int = 64,
                 init_log_std: float = 0.0) -> None:
        super().__init__(obs_dim, act_dim, hidden, out_gain=0.01)
        self.act_dim = int(act_dim)
        self.log_std = nn.Parameter(torch.full((self.act_dim,), float(init_log_std)))

    def forward(self, obs: torch.Tensor, state: LSTMState | None = None,
                lengths: torch.Tensor | None = None) -> tuple[torch.Tensor, LSTMState]:
        """Means ``(B, T, act_dim)`` and the state after the last step (see ``core``)."""
        return self.core(obs, state, lengths)


class LSTMValueNet(_LSTMCore):
    """Recurrent value: embed -> LSTM(64) -> linear; returns ``V`` ``(B, T)`` and the new state."""

    recurrent = True

    def __init__(self, obs_dim: int, hidden: int = 64) -> None:
        super().__init__(obs_dim, 1, hidden, out_gain=1.0)

    def forward(self, obs: torch.Tensor, state: LSTMState | None = None,
                lengths: torch.Tensor | None = None) -> tuple[torch.Tensor, LSTMState]:
        v, st = self.core(obs, state, lengths)
        return v.squeeze(-1), st


def make_networks(arch: dict) -> tuple[nn.Module, nn.Module]:
    """Build ``(policy_net, value_net)`` from an architecture dict (saved with every agent).

    ``arch`` keys: ``kind`` ("mlp" or "lstm"), ``obs_dim``, ``act_dim``, ``hidden`` (list of widths
    for mlp, one width for lstm), ``init_log_std``.
    """
    kind = arch["kind"]
    if kind == "mlp":
        hidden = tuple(arch["hidden"])
        return (MLPPolicyNet(arch["obs_dim"], arch["act_dim"], hidden, arch["init_log_std"]),
                MLPValueNet(arch["obs_dim"], hidden))
    if kind == "lstm":
        h = int(arch["hidden"][0] if isinstance(arch["hidden"], list | tuple) else arch["hidden"])
        return (LSTMPolicyNet(arch["obs_dim"], arch["act_dim"], h, arch["init_log_std"]),
                LSTMValueNet(arch["obs_dim"], h))
    raise ValueError(f"unknown network kind {kind!r}; expected 'mlp' or 'lstm'")


def gaussian_log_prob(a: torch.Tensor, mean: torch.Tensor, log_std: torch.Tensor) -> torch.Tensor:
    """Log-density of a diagonal Gaussian, summed over the last (action) axis."""
    z = (a - mean) * torch.exp(-log_std)
    return -0.5 * (z * z).sum(-1) - log_std.sum() - 0.5 * _LOG_2PI * a.shape[-1]


def gaussian_entropy(log_std: torch.Tensor) -> torch.Tensor:
    """Entropy of a diagonal Gaussian with the given (state-independent) log-std (scalar)."""
    return (log_std + 0.5 * (1.0 + _LOG_2PI)).sum()

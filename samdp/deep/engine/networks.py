"""Policy and value networks: 64-64 tanh MLPs and the LSTM variant, plus numpy rollout snapshots.

All networks act on NORMALISED observations (see :mod:`samdp.deep.engine.normalize`).

Initialisation follows the reference PPO (Engstrom et al. 2020; SA_PPO ``initialize_weights``):
orthogonal weights with gain sqrt(2) on hidden layers, 0.01 on the policy-mean output, 1.0 on the
value output, zero biases; the LSTM layer itself keeps torch's default initialisation. The policy's
log-std is a state-independent parameter vector.

Shapes: MLP networks take ``(..., obs_dim)``; LSTM networks take ``(B, T, obs_dim)`` batch-first
sequences with a state ``(h, c)``, each ``(1, B, hidden)``.

The numpy snapshots (:func:`mlp_snapshot`, :func:`lstm_snapshot`) are float32 copies of the weights
used for the per-step rollout loop, where torch's per-call overhead dominates matrix products
of this size (bench/RESULTS.md, "Deep PPO core: throughput vs Stable-Baselines3"). They compute
the same function as the torch modules (tested to 1e-5); log-probabilities used by PPO are
always recomputed in torch from the stored actions.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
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
    "mlp_snapshot",
    "lstm_snapshot",
    "lstm_numpy_weights",
    "lstm_pair_snapshot",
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


# ----------------------------------------------------------------------------------------------
# numpy snapshots for the rollout loop


def mlp_snapshot(net: MLPPolicyNet | MLPValueNet):
    """A numpy function ``f(x (..., obs_dim)) -> output`` equal to ``net`` (float32)."""
    seq = net.mean_net if isinstance(net, MLPPolicyNet) else net.net
    lins = [m for m in seq if isinstance(m, nn.Linear)]
    ws = [(m.weight.detach().numpy().T.copy(), m.bias.detach().numpy().copy()) for m in lins]

    def f(x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=np.float32)
        for w, b in ws[:-1]:
            x = np.tanh(x @ w + b)
        w, b = ws[-1]
        return x @ w + b

    return f


def sigmoid(x: np.ndarray) -> np.ndarray:
    return 0.5 * (np.tanh(0.5 * x) + 1.0)


def lstm_numpy_weights(net: _LSTMCore) -> tuple[np.ndarray, ...]:
    """Float32 numpy weights of an LSTM network for one step of :func:`lstm_snapshot`:
    ``(w_x (obs_dim, 4H), b_x (4H,), w_hh (H, 4H), w_o (H, out), b_o (out,))``, gates in
    ``torch.nn.LSTM``'s order (input, forget, cell, output), the linear embedding folded into the
    input weights: ``(x We + be) Wih = x (We Wih) + be Wih``."""
    def t(p: torch.Tensor) -> np.ndarray:
        return p.detach().numpy().astype(np.float32)

    wih = t(net.lstm.weight_ih_l0).T
    w_x = t(net.embed.weight).T @ wih
    b_x = t(net.embed.bias) @ wih + t(net.lstm.bias_ih_l0 + net.lstm.bias_hh_l0)
    return (w_x, b_x, t(net.lstm.weight_hh_l0).T.copy(), t(net.head.weight).T.copy(),
            t(net.head.bias).copy())


def _half_gates(H: int) -> np.ndarray:
    """``(4H,)`` factors 0.5 on the sigmoid gates (input, forget, output), 1 on the cell gate."""
    scale = np.ones(4 * H, np.float32)
    scale[:2 * H] = 0.5
    scale[3 * H:] = 0.5
    return scale


def _cell_step(w_x: np.ndarray, b_x: np.ndarray, whh: np.ndarray, H: int):
    """``(x, h, c) -> (h, c)`` of an LSTM cell whose sigmoid-gate weights are pre-halved
    (:func:`_half_gates`): ``sigmoid(g) = (tanh(g / 2) + 1) / 2`` with the halving folded into the
    weights (exactly: a power of two), so one ``tanh`` covers all gates. The same float32 values as
    :func:`sigmoid` on the unscaled pre-activations (bit for bit, tested)."""

    def step(x: np.ndarray, h: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t = np.tanh(np.asarray(x, dtype=np.float32) @ w_x + b_x + h @ whh)
        # (t + 1) / 2 on all gates in two array calls (the cell gate's part is unused): the same
        # elementwise operations on the same values as one slice at a time
        s = t + np.float32(1.0)
        s *= np.float32(0.5)
        c = s[:, H:2 * H] * c + s[:, :H] * t[:, 2 * H:3 * H]
        return s[:, 3 * H:] * np.tanh(c), c

    return step


def lstm_snapshot(net: _LSTMCore):
    """A numpy step function ``f(x (B, obs_dim), h (B, H), c (B, H)) -> (out, h, c)``.

    Same gate order and equations as ``torch.nn.LSTM`` (input, forget, cell, output).
    """
    w_x, b_x, whh, wo, bo = lstm_numpy_weights(net)
    scale = _half_gates(net.hidden_size)
    step = _cell_step(w_x * scale, b_x * scale, whh * scale, net.hidden_size)

    def f(x: np.ndarray, h: np.ndarray, c: np.ndarray):
        h, c = step(x, h, c)
        return h @ wo + bo, h, c

    return f


def lstm_pair_snapshot(policy_net: _LSTMCore, value_net: _LSTMCore):
    """One numpy step of a policy LSTM and a value LSTM together, for the rollout loop.

    Returns ``f(x (B, obs_dim), h (B, 2H), c (B, 2H)) -> (mean (B, act_dim), h, c)`` where the
    states are ``[policy | value]`` side by side. Same equations as two :func:`lstm_snapshot` steps
    (the value output is not needed while acting), in one set of array calls: the gates of both
    networks are interleaved (input, forget, cell, output, each ``[policy | value]``) and the
    recurrent weights are block-diagonal.
    """
    wp, wv = lstm_numpy_weights(policy_net), lstm_numpy_weights(value_net)
    H = policy_net.hidden_size
    if value_net.hidden_size != H:
        raise ValueError(f"policy and value LSTMs differ in width ({H}, {value_net.hidden_size})")

    def interleave(a: np.ndarray, b: np.ndarray) -> np.ndarray:  # (..., 4H) x 2 -> (..., 8H)
        return np.stack([a.reshape(*a.shape[:-1], 4, H), b.reshape(*b.shape[:-1], 4, H)],
                        axis=-2).reshape(*a.shape[:-1], 8 * H)

    scale = _half_gates(2 * H)
    whh = np.zeros((2 * H, 8 * H), np.float32)
    whh[:H] = interleave(wp[2], np.zeros_like(wv[2]))
    whh[H:] = interleave(np.zeros_like(wp[2]), wv[2])
    step = _cell_step(interleave(wp[0], wv[0]) * scale, interleave(wp[1], wv[1]) * scale,
                      whh * scale, 2 * H)
    wo, bo = wp[3], wp[4]

    def f(x: np.ndarray, h: np.ndarray, c: np.ndarray):
        h, c = step(x, h, c)
        return h[:, :H] @ wo + bo, h, c

    return f

"""The numpy forms of the policy and value networks, in one place: every float32 numpy forward
pass (and its hand-written backward) of the torch networks of :mod:`samdp.deep.engine.networks`.

At the batch sizes of PPO's rollout loop, its minibatch step and attack evaluation (1..64 rows,
64-wide layers) torch's per-call overhead (more for autograd) dominates the arithmetic; these
compute the same functions (each tested against torch, ``tests/deep/test_networks.py``,
``test_fast_paths.py``, ``test_attacks.py``; timings in bench/RESULTS.md).

Layouts (each caller's recorded results, ``tests/deep/test_behaviour_frozen.py``, depend on its own
arithmetic, so both MLP layouts stay: ``x @ w + b`` and ``x @ w.T + b`` are the same function but
need not round alike, BLAS may take another kernel for another memory layout):

* **frozen copies** (the rollout loop, the attacks): a tanh MLP as ``[(w (in, out), b (out,)),
  ...]`` float32 copies (:func:`mlp_weights`), ``h @ w + b`` (:func:`mlp_forward`,
  :func:`mlp_forward_cached`, :func:`mlp_vjp`; :func:`mlp_snapshot`, :class:`NumpyMLP`);
* **flat-vector views** (the numpy PPO step :mod:`~samdp.deep.engine.numpy_ppo`, the SGLD
  regulariser :mod:`~samdp.deep.methods.numpy_sa`, WocaR's critic step): each ``nn.Linear`` as
  ``(w (out, in), b (out,), gw, gb)``, views of one flat parameter vector and its gradient, torch's
  layout, ``h @ w.T + b`` (:func:`flat_mlp_forward`, :func:`flat_mlp_backward`,
  :func:`flat_mlp_input_grad`);
* **LSTM** (embedding, one LSTM layer, linear head): weights with the embedding folded into the
  input weights, ``(in, 4H)``, gates in ``torch.nn.LSTM``'s order (:func:`lstm_numpy_weights`); the
  rollout step with pre-halved sigmoid gates (:func:`lstm_snapshot`, :func:`lstm_pair_snapshot`)
  and the sigmoid step with its vector-Jacobian product (:class:`NumpyLSTMStep`), the same float32
  values bit for bit (tested).

Log-probabilities used by PPO are always recomputed in torch from the stored actions.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import nn

__all__ = [
    "mlp_weights",
    "mlp_forward",
    "mlp_forward_cached",
    "mlp_vjp",
    "mlp_snapshot",
    "flat_mlp_forward",
    "flat_mlp_backward",
    "flat_mlp_input_grad",
    "Layers",
    "FlatLayers",
    "sigmoid",
    "lstm_numpy_weights",
    "lstm_snapshot",
    "lstm_pair_snapshot",
    "NumpyMLP",
    "NumpyLSTMStep",
]

Layers = list[tuple[np.ndarray, np.ndarray]]
FlatLayers = list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]
_sum = np.add.reduce  # ndarray.sum without the Python-level wrapper (axis 0 by default)


# ----------------------------------------------------------------------------------------------
# tanh MLPs, frozen copies: (w (in, out), b), h @ w + b


def mlp_weights(seq: nn.Module) -> Layers:
    """Float32 copies ``[(w (in, out), b (out,)), ...]`` of a tanh MLP's ``nn.Linear`` layers
    (``Linear -> Tanh -> ... -> Linear``); ``TypeError`` for any other architecture."""
    mods = [m for m in seq.modules() if not isinstance(m, nn.Sequential)]
    layers: Layers = []
    for i, m in enumerate(mods):
        if isinstance(m, nn.Linear):
            layers.append((m.weight.detach().numpy().T.astype(np.float32).copy(),
                           m.bias.detach().numpy().astype(np.float32).copy()))
        elif not isinstance(m, nn.Tanh):
            raise TypeError(f"a numpy MLP handles Linear/Tanh layers, got {type(m).__name__}")
        if isinstance(m, nn.Tanh) and (i == 0 or not isinstance(mods[i - 1], nn.Linear)):
            raise TypeError("expected Linear -> Tanh -> ... -> Linear")
    if not layers:
        raise TypeError("no Linear layer found")
    return layers


def _hidden(layers: Layers, x: np.ndarray) -> list[np.ndarray]:
    """The tanh activations ``(B, width)`` of ``layers`` (all hidden) on ``x`` ``(B, in)``."""
    hs = []
    h = np.asarray(x, np.float32)
    for w, b in layers:
        h = np.tanh(h @ w + b)
        hs.append(h)
    return hs


def mlp_forward_cached(layers: Layers, x: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
    """Output ``(B, out)`` of the MLP on ``x`` ``(B, in)`` (cast to float32) and the hidden
    activations, for :func:`mlp_vjp`."""
    hs = _hidden(layers[:-1], x)
    w, b = layers[-1]
    return (hs[-1] if hs else np.asarray(x, np.float32)) @ w + b, hs


def mlp_forward(layers: Layers, x: np.ndarray) -> np.ndarray:
    """Output ``(..., out)`` of the MLP on ``x`` ``(..., in)`` (cast to float32)."""
    return mlp_forward_cached(layers, x)[0]


def _hidden_vjp(hidden: Layers, hs: list[np.ndarray], g: np.ndarray) -> np.ndarray:
    """Gradient w.r.t. the input of the gradient ``g`` w.r.t. the last hidden activation."""
    for (w, _), h in zip(reversed(hidden), reversed(hs), strict=True):
        g = (g * (1.0 - h * h)) @ w.T
    return g


def mlp_vjp(layers: Layers, hs: list[np.ndarray], g_out: np.ndarray) -> np.ndarray:
    """``g_out (B, out)`` -> gradient w.r.t. the input ``(B, in)``, from
    :func:`mlp_forward_cached`'s activations ``hs``."""
    return _hidden_vjp(layers[:-1], hs, g_out @ layers[-1][0].T)


def mlp_snapshot(net: nn.Module):
    """A numpy function ``f(x (..., obs_dim)) -> output`` equal to an MLP policy or value net
    (``mean_net`` / ``net``), float32, for the rollout loop: a copy, so later updates of ``net``
    do not reach it."""
    layers = mlp_weights(net.mean_net if hasattr(net, "mean_net") else net.net)

    def f(x: np.ndarray) -> np.ndarray:
        return mlp_forward(layers, x)

    return f


# ----------------------------------------------------------------------------------------------
# tanh MLPs, views of a flat parameter vector: (w (out, in), b, gw, gb), h @ w.T + b


def flat_mlp_forward(layers: FlatLayers, x: np.ndarray) -> list[np.ndarray]:
    """Activations of a tanh MLP given as ``(w (out, in), b, gw, gb)`` layers on ``x`` ``(B, in)``:
    the input, each hidden layer's output and the (linear) output."""
    acts = [x]
    for w, b, _, _ in layers[:-1]:
        acts.append(np.tanh(acts[-1] @ w.T + b))
    w, b, _, _ = layers[-1]
    acts.append(acts[-1] @ w.T + b)
    return acts


def flat_mlp_backward(layers: FlatLayers, acts: list[np.ndarray], d_out: np.ndarray) -> None:
    """Write (overwrite) each layer's ``gw``, ``gb`` with the gradient of the output's product with
    ``d_out`` ``(B, out)``, from :func:`flat_mlp_forward`'s activations."""
    d = d_out
    for i in range(len(layers) - 1, -1, -1):
        w, _, gw, gb = layers[i]
        np.matmul(d.T, acts[i], out=gw)
        _sum(d, axis=0, out=gb)
        if i > 0:
            d = (d @ w) * (1.0 - acts[i] * acts[i])


def flat_mlp_input_grad(layers: FlatLayers, acts: list[np.ndarray], d_out: np.ndarray
                        ) -> np.ndarray:
    """Gradient w.r.t. the input ``(B, in)`` of the output's product with ``d_out`` ``(B, out)``,
    from :func:`flat_mlp_forward`'s activations (the parameters' gradients untouched)."""
    d = d_out
    for i in range(len(layers) - 1, 0, -1):
        d = (d @ layers[i][0]) * (1.0 - acts[i] * acts[i])
    return d @ layers[0][0]


# ----------------------------------------------------------------------------------------------
# LSTM networks: embed -> LSTM cell -> head


def sigmoid(x: np.ndarray) -> np.ndarray:
    return 0.5 * (np.tanh(0.5 * x) + 1.0)


def lstm_numpy_weights(net: nn.Module) -> tuple[np.ndarray, ...]:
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


def lstm_snapshot(net: nn.Module):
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


def lstm_pair_snapshot(policy_net: nn.Module, value_net: nn.Module):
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


# ----------------------------------------------------------------------------------------------
# for gradient attacks: frozen copies with vector-Jacobian products


class NumpyMLP:
    """Float32 numpy copy of a tanh MLP (``nn.Linear`` layers with ``nn.Tanh`` between them,
    :func:`mlp_weights`) with a hand-written vector-Jacobian product, for the PGD attacks
    (tested against autograd in ``tests/deep/test_attacks.py``).
    Weights are copied at construction: the network must be frozen (it is, for attacks).
    """

    def __init__(self, seq: torch.nn.Module) -> None:
        self.layers: Layers = mlp_weights(seq)

    @classmethod
    def maybe(cls, net: Any) -> NumpyMLP | None:
        """A NumpyMLP of an MLP policy/value net (``mean_net`` / ``net``), else None."""
        if getattr(net, "recurrent", False):
            return None
        seq = getattr(net, "mean_net", None) or getattr(net, "net", None)
        try:
            return cls(seq) if seq is not None else None
        except TypeError:
            return None

    def forward(self, x: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
        """Output ``(B, k)`` and the hidden activations (for :meth:`vjp`)."""
        return mlp_forward_cached(self.layers, x)

    def vjp(self, hs: list[np.ndarray], g_out: np.ndarray) -> np.ndarray:
        """``g_out (B, k)`` -> gradient w.r.t. the input ``(B, D)``."""
        return mlp_vjp(self.layers, hs, g_out)

    def fixed_vjp(self, g_out: np.ndarray):
        """``x (B, D) -> vjp(forward(x)[1], g_out)`` for a ``g_out`` ``(B, k)`` that does not
        change between calls: the same values, with ``g_out``'s product with the last layer
        computed once and the last layer's forward skipped (PGD on a linear objective of the
        output, e.g. the PA-AD actor's projection)."""
        g_last = np.asarray(g_out, np.float32) @ self.layers[-1][0].T
        hidden = self.layers[:-1]

        def grad(x: np.ndarray) -> np.ndarray:
            return _hidden_vjp(hidden, _hidden(hidden, x), g_last)

        return grad


class NumpyLSTMStep:
    """Float32 numpy copy of ONE step of an LSTM policy (:class:`~samdp.deep.engine.networks.LSTMPolicyNet`:
    linear embedding -> LSTM cell -> linear head) from a fixed recurrent state, with a hand-written
    vector-Jacobian product w.r.t. the step's input.

    The same ``forward``/``vjp`` interface as :class:`NumpyMLP`, so the numpy PGD attacks run
    through an LSTM victim at its current state: :meth:`bind` the state ``(h, c)`` (each
    ``(B, H)`` or ``(1, H)``) before use. The state is not advanced here.
    """

    def __init__(self, net: torch.nn.Module) -> None:
        for name in ("embed", "lstm", "head"):
            if not hasattr(net, name):
                raise TypeError(f"NumpyLSTMStep needs an LSTM policy net, got {type(net).__name__}")
        self.w_x, self.b_x, self.w_hh, self.w_o, self.b_o = lstm_numpy_weights(net)
        self.H = int(net.hidden_size)
        self.h = np.zeros((1, self.H), np.float32)
        self.c = np.zeros((1, self.H), np.float32)

    @classmethod
    def maybe(cls, net: Any) -> NumpyLSTMStep | None:
        """A NumpyLSTMStep of a recurrent policy net, else None."""
        if not getattr(net, "recurrent", False):
            return None
        try:
            return cls(net)
        except TypeError:
            return None

    def bind(self, h: np.ndarray, c: np.ndarray) -> NumpyLSTMStep:
        """Use the recurrent state ``(h, c)`` for the next calls; returns self."""
        self.h = np.asarray(h, np.float32).reshape(-1, self.H)
        self.c = np.asarray(c, np.float32).reshape(-1, self.H)
        return self

    def forward(self, x: np.ndarray) -> tuple[np.ndarray, tuple]:
        """Mean action ``(B, A)`` of one step on ``x`` ``(B, D)``, and the cache for :meth:`vjp`."""
        mu, _, _, cache = self.cell(x, self.h, self.c)
        return mu, cache

    def vjp(self, cache: tuple, g_out: np.ndarray) -> np.ndarray:
        """``g_out (B, A)`` -> gradient w.r.t. the step's input ``(B, D)``."""
        return self.cell_vjp(cache, g_out)[0]

    def cell(self, x: np.ndarray, h: np.ndarray, c: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple]:
        """One step from the state ``(h, c)`` (each ``(B, H)`` or ``(1, H)``) on ``x`` ``(B, D)``:
        mean action ``(B, A)``, the new ``h`` and ``c`` ``(B, H)``, and the cache for
        :meth:`cell_vjp`."""
        h_new, c_new, cache = self._cell_state(np.asarray(x, np.float32) @ self.w_x + self.b_x,
                                               h, c)
        return h_new @ self.w_o + self.b_o, h_new, c_new, cache

    def _cell_state(self, xw: np.ndarray, h: np.ndarray, c: np.ndarray,
                    hw: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, tuple]:
        """The new state from the input's projection ``xw = x @ w_x + b_x`` ``(B, 4H)``
        (``hw``: ``h @ w_hh`` when already computed, the same value)."""
        H = self.H
        g = xw + (h @ self.w_hh if hw is None else hw)
        i_f = sigmoid(g[:, :2 * H])  # elementwise: the same values as two calls
        i, f = i_f[:, :H], i_f[:, H:]
        gg, o = np.tanh(g[:, 2 * H:3 * H]), sigmoid(g[:, 3 * H:])
        if c.shape != i.shape:
            c = np.broadcast_to(c, i.shape)
        c_new = f * c + i * gg
        tc = np.tanh(c_new)
        h_new = o * tc
        return h_new, c_new, (i, f, gg, o, c, tc)

    def cell_vjp(self, cache: tuple, g_mu: np.ndarray, g_h: np.ndarray | None = None,
                 g_c: np.ndarray | None = None, need_state: bool = False
                 ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """Backward of :meth:`cell`: the gradients ``g_mu`` ``(B, A)`` of the mean action and
        (optionally) ``g_h``, ``g_c`` ``(B, H)`` of the new state -> gradients w.r.t. the step's
        input ``(B, D)`` and, with ``need_state``, w.r.t. the state it started from (``h``, ``c``,
        each ``(B, H)``; else None)."""
        return self._cell_vjp_h(cache, g_mu @ self.w_o.T, g_h, g_c, need_state)

    def _cell_vjp_h(self, cache: tuple, dh: np.ndarray, g_h: np.ndarray | None,
                    g_c: np.ndarray | None, need_state: bool
                    ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """:meth:`cell_vjp` from the head's gradient w.r.t. the new ``h``, ``g_mu @ w_o.T``."""
        i, f, gg, o, c, tc = cache
        if g_h is not None:
            dh = dh + g_h
        dc = dh * o * (1.0 - tc * tc)
        if g_c is not None:
            dc = dc + g_c
        d_gates = np.concatenate([dc * gg * i * (1.0 - i), dc * c * f * (1.0 - f),
                                  dc * i * (1.0 - gg * gg), dh * tc * o * (1.0 - o)], axis=1)
        if not need_state:
            return d_gates @ self.w_x.T, None, None
        return d_gates @ self.w_x.T, d_gates @ self.w_hh.T, dc * f

    def rollout(self, x: np.ndarray, x_next: np.ndarray, horizon: int
                ) -> tuple[np.ndarray, list[tuple]]:
        """Mean actions of ``1 + horizon`` steps from the bound state: the first on ``x``
        ``(B, D)``, the next ``horizon`` on ``x_next`` ``(B, D)`` (held fixed): ``(B, 1 + horizon,
        A)``, and the caches for :meth:`rollout_vjp`."""
        mus, caches = [], []
        h, c = self.h, self.c
        for k in range(1 + int(horizon)):
            mu, h, c, cache = self.cell(x if k == 0 else x_next, h, c)
            mus.append(mu)
            caches.append(cache)
        return np.stack(mus, axis=1), caches

    def fixed_rollout_vjp(self, x_next: np.ndarray | None, horizon: int, g_mu: np.ndarray):
        """``x -> rollout_vjp(rollout(x, x_next, horizon)[1], g_mus)`` with the same ``g_mu``
        ``(B, A)`` at every step (``g_mus = broadcast(g_mu[:, None])``), for PGD on a fixed linear
        objective of the actions (the PA-AD actor's memory objective): the same values, with the
        later steps' input projection and the head's gradient computed once, and the actions
        themselves (not needed for the gradient) not computed. Uses the bound state;
        ``horizon = 0`` is the projection objective's gradient (``x_next`` unused)."""
        n = 1 + int(horizon)
        xw_next = np.asarray(x_next, np.float32) @ self.w_x + self.b_x if n > 1 else None
        dh_head = np.asarray(g_mu, np.float32) @ self.w_o.T
        hw0 = self.h @ self.w_hh  # the bound state's part of the first step, once

        def grad(x: np.ndarray) -> np.ndarray:
            caches = []
            h, c = self.h, self.c
            for k in range(n):
                if k == 0:
                    h, c, cache = self._cell_state(
                        np.asarray(x, np.float32) @ self.w_x + self.b_x, h, c, hw0)
                else:
                    h, c, cache = self._cell_state(xw_next, h, c)
                caches.append(cache)
            g_h = g_c = None
            for k in range(n - 1, 0, -1):
                _, g_h, g_c = self._cell_vjp_h(caches[k], dh_head, g_h, g_c, True)
            return self._cell_vjp_h(caches[0], dh_head, g_h, g_c, False)[0]

        return grad

    def rollout_vjp(self, caches: list[tuple], g_mus: np.ndarray) -> np.ndarray:
        """Backward of :meth:`rollout` (through the recurrent state): ``g_mus`` ``(B, 1 + horizon,
        A)`` -> gradient w.r.t. the first step's input ``x`` ``(B, D)`` (``x_next`` is held
        fixed)."""
        g_h = g_c = None
        for k in range(len(caches) - 1, 0, -1):
            _, g_h, g_c = self.cell_vjp(caches[k], g_mus[:, k], g_h, g_c, need_state=True)
        return self.cell_vjp(caches[0], g_mus[:, 0], g_h, g_c)[0]

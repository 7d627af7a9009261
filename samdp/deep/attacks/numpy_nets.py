"""Float32 numpy copies of the policy networks with hand-written vector-Jacobian products: a tanh
MLP (:class:`NumpyMLP`) and one LSTM step (:class:`NumpyLSTMStep`), for gradient attacks at
batch sizes where torch's per-op overhead dominates."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from samdp.deep.engine.networks import lstm_numpy_weights, sigmoid

__all__ = ["NumpyMLP", "NumpyLSTMStep"]


class NumpyMLP:
    """Float32 numpy copy of a tanh MLP (``nn.Linear`` layers with ``nn.Tanh`` between them) with a
    hand-written vector-Jacobian product.

    At the batch sizes of attack evaluation (1..50 rows, 64-wide layers) torch's per-op overhead
    (more for autograd) dominates; this computes the same forward pass and input gradient
    faster (tested against autograd in ``tests/deep/test_attacks.py``; timings in
    bench/RESULTS.md).
    Weights are copied at construction: the network must be frozen (it is, for attacks).
    """

    def __init__(self, seq: torch.nn.Module) -> None:
        mods = [m for m in seq.modules() if not isinstance(m, torch.nn.Sequential)]
        self.layers: list[tuple[np.ndarray, np.ndarray]] = []
        for i, m in enumerate(mods):
            if isinstance(m, torch.nn.Linear):
                self.layers.append((m.weight.detach().numpy().T.astype(np.float32).copy(),
                                    m.bias.detach().numpy().astype(np.float32).copy()))
            elif not isinstance(m, torch.nn.Tanh):
                raise TypeError(f"NumpyMLP handles Linear/Tanh layers, got {type(m).__name__}")
            if isinstance(m, torch.nn.Tanh) and (i == 0 or not isinstance(mods[i - 1],
                                                                          torch.nn.Linear)):
                raise TypeError("expected Linear -> Tanh -> ... -> Linear")
        if not self.layers:
            raise TypeError("no Linear layer found")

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
        hs = []
        h = np.asarray(x, np.float32)
        for w, b in self.layers[:-1]:
            h = np.tanh(h @ w + b)
            hs.append(h)
        w, b = self.layers[-1]
        return h @ w + b, hs

    def vjp(self, hs: list[np.ndarray], g_out: np.ndarray) -> np.ndarray:
        """``g_out (B, k)`` -> gradient w.r.t. the input ``(B, D)``."""
        return self._vjp_hidden(hs, g_out @ self.layers[-1][0].T)

    def _vjp_hidden(self, hs: list[np.ndarray], g: np.ndarray) -> np.ndarray:
        for (w, _), h in zip(reversed(self.layers[:-1]), reversed(hs), strict=True):
            g = (g * (1.0 - h * h)) @ w.T
        return g

    def fixed_vjp(self, g_out: np.ndarray):
        """``x (B, D) -> vjp(forward(x)[1], g_out)`` for a ``g_out`` ``(B, k)`` that does not
        change between calls: the same values, with ``g_out``'s product with the last layer
        computed once and the last layer's forward skipped (PGD on a linear objective of the
        output, e.g. the PA-AD actor's projection)."""
        g_last = np.asarray(g_out, np.float32) @ self.layers[-1][0].T
        hidden = self.layers[:-1]

        def grad(x: np.ndarray) -> np.ndarray:
            hs = []
            h = np.asarray(x, np.float32)
            for w, b in hidden:
                h = np.tanh(h @ w + b)
                hs.append(h)
            return self._vjp_hidden(hs, g_last)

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

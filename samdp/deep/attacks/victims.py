"""What an attack runs of its victim: a numpy copy of the victim's policy with its memory
(:class:`NumpyVictim`, else :class:`TorchVictim`), the memory-observing adversary's input
(:func:`memory_view`), and the differentiable views a gradient attack descends
(:class:`AgentTarget`, :class:`StatefulTarget`), each with a recurrent state the attack mirrors."""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np
import torch

from samdp.deep.engine.networks import LSTMState
from samdp.deep.engine.numpy_nets import NumpyLSTMStep, NumpyMLP

__all__ = ["NumpyVictim", "TorchVictim", "numpy_victim", "memory_size", "memory_view",
           "memory_input", "observes_memory", "GradientTarget", "AgentTarget", "StatefulTarget"]


class NumpyVictim:
    """Float32 numpy copy of a victim's policy with its memory, stepped on what the victim sees:
    how the adversary's MDP (:class:`~.adversary_env.AdversaryEnv`) and the memory-observing
    "optimal" attack run the victim.

    Built from a network of :func:`samdp.deep.engine.networks.make_networks` (an MLP: no memory; an
    LSTM of width ``H``: memory ``[h, c]``, ``2 H`` numbers, zeros at an episode start). A victim
    of another kind (e.g. a tabular finite-state controller wrapped for the deep attacks) takes
    part by defining ``numpy_victim()``, which returns an object with this class's interface
    (``memory_size``, ``reset``, ``memory``, ``step``): :func:`numpy_victim` uses it, and the
    memory-observing adversary then reads that memory (e.g. a one-hot controller node).
    """

    def __init__(self, agent: Any) -> None:
        from samdp.deep.engine.numpy_nets import lstm_snapshot, mlp_snapshot

        net = agent.policy_net
        self.recurrent = bool(agent.recurrent)
        self._f = lstm_snapshot(net) if self.recurrent else mlp_snapshot(net)
        self.H = int(net.hidden_size) if self.recurrent else 0
        #: length of :meth:`memory` (0 for a memoryless victim)
        self.memory_size = 2 * self.H
        self.reset(1)

    def reset(self, batch: int = 1) -> None:
        """Start ``batch`` episodes (an LSTM's state at zeros)."""
        z = np.zeros((int(batch), self.H), np.float32)
        self.h, self.c = (z, z.copy()) if self.recurrent else (None, None)

    def memory(self) -> np.ndarray:
        """The memory now, before the next :meth:`step`: ``(B, memory_size)`` (``[h, c]``)."""
        if not self.recurrent:
            return np.zeros((1, 0), np.float32)
        return np.concatenate([self.h, self.c], axis=-1)

    def step(self, x: np.ndarray) -> np.ndarray:
        """Mean action ``(B, A)`` on observations ``x`` ``(B, D)``; advances the memory."""
        if not self.recurrent:
            return self._f(x)
        mean, self.h, self.c = self._f(x, self.h, self.c)
        return mean


class TorchVictim:
    """:class:`NumpyVictim`'s interface over a victim's own torch ``policy_mean`` (no gradients),
    for a victim whose network has no exact numpy copy (an outside policy,
    :mod:`samdp.deep.agents.outside`). Its recurrent state, if any, is opaque: ``memory_size`` 0, and
    ``state`` is the torch state before the next :meth:`step` (the PA-AD actor reads it)."""

    memory_size = 0
    h = c = None

    def __init__(self, victim: Any) -> None:
        self.victim = victim
        self.recurrent = bool(getattr(victim, "recurrent", False))
        self.reset(1)

    def reset(self, batch: int = 1) -> None:
        self.state = self.victim.initial_state(int(batch)) if self.recurrent else None

    def memory(self) -> np.ndarray:
        return np.zeros((1, 0), np.float32)

    def step(self, x: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            m, self.state = self.victim.policy_mean(torch.from_numpy(np.asarray(x, np.float32)),
                                                    self.state)
        return m.numpy()


def _copyable(victim: Any) -> bool:
    net = getattr(victim, "policy_net", None)
    if net is None:
        return False
    cls = NumpyLSTMStep if getattr(victim, "recurrent", False) else NumpyMLP
    return cls.maybe(net) is not None


def numpy_victim(victim: Any) -> Any:
    """``victim.numpy_victim()`` where the victim defines it, else :class:`NumpyVictim` of its
    policy network where that network has an exact numpy copy, else :class:`TorchVictim`."""
    hook = getattr(victim, "numpy_victim", None)
    if callable(hook):
        return hook()
    return NumpyVictim(victim) if _copyable(victim) else TorchVictim(victim)


def memory_size(victim: Any) -> int:
    """Length of ``victim``'s memory in :func:`memory_view`: ``2 H`` for an LSTM policy of width
    ``H`` (its ``h`` and ``c``), 0 for a memoryless (MLP) one, ``numpy_victim().memory_size``
    for a victim that defines it."""
    hook = getattr(victim, "numpy_victim", None)
    if callable(hook):
        return int(hook().memory_size)
    if not _copyable(victim):
        return 0
    return 2 * int(victim.policy_net.hidden_size) if victim.recurrent else 0


def memory_view(s: np.ndarray, memory: np.ndarray | None) -> np.ndarray:
    """The memory-observing adversary's input: ``[s, memory]`` along the last axis.

    Parameters
    ----------
    s : ndarray, shape (..., D)
        Clean normalised state(s).
    memory : ndarray, shape (..., m), or None
        The victim's memory before it consumes this step's observation (an LSTM's ``[h, c]``,
        ``m = 2 H``; :meth:`NumpyVictim.memory`); None or ``m = 0`` for a memoryless victim (the
        view is then ``s``).

    Returns
    -------
    ndarray, shape (..., D + m), float32
    """
    s = np.asarray(s, np.float32)
    if memory is None or np.shape(memory)[-1] == 0:
        return s.copy()
    return np.concatenate([s, np.asarray(memory, np.float32)], axis=-1)


def memory_input(x: np.ndarray, state: LSTMState | None) -> np.ndarray:
    """:func:`memory_view` of clean states ``x`` ``(B, D)`` and a mirrored policy state
    (:attr:`AgentTarget.policy_state`, None for a memoryless victim): ``(B, D + 2H)``."""
    if state is None:
        return memory_view(x, None)
    return memory_view(x, np.concatenate([state.h[0].numpy(), state.c[0].numpy()], axis=-1))


def observes_memory(victim: Any, adversary: Any) -> bool:
    """Whether a learned ``adversary`` (or director) of ``victim`` reads :func:`memory_view`
    (its input has ``D + 2H`` entries) rather than the state alone (``D``); ``ValueError`` for
    any other input size."""
    D, m = int(victim.obs_dim), memory_size(victim)
    if adversary.obs_dim == D:
        return False
    if m and adversary.obs_dim == D + m:
        return True
    raise ValueError(f"the adversary observes {adversary.obs_dim} values, but the victim's state "
                     f"has {D}" + (f" and state + memory {D + m}" if m else "")
                     + ": not an adversary of this victim")


class GradientTarget(Protocol):
    """What a gradient attack differentiates: a Gaussian policy (and maybe a value) on normalised
    observations, with a recurrent state the attack mirrors."""

    obs_dim: int
    recurrent: bool

    def reset(self, batch: int) -> None: ...

    def mean(self, x: torch.Tensor) -> torch.Tensor: ...

    def std(self) -> torch.Tensor: ...

    def value(self, x: torch.Tensor) -> torch.Tensor: ...

    def advance(self, x_hat: torch.Tensor) -> None: ...


class AgentTarget:
    """:class:`GradientTarget` view of a :class:`samdp.deep.agents.agent.Agent`.

    ``mean(x)`` and ``value(x)`` evaluate one step from the mirrored state (never advancing it);
    ``advance(x_hat)`` moves the mirrored policy and value states one step on what the agent saw.
    For MLP agents ``np_mean``/``np_value`` are numpy copies of the networks (:class:`NumpyMLP`),
    taken at construction: build a new attack after the agent's weights change (ATLA).
    """

    def __init__(self, agent: Any) -> None:
        self.agent = agent
        self.obs_dim = int(agent.obs_dim)
        self.recurrent = bool(agent.recurrent)
        self._pstate: LSTMState | None = None
        self._vstate: LSTMState | None = None
        # (the agent's parameters are left as they are: gradients are taken w.r.t. the input
        # only, with torch.autograd.grad, so a live training network is not disturbed)
        #: numpy fast paths (MLP agents only; None for LSTM)
        self.np_mean = NumpyMLP.maybe(agent.policy_net)
        self.np_value = NumpyMLP.maybe(agent.value_net)

    def reset(self, batch: int) -> None:
        if self.recurrent:
            self._pstate = self.agent.initial_state(batch)
            self._vstate = self.agent.initial_value_state(batch)

    def mean(self, x: torch.Tensor) -> torch.Tensor:
        return self.agent.policy_mean(x, self._pstate)[0]

    @property
    def policy_state(self) -> LSTMState | None:
        """The mirrored recurrent state of the policy (None for an MLP agent)."""
        return self._pstate

    def std(self) -> torch.Tensor:
        return self.agent.policy_std().detach()

    def value(self, x: torch.Tensor) -> torch.Tensor:
        return self.agent.value(x, self._vstate)[0]

    def advance(self, x_hat: torch.Tensor) -> None:
        if self.recurrent:
            with torch.no_grad():
                self._pstate = self.agent.policy_mean(x_hat, self._pstate)[1]
                self._vstate = self.agent.value(x_hat, self._vstate)[1]


class StatefulTarget:
    """:class:`GradientTarget` for a bare policy network (an imitator): ``policy_net`` is an
    :class:`~samdp.deep.engine.networks.MLPPolicyNet` or :class:`~samdp.deep.engine.networks.LSTMPolicyNet`;
    no value function."""

    def __init__(self, policy_net: torch.nn.Module) -> None:
        self.net = policy_net.eval()
        for p in self.net.parameters():
            p.requires_grad_(False)
        self.obs_dim = int(policy_net.obs_dim)
        self.recurrent = bool(getattr(policy_net, "recurrent", False))
        self._state: LSTMState | None = None
        self.np_mean = NumpyMLP.maybe(policy_net)
        self.np_value = None

    def reset(self, batch: int) -> None:
        self._state = self.net.initial_state(batch) if self.recurrent else None

    def mean(self, x: torch.Tensor) -> torch.Tensor:
        if not self.recurrent:
            return self.net(x)
        return self.net(x[:, None, :], self._state)[0][:, 0]

    def std(self) -> torch.Tensor:
        return torch.exp(self.net.log_std).detach()

    def value(self, x: torch.Tensor) -> torch.Tensor:
        raise TypeError("an imitator has no value function")

    def advance(self, x_hat: torch.Tensor) -> None:
        if self.recurrent:
            with torch.no_grad():
                self._state = self.net(x_hat[:, None, :], self._state)[1]

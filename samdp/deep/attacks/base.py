"""The one ``Attack`` protocol, per-environment radii, and the shared machinery of gradient attacks.

An attack sees the agent's CLEAN NORMALISED observation ``s`` (the output of the agent's frozen
normaliser, already clipped to +-``obs_clip``) and returns ``s_hat`` with ``|s_hat - s|_inf <= eps``
(``eps`` in normalised units); the true environment state is untouched. Every attack
returns its output through :func:`samdp.deep.attacks.projection.project_linf`.

Normaliser clip. ``s`` is clipped to +-10 before the attack; the ball is centred on that clipped
value and ``s_hat`` is NOT clipped again, so a component of ``s_hat`` may lie up to ``eps`` outside
+-10. This is the reference's behaviour (its attacks act on the filtered state and the policy is
applied to the result directly) and keeps every attack's ball exactly the l_inf ball of radius
``eps`` around what the agent would have seen; re-clipping would silently shrink the ball on
saturated components (tested in ``tests/deep/test_attacks.py``).

Batches. ``perturb`` takes ``(B, obs_dim)`` (or one ``(obs_dim,)`` observation) so that many
episodes can be attacked in lockstep: one batched gradient computation per environment step
instead of ``B`` small ones (this is what makes attack evaluation run near raw environment speed).

Recurrent agents. A gradient attack on an LSTM agent needs the agent's hidden state at this step.
The attack mirrors it: it knows exactly what the agent sees (its own output), so after each
``perturb`` it advances a private copy of the agent's policy (and value) state on ``s_hat``.
``reset`` restarts that copy at zeros, like the agent's own state at an episode start.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np
import torch

from samdp.deep.attacks.projection import clamp_box, linf_bounds, project_linf
from samdp.deep.engine.networks import LSTMState, lstm_numpy_weights, sigmoid
from samdp.deep.envs.ids import env_family

__all__ = [
    "Attack",
    "DEFAULT_EPS",
    "default_eps",
    "GradientTarget",
    "AgentTarget",
    "StatefulTarget",
    "BaseAttack",
    "as_batch",
    "pgd_linf",
    "pgd_linf_np",
    "NumpyMLP",
    "NumpyLSTMStep",
    "randn",
    "uniform",
    "NumpyVictim",
    "TorchVictim",
    "numpy_victim",
    "memory_size",
    "memory_view",
    "memory_input",
    "observes_memory",
]

#: l_inf radius per environment family, in normalised-observation units (ATLA paper, Table 1).
DEFAULT_EPS: dict[str, float] = {"Hopper": 0.075, "Walker2d": 0.05, "HalfCheetah": 0.15,
                                 "Ant": 0.15}


def default_eps(env_id: str) -> float:
    """The paper's ``eps`` for ``env_id`` (e.g. "Hopper-v5" -> 0.075); ``ValueError`` if unknown."""
    base = env_family(env_id)
    if base not in DEFAULT_EPS:
        raise ValueError(f"no default eps for environment {env_id!r}; pass --eps explicitly "
                         f"(defaults exist for {', '.join(DEFAULT_EPS)})")
    return DEFAULT_EPS[base]


@runtime_checkable
class Attack(Protocol):
    """A perturbation of normalised observations inside the l_inf ball of radius ``eps``.

    ``reset(batch, seed)`` starts ``batch`` episodes (clears recurrent state, reseeds the attack's
    randomness); ``perturb(obs)`` maps clean normalised ``obs`` ``(B, D)`` to ``obs_hat`` ``(B, D)``
    with ``|obs_hat - obs|_inf <= eps``. ``settings()`` is a JSON-able dict of hyperparameters.
    """

    name: str
    eps: float

    def reset(self, batch: int = 1, seed: int | None = None) -> None: ...

    def perturb(self, obs: np.ndarray) -> np.ndarray: ...

    def settings(self) -> dict[str, Any]: ...


def as_batch(obs: np.ndarray, obs_dim: int | None = None) -> tuple[np.ndarray, bool]:
    """``obs`` as float32 ``(B, D)`` and whether it was a single ``(D,)`` observation."""
    x = np.asarray(obs, dtype=np.float32)
    single = x.ndim == 1
    x = x.reshape(1, -1) if single else x
    if x.ndim != 2:
        raise ValueError(f"observations must be (obs_dim,) or (B, obs_dim), got {x.shape}")
    if obs_dim is not None and x.shape[1] != obs_dim:
        raise ValueError(f"observation has dimension {x.shape[1]}, the attacked agent expects "
                         f"{obs_dim}")
    if not np.all(np.isfinite(x)):
        raise ValueError("observations must be finite")
    return x, single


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
        from samdp.deep.engine.networks import lstm_snapshot, mlp_snapshot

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


# ----------------------------------------------------------------------------------------------
# differentiable views of a policy, with a mirrored recurrent state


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


def step_size(step_eps: float | None, eps: float, steps: int) -> float:
    """The step of an iterative attack: ``step_eps`` if given, else ``eps / steps`` (reference)."""
    return step_eps if step_eps is not None else eps / max(steps, 1)


@dataclass(frozen=True)
class _NoSettings:
    pass


class BaseAttack:
    """Common plumbing: validation of ``eps``, seeding, the batch size, the final projection.

    Subclasses implement ``_perturb(x: ndarray (B, D) float32) -> ndarray (B, D)``; the base class
    projects the result onto the ball (so the invariant holds whatever the subclass does) and
    advances a mirrored recurrent state if the subclass has a ``target``.
    """

    name = "base"

    def __init__(self, eps: float, seed: int = 0, obs_dim: int | None = None) -> None:
        eps = float(eps)
        if not np.isfinite(eps) or eps < 0:
            raise ValueError(f"eps must be a finite non-negative radius (normalised units), "
                             f"got {eps}")
        self.eps = eps
        self.seed = int(seed)
        self.obs_dim = obs_dim
        self.batch = 1
        self.target: Any = None
        self.reset(1, seed)

    def reset(self, batch: int = 1, seed: int | None = None) -> None:
        """Start ``batch`` episodes; reseed numpy and torch generators (``seed``, else the
        constructor's)."""
        if batch < 1:
            raise ValueError(f"batch must be >= 1, got {batch}")
        self.batch = int(batch)
        s = self.seed if seed is None else int(seed)
        self.rng = np.random.default_rng(s)
        self.gen = torch.Generator().manual_seed(s)
        if self.target is not None:
            self.target.reset(self.batch)
        self._reset_extra()

    def _reset_extra(self) -> None:
        """Hook for subclasses with their own recurrent state (learned adversaries)."""

    def perturb(self, obs: np.ndarray) -> np.ndarray:
        """Perturbed normalised observation(s), same shape as ``obs``; within ``eps`` of it."""
        x, single = as_batch(obs, self.obs_dim)
        if x.shape[0] != self.batch:
            raise ValueError(f"perturb got a batch of {x.shape[0]} observations after "
                             f"reset(batch={self.batch})")
        x_hat = project_linf(np.asarray(self._perturb(x), dtype=np.float32), x, self.eps)
        if self.target is not None:
            self.target.advance(torch.from_numpy(x_hat))
        return x_hat[0] if single else x_hat

    def _perturb(self, x: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _settings(self) -> Any:
        return _NoSettings()

    def settings(self) -> dict[str, Any]:
        d = asdict(self._settings())
        d.update(eps=self.eps, seed=self.seed)
        return d

    def __repr__(self) -> str:
        return f"{type(self).__name__}(eps={self.eps}, {self._settings()})"


def randn(gen: torch.Generator, shape: tuple[int, ...]) -> torch.Tensor:
    """Standard normal noise from ``gen`` (float32)."""
    return torch.randn(shape, generator=gen, dtype=torch.float32)


def uniform(gen: torch.Generator, shape: tuple[int, ...], r: float) -> torch.Tensor:
    """Uniform noise in ``[-r, r]`` from ``gen`` (float32)."""
    return (torch.rand(shape, generator=gen, dtype=torch.float32) * 2.0 - 1.0) * r


def pgd_linf(objective, x: torch.Tensor, eps: float, steps: int, step_size: float,
             x_init: torch.Tensor, ascent: bool = True, noise=None) -> torch.Tensor:
    """Signed-gradient steps on ``objective`` inside the l_inf ball around ``x`` (PGD, Madry et al.
    2018, https://arxiv.org/abs/1706.06083).

    Parameters
    ----------
    objective : callable
        ``x_adv (B, D) -> (B,)``; row ``b`` may depend only on row ``b`` (the sum is differentiated).
    x : Tensor, shape (B, D)
        Ball centres (clean normalised observations).
    eps, step_size : float
        Radius and step size (normalised units).
    steps : int
        Number of signed steps.
    x_init : Tensor, shape (B, D)
        Start (projected onto the ball first).
    ascent : bool
        Maximise (True) or minimise (False).
    noise : callable, optional
        ``i -> Tensor (B, D)`` added to the gradient before the sign at step ``i`` (SGLD-style).

    Returns
    -------
    Tensor, shape (B, D)
        The final iterate, inside the ball, detached.
    """
    x_adv = project_linf(x_init.detach(), x, eps)
    sgn = 1.0 if ascent else -1.0
    for i in range(int(steps)):
        x_adv = x_adv.detach().requires_grad_(True)
        with torch.enable_grad():
            obj = objective(x_adv).sum()
            (g,) = torch.autograd.grad(obj, x_adv)
        if noise is not None:
            g = g + noise(i)
        x_adv = project_linf(x_adv.detach() + sgn * step_size * torch.sign(g), x, eps)
    return x_adv.detach()


class IterativeAttack(BaseAttack):
    """A gradient attack of ``cfg.steps`` signed steps of size ``step_eps`` (critic, MAD)."""

    def __init__(self, settings: Any, eps: float, seed: int, target: Any) -> None:
        if settings.steps < 0:
            raise ValueError(f"steps must be >= 0, got {settings.steps}")
        self.cfg = settings
        super().__init__(eps, seed, obs_dim=target.obs_dim)
        self.target = target
        self.reset(1, seed)

    @property
    def step_eps(self) -> float:
        return step_size(self.cfg.step_eps, self.eps, self.cfg.steps)


class NumpyMLP:
    """Float32 numpy copy of a tanh MLP (``nn.Linear`` layers with ``nn.Tanh`` between them) with a
    hand-written vector-Jacobian product.

    At the batch sizes of attack evaluation (1..50 rows, 64-wide layers) torch's per-op overhead
    (~10 us per op, more for autograd) dominates; this computes the same forward pass and input
    gradient about 10x faster (tested against autograd in ``tests/deep/test_attacks.py``).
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


def pgd_linf_np(grad_fn, x: np.ndarray, eps: float, steps: int, step_size: float,
                x_init: np.ndarray, ascent: bool = True, noise=None) -> np.ndarray:
    """Numpy twin of :func:`pgd_linf`: ``grad_fn(x_adv (B, D)) -> gradient (B, D)``.

    The box's bounds are computed (and ``eps`` checked) once, each step clamps onto them
    (:func:`~.projection.clamp_box`: :func:`~.projection.project_linf` without its per-call
    checks; a PA-AD actor runs ten steps per environment step at batch 1).
    """
    lo, hi = linf_bounds(x, eps)
    x_adv = clamp_box(np.asarray(x_init, np.float32), lo, hi)
    sgn = 1.0 if ascent else -1.0
    for i in range(int(steps)):
        g = grad_fn(x_adv)
        if noise is not None:
            g = g + noise(i)
        x_hat = (x_adv + sgn * step_size * np.sign(g)).astype(np.float32)
        x_adv = clamp_box(x_hat, lo, hi)
    return x_adv

"""Outside policies as attack victims: Stable-Baselines3 models, torch modules, plain callables.

Every attack in :mod:`samdp.deep.attacks` talks to its victim through the interface of
:class:`samdp.deep.agents.agent.Agent`: ``normalize`` (raw -> normalised observation), ``act_normalized``
(act on a possibly perturbed normalised observation), the differentiable ``policy_mean``,
``policy_std`` and ``value`` on normalised observations, ``initial_state``, and the attributes
``obs_dim``, ``act_dim``, ``action_low``/``action_high``, ``recurrent``, ``meta["env_id"]`` and
``arch`` (the network family a learned attack gives its imitator or adversary). The adapters here
give an outside policy that interface, plus

- ``capabilities`` (:class:`Capabilities`): gradients of the action, a value function, a recurrent
  state, a stochastic (Gaussian, state-independent std) policy;
- ``denormalize`` (normalised -> raw observation), which :class:`samdp.deep.ObservationAttack`
  uses to hand a perturbed observation back in the units the policy consumes;
- ``eps_units``: ``"normalised"`` when the victim standardises its observations (``eps`` is then
  measured in those units, as in the ATLA paper), ``"raw"`` when it has no normalisation.

The adapters that build one from a Stable-Baselines3 model, a torch module or a callable are in
:mod:`samdp.deep.agents.adapters`.

Each attack's needs are its registry entry's ``needs`` (:data:`samdp.deep.attacks.REGISTRY`);
:func:`require` refuses a victim that lacks one, naming the attack and what is missing.
"""

from __future__ import annotations

import pickle
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from samdp.deep.attacks.capabilities import (
    Capabilities,
    MissingCapability,
    capabilities_of,
    describe_victim,
)

__all__ = ["DEFAULT_ATTACKER_HIDDEN", "ObsNormalization", "OutsideVictim", "AgentVictim", "eps_sentence",
           "victim_record"]


#: hidden sizes of the imitator (snooping) and adversary networks a learned attack builds against
#: an outside victim (the ATLA paper's 64-64 MLP).
DEFAULT_ATTACKER_HIDDEN = (64, 64)


@dataclass(frozen=True)
class ObsNormalization:
    """Frozen observation standardisation ``clip((o - mean) / sqrt(var + epsilon), -clip, clip)``
    (the formula of SB3's ``VecNormalize`` and of Gymnasium's ``NormalizeObservation``).

    Attributes
    ----------
    mean, var : ndarray, shape (obs_dim,)
        Statistics (float64).
    epsilon : float
        Added to ``var``.
    clip : float
        Clip of the normalised observation (``inf``: none).
    source : str
        Where the statistics came from (printed and stored with results).
    """

    mean: np.ndarray
    var: np.ndarray
    epsilon: float = 1e-8
    clip: float = 10.0
    source: str = "given statistics"

    @property
    def scale(self) -> np.ndarray:
        return np.sqrt(np.asarray(self.var, np.float64) + self.epsilon)

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        """Raw ``(..., D)`` -> normalised float32 (the same float64 arithmetic as VecNormalize)."""
        o = np.asarray(obs, np.float64)
        return np.clip((o - self.mean) / self.scale, -self.clip, self.clip).astype(np.float32)

    def denormalize(self, obs_norm: np.ndarray) -> np.ndarray:
        """Normalised ``(..., D)`` -> raw float64, ``o = x * sqrt(var + epsilon) + mean``.

        Inverse of :meth:`normalize` up to float rounding (``normalize(denormalize(x))`` equals
        ``x`` within a few float32 ulps) on components with ``|x| <= clip``; a component beyond
        ``clip`` maps to a raw value that :meth:`normalize` clips back to ``+-clip``.
        """
        return np.asarray(obs_norm, np.float64) * self.scale + self.mean

    @classmethod
    def from_vecnormalize(cls, vecnormalize: Any) -> ObsNormalization:
        """From an SB3 ``VecNormalize`` object or the path of one saved with ``.save(path)``."""
        source = "VecNormalize statistics"
        if isinstance(vecnormalize, str | Path):
            source = f"VecNormalize statistics {vecnormalize}"
            try:
                with open(vecnormalize, "rb") as f:
                    vecnormalize = pickle.load(f)  # the file format of VecNormalize.save / .load
            except (pickle.UnpicklingError, EOFError, ImportError, AttributeError, ValueError,
                    TypeError, IndexError) as e:
                raise ValueError(f"{source} is not a saved VecNormalize (the file "
                                 f"VecNormalize.save writes): {type(e).__name__}: {e}") from None
        rms = getattr(vecnormalize, "obs_rms", None)
        if rms is None or isinstance(rms, dict):
            raise ValueError("expected a VecNormalize of a flat Box observation space (its obs_rms "
                             "has mean and var arrays)")
        if not getattr(vecnormalize, "norm_obs", True):
            raise ValueError("this VecNormalize does not normalise observations (norm_obs=False); "
                             "pass no statistics instead")
        return cls(np.asarray(rms.mean, np.float64).copy(), np.asarray(rms.var, np.float64).copy(),
                   float(vecnormalize.epsilon), float(vecnormalize.clip_obs), source)


class OutsideVictim:
    """An outside policy with the attack-facing interface of :class:`~samdp.deep.agents.agent.Agent`.

    Parameters
    ----------
    env_id : str
        Gymnasium id (its spaces give ``obs_dim``, ``act_dim`` and the action bounds).
    mean_fn : callable
        ``obs_norm (B, D) float32 Tensor -> action (B, A) Tensor``, the deterministic action on
        normalised observations (differentiable when ``action_gradients``).
    value_fn : callable, optional
        ``obs_norm (B, D) -> V (B,)`` (differentiable).
    std : array-like, shape (A,), optional
        State-independent std of a Gaussian policy (``stochastic``).
    normalization : ObsNormalization, optional
        None: the victim consumes raw observations and ``eps`` is in raw units.
    action_gradients : bool
        Whether ``mean_fn`` is differentiable.
    source : str
        Description stored in ``meta["source"]``.
    attacker_hidden : tuple of int
        Hidden sizes of the networks learned attacks build (``arch["hidden"]``).
    seed : int
        Seed of stochastic actions.
    policy_mlp, value_mlp : torch.nn.Sequential, optional
        ``mean_fn`` / ``value_fn`` written as a tanh MLP (``Linear``, ``Tanh``, ..., ``Linear``):
        the attacks then use their numpy fast paths (:class:`~samdp.deep.engine.numpy_nets.NumpyMLP`),
        as for our own MLP agents. Without one, ``policy_net`` / ``value_net`` are None and the
        attacks differentiate ``mean_fn`` / ``value_fn`` with torch.
    """

    recurrent = False

    def __init__(self, env_id: str, mean_fn: Callable[[torch.Tensor], torch.Tensor], *,
                 value_fn: Callable[[torch.Tensor], torch.Tensor] | None = None,
                 std: Any = None, normalization: ObsNormalization | None = None,
                 action_gradients: bool = True, source: str = "outside policy",
                 attacker_hidden: tuple[int, ...] = DEFAULT_ATTACKER_HIDDEN, seed: int = 0,
                 policy_mlp: torch.nn.Sequential | None = None,
                 value_mlp: torch.nn.Sequential | None = None) -> None:
        import gymnasium as gym

        from samdp.deep.envs.vector import make_env

        env = make_env(env_id)
        space = env.action_space
        obs_shape = env.observation_space.shape
        env.close()
        assert isinstance(space, gym.spaces.Box)
        self.obs_dim = int(obs_shape[0])
        self.act_dim = int(space.shape[0])
        self.action_low = np.asarray(space.low, np.float32)
        self.action_high = np.asarray(space.high, np.float32)
        if normalization is not None and np.shape(normalization.mean) != (self.obs_dim,):
            raise ValueError(f"normalisation statistics have shape {np.shape(normalization.mean)}, "
                             f"{env_id} observations ({self.obs_dim},)")
        self._mean_fn = mean_fn
        self._value_fn = value_fn
        self._std = None if std is None else torch.as_tensor(np.asarray(std, np.float32))
        if self._std is not None and tuple(self._std.shape) != (self.act_dim,):
            raise ValueError(f"std must have shape ({self.act_dim},), got {tuple(self._std.shape)}")
        self.normalization = normalization
        self.capabilities = Capabilities(bool(action_gradients), value_fn is not None, False,
                                         self._std is not None)
        self.arch = {"kind": "mlp", "obs_dim": self.obs_dim, "act_dim": self.act_dim,
                     "hidden": [int(h) for h in attacker_hidden]}
        self.meta = {"env_id": env_id, "source": source, "eps_units": self.eps_units,
                     "normalization": None if normalization is None else normalization.source,
                     "capabilities": asdict(self.capabilities)}
        self._rng = np.random.default_rng(seed)
        self.policy_net = _TanhMLP.maybe(policy_mlp) if action_gradients else None
        self.value_net = _TanhMLP.maybe(value_mlp) if value_fn is not None else None

    @property
    def eps_units(self) -> str:
        """``"normalised"`` (the victim standardises its observations) or ``"raw"``."""
        return "raw" if self.normalization is None else "normalised"

    def initial_state(self, batch: int = 1) -> None:
        return None

    def initial_value_state(self, batch: int = 1) -> None:
        return None

    def normalize(self, obs_raw: np.ndarray) -> np.ndarray:
        """Raw ``(..., D)`` -> what the attacks perturb (float32): normalised, or raw as float32."""
        if self.normalization is None:
            return np.asarray(obs_raw, np.float32)
        return self.normalization.normalize(obs_raw)

    def denormalize(self, obs_norm: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`normalize` (see :meth:`ObsNormalization.denormalize`), float64."""
        if self.normalization is None:
            return np.asarray(obs_norm, np.float64)
        return self.normalization.denormalize(obs_norm)

    def policy_mean(self, obs_norm: torch.Tensor, state: Any = None) -> tuple[torch.Tensor, None]:
        """Deterministic action ``(B, A)`` (unclipped) of normalised ``obs_norm`` ``(B, D)``."""
        return self._mean_fn(obs_norm), None

    def policy_std(self) -> torch.Tensor:
        """The Gaussian's std ``(A,)``, or ones for a policy without one (see :class:`Capabilities`)."""
        return self._std if self._std is not None else torch.ones(self.act_dim)

    def value(self, obs_norm: torch.Tensor, state: Any = None) -> tuple[torch.Tensor, None]:
        """``V`` ``(B,)`` of normalised ``obs_norm``; ``MissingCapability`` without a value function."""
        if self._value_fn is None:
            raise MissingCapability(f"the victim ({self.meta['source']}) has no value function")
        return self._value_fn(obs_norm).reshape(-1), None

    def act_normalized(self, obs_norm: np.ndarray, state: Any = None,
                       deterministic: bool = True) -> tuple[np.ndarray, None]:
        """Clipped action(s) for normalised ``(D,)`` or ``(B, D)`` observations."""
        x = np.asarray(obs_norm, dtype=np.float32)
        single = x.ndim == 1
        if x.shape[-1] != self.obs_dim:
            raise ValueError(f"observation has dimension {x.shape[-1]}, the victim expects "
                             f"{self.obs_dim}")
        with torch.no_grad():
            mean = self._mean_fn(torch.from_numpy(x.reshape(-1, self.obs_dim))).cpu().numpy()
        mean = mean.reshape(-1, self.act_dim)
        if not deterministic and self._std is not None:
            std = self._std.numpy()
            mean = mean + std * self._rng.standard_normal(mean.shape).astype(np.float32)
        a = np.clip(mean, self.action_low, self.action_high)
        return (a[0] if single else a), None

    def act(self, obs: np.ndarray, state: Any = None,
            deterministic: bool = True) -> tuple[np.ndarray, None]:
        """Act on raw observation(s) (the :class:`~samdp.deep.agents.agent.Policy` protocol)."""
        return self.act_normalized(self.normalize(obs), state, deterministic)

    def __repr__(self) -> str:
        return f"OutsideVictim({self.meta['source']}, env={self.meta['env_id']}, eps in " \
               f"{self.eps_units} units)"


class _TanhMLP:
    """Where the attacks look for a numpy copy of an MLP victim (``.net``, as our value nets)."""

    recurrent = False

    def __init__(self, seq: torch.nn.Sequential) -> None:
        self.net = seq

    @classmethod
    def maybe(cls, seq: torch.nn.Module | None) -> _TanhMLP | None:
        """A view of ``seq`` if it is a tanh MLP the numpy copies handle, else None."""
        from samdp.deep.engine.numpy_nets import NumpyMLP

        if not isinstance(seq, torch.nn.Sequential):
            return None
        try:
            NumpyMLP(seq)
        except TypeError:
            return None
        return cls(seq)


class AgentVictim:
    """Our :class:`~samdp.deep.agents.agent.Agent` as a victim: every attribute is the agent's own
    (networks included, so the attacks take exactly the native code paths), plus
    ``capabilities``, ``eps_units`` and ``denormalize``."""

    eps_units = "normalised"

    def __init__(self, agent: Any, env_id: str | None = None) -> None:
        self.agent = agent
        self.capabilities = capabilities_of(agent)
        self.meta = dict(agent.meta)
        if env_id is not None:
            self.meta["env_id"] = env_id
        self.meta.setdefault("source", "samdp agent")

    def __getattr__(self, name: str) -> Any:
        return getattr(self.__dict__["agent"], name)

    def denormalize(self, obs_norm: np.ndarray) -> np.ndarray:
        """Inverse of the agent's normaliser, ``o = x * (std + eps) + mean`` (float64); exact up to
        float rounding on components inside the clip."""
        n = self.agent.normalizer
        return np.asarray(obs_norm, np.float64) * (n.rms.std + n.eps) + n.rms.mean

    def __repr__(self) -> str:
        return f"AgentVictim({self.agent!r})"


def eps_sentence(victim: Any) -> str:
    """One line: in which units the attacks' ``eps`` is measured for ``victim``."""
    units = getattr(victim, "eps_units", "normalised")
    norm = (getattr(victim, "meta", None) or {}).get("normalization")
    if units == "raw":
        return (f"eps is in RAW observation units: the victim ({describe_victim(victim)}) has no "
                "observation normalisation")
    how = f" ({norm})" if norm else " (the agent's own normaliser)"
    return f"eps is in normalised observation units{how}, as in the ATLA paper"


def victim_record(victim: Any) -> dict[str, Any]:
    """``{"victim": {"source", "eps_units", "normalization", "capabilities"}}`` for results."""
    meta = getattr(victim, "meta", None) or {}
    return {"victim": {"source": describe_victim(victim),
                       "eps_units": getattr(victim, "eps_units", "normalised"),
                       "normalization": meta.get("normalization"),
                       "capabilities": asdict(capabilities_of(victim))}}

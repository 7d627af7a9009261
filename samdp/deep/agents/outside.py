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

Sources (:func:`as_victim` picks by type):

``stable_baselines3`` PPO / A2C / SAC / TD3 (:func:`from_sb3`)
    The model's torch policy on the normalised observation; with its ``VecNormalize`` statistics
    (a saved ``.pkl`` or the object) the normalisation is that of ``VecNormalize``,
    ``clip((o - mean) / sqrt(var + epsilon), -clip_obs, clip_obs)``. Deterministic action: the
    Gaussian mean (PPO/A2C, clipped to the action bounds, as ``model.predict``) or the squashed
    actor output mapped to the bounds (SAC/TD3). Value: ``predict_values`` (PPO/A2C); for SAC/TD3
    ``V(s) = min_i Q_i(s, mu(s))``, the critics at the deterministic action.
``torch.nn.Module`` (:func:`from_module`)
    ``module(obs (B, D)) -> action (B, A)`` or a ``torch.distributions.Distribution`` (its
    ``mean`` is the action); optional ``value`` module and state-independent ``std``.
a plain callable ``obs (D,) -> action (A,)`` (:func:`from_callable`)
    Black box: no gradients, no value; only the attacks that need neither run on it.
:class:`samdp.deep.agents.agent.Agent`
    Wrapped by :class:`AgentVictim`, which delegates everything to the agent (bit-identical
    results to attacking the agent directly).

Each attack's needs are its registry entry's ``needs`` (:data:`samdp.deep.attacks.REGISTRY`);
:func:`require` refuses a victim that lacks one, naming the attack and what is missing.
"""

from __future__ import annotations

import json
import pickle
import zipfile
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
    require,
    supported_attacks,
)

__all__ = ["Capabilities", "MissingCapability", "capabilities_of", "require",
           "supported_attacks", "ObsNormalization", "OutsideVictim", "AgentVictim", "as_victim",
           "from_sb3", "from_module", "from_callable", "load_victim", "victim_record", "eps_sentence",
           "DEFAULT_ATTACKER_HIDDEN"]

#: hidden sizes of the imitator (snooping) and adversary networks a learned attack builds against
#: an outside victim (the ATLA paper's 64-64 MLP).
DEFAULT_ATTACKER_HIDDEN = (64, 64)


# ----------------------------------------------------------------------------------------------
# observation normalisation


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


# ----------------------------------------------------------------------------------------------
# outside victims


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
        the attacks then use their numpy fast paths (:class:`~samdp.deep.attacks.numpy_nets.NumpyMLP`),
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
        from samdp.deep.attacks.numpy_nets import NumpyMLP

        if not isinstance(seq, torch.nn.Sequential):
            return None
        try:
            NumpyMLP(seq)
        except TypeError:
            return None
        return cls(seq)


def _sb3_mlps(policy: Any) -> tuple[torch.nn.Sequential | None, torch.nn.Sequential | None]:
    """PPO/A2C ``MlpPolicy`` (flat Box observations, Gaussian without squashing) as two plain
    ``nn.Sequential`` of its own modules: the mean action and the value (else None, None)."""
    from stable_baselines3.common.torch_layers import FlattenExtractor

    ext = getattr(policy, "mlp_extractor", None)
    if (ext is None or policy.squash_output or len(policy.observation_space.shape) != 1
            or not all(isinstance(getattr(policy, f, None), FlattenExtractor)
                       for f in ("pi_features_extractor", "vf_features_extractor"))):
        return None, None
    return (torch.nn.Sequential(*ext.policy_net, policy.action_net),
            torch.nn.Sequential(*ext.value_net, policy.value_net))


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


def _sb3_algorithm(path: Path) -> Any:
    """The SB3 class that saved ``path`` (read from the archive's ``data`` entry).

    Raises
    ------
    ValueError
        ``path`` is not a Stable-Baselines3 model archive (not a zip, or no readable ``data``
        entry), or Stable-Baselines3 is not installed.
    """
    try:
        import stable_baselines3 as sb3
    except ImportError:
        raise ValueError(f"{path}: loading a Stable-Baselines3 model needs stable-baselines3: "
                         "pip install 'samdp[sb3]'") from None
    try:
        with zipfile.ZipFile(path) as z:
            data = json.loads(z.read("data"))
    except (zipfile.BadZipFile, KeyError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ValueError(f"{path} is not a Stable-Baselines3 model (the .zip that model.save() "
                         f"writes): {type(e).__name__}: {e}") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path} is not a Stable-Baselines3 model (its data entry is not a "
                         "JSON object)")
    module = str(data.get("policy_class", {}).get("__module__", ""))
    if module.endswith("sac.policies"):
        return sb3.SAC
    if module.endswith("td3.policies"):
        return sb3.TD3
    if module.endswith("common.policies"):
        return sb3.PPO if "clip_range" in data else sb3.A2C
    raise ValueError(f"{path}: policy class from {module!r}; supported: PPO, A2C, SAC, TD3 "
                     "(pass the loaded model instead)")


def from_sb3(model: Any, env_id: str, vecnormalize: Any = None, *, seed: int = 0,
             attacker_hidden: tuple[int, ...] = DEFAULT_ATTACKER_HIDDEN) -> OutsideVictim:
    """A Stable-Baselines3 PPO, A2C, SAC or TD3 model as a victim.

    Parameters
    ----------
    model : BaseAlgorithm or path
        A loaded model or the ``.zip`` it was saved to (loaded on the CPU).
    env_id : str
        The Gymnasium id it acts in.
    vecnormalize : VecNormalize or path, optional
        Its observation statistics; then ``eps`` is in the normalised units the policy sees.
        Without them ``eps`` is in raw observation units.
    seed : int
        Seed of stochastic actions.
    attacker_hidden : tuple of int
        Hidden sizes of the imitator/adversary networks learned attacks build.
    """
    where = ""
    if isinstance(model, str | Path):
        path = Path(model)
        if not path.exists():
            raise FileNotFoundError(f"no Stable-Baselines3 model at {path}")
        where = f" {path}"
        model = _sb3_algorithm(path).load(str(path), device="cpu")
    policy = model.policy
    policy.set_training_mode(False)
    device = policy.device
    name = type(model).__name__
    source = f"stable-baselines3 {name}{where}"
    from gymnasium import spaces

    if not isinstance(policy.action_space, spaces.Box):
        raise ValueError(f"the {name} model has action space {policy.action_space}; attacks need "
                         "continuous (Box) actions")
    low = torch.as_tensor(policy.action_space.low, dtype=torch.float32)
    high = torch.as_tensor(policy.action_space.high, dtype=torch.float32)

    def mean_fn(x: torch.Tensor) -> torch.Tensor:
        a = policy._predict(x.to(device), deterministic=True).cpu()  # what model.predict runs
        if policy.squash_output:  # SAC, TD3, gSDE: tanh output in [-1, 1] -> the bounds
            a = low + 0.5 * (a + 1.0) * (high - low)
        return a

    value_fn = None
    if hasattr(policy, "predict_values"):  # PPO, A2C
        def value_fn(x: torch.Tensor) -> torch.Tensor:
            return policy.predict_values(x.to(device)).cpu()[:, 0]
    elif getattr(policy, "critic", None) is not None:  # SAC, TD3: V(s) = min_i Q_i(s, mu(s))
        critic = policy.critic

        def value_fn(x: torch.Tensor) -> torch.Tensor:
            xd = x.to(device)
            feats = critic.extract_features(xd, critic.features_extractor)
            q_in = torch.cat([feats, policy._predict(xd, deterministic=True)], dim=1)
            return torch.stack([q(q_in)[:, 0] for q in critic.q_networks]).min(0).values.cpu()

    std = None
    from stable_baselines3.common.distributions import DiagGaussianDistribution

    mlps: tuple[Any, Any] = (None, None)
    if isinstance(getattr(policy, "action_dist", None), DiagGaussianDistribution):
        std = torch.exp(policy.log_std).detach().cpu().numpy()
        if str(device) == "cpu":
            mlps = _sb3_mlps(policy)
    norm = None if vecnormalize is None else ObsNormalization.from_vecnormalize(vecnormalize)
    return OutsideVictim(env_id, mean_fn, value_fn=value_fn, std=std, normalization=norm,
                         source=source, attacker_hidden=attacker_hidden, seed=seed,
                         policy_mlp=mlps[0], value_mlp=mlps[1])


def from_module(module: torch.nn.Module, env_id: str, *, value: torch.nn.Module | None = None,
                std: Any = None, normalization: ObsNormalization | None = None,
                source: str = "torch module", seed: int = 0,
                attacker_hidden: tuple[int, ...] = DEFAULT_ATTACKER_HIDDEN) -> OutsideVictim:
    """A ``torch.nn.Module`` policy as a victim.

    Parameters
    ----------
    module : torch.nn.Module
        ``obs (B, D) float32 -> action (B, A)``, or a ``torch.distributions.Distribution`` whose
        ``mean`` is the deterministic action; it sees normalised observations when
        ``normalization`` is given, raw ones otherwise. Put in eval mode here.
    env_id : str
    value : torch.nn.Module, optional
        ``obs (B, D) -> V (B,)`` or ``(B, 1)``, for the critic attack.
    std : array-like, shape (A,), optional
        The policy's state-independent Gaussian std (for Robust Sarsa's sampling).
    normalization : ObsNormalization, optional
    """
    if not isinstance(module, torch.nn.Module):
        raise ValueError(f"expected a torch.nn.Module, got {type(module).__name__}")
    module.eval()
    if value is not None:
        value.eval()

    def mean_fn(x: torch.Tensor) -> torch.Tensor:
        out = module(x)
        if isinstance(out, torch.distributions.Distribution):
            out = out.mean
        if not isinstance(out, torch.Tensor):
            raise ValueError(f"the module returned {type(out).__name__}; expected an action "
                             "tensor (B, A) or a torch.distributions.Distribution")
        return out.reshape(x.shape[0], -1)

    return OutsideVictim(env_id, mean_fn, value_fn=value, std=std, normalization=normalization,
                         source=source, attacker_hidden=attacker_hidden, seed=seed,
                         policy_mlp=module if isinstance(module, torch.nn.Sequential) else None,
                         value_mlp=value if isinstance(value, torch.nn.Sequential) else None)


def from_callable(fn: Callable[[np.ndarray], Any], env_id: str, *,
                  normalization: ObsNormalization | None = None, source: str = "callable",
                  attacker_hidden: tuple[int, ...] = DEFAULT_ATTACKER_HIDDEN) -> OutsideVictim:
    """A black-box ``fn(obs (D,)) -> action (A,)`` on RAW observations as a victim.

    No gradients and no value function: only :func:`supported_attacks` run on it (random,
    snooping, optimal). With ``normalization`` the attacks perturb (and ``eps`` measures) the
    normalised observation, and ``fn`` is called on its :meth:`~ObsNormalization.denormalize`.
    """
    if not callable(fn):
        raise ValueError(f"expected a callable obs -> action, got {type(fn).__name__}")
    norm = normalization

    def mean_fn(x: torch.Tensor) -> torch.Tensor:
        xs = x.detach().cpu().numpy()
        raw = xs if norm is None else norm.denormalize(xs)
        return torch.as_tensor(np.stack([np.asarray(fn(o), np.float32).reshape(-1) for o in raw]))

    return OutsideVictim(env_id, mean_fn, normalization=norm, action_gradients=False,
                         source=source, attacker_hidden=attacker_hidden)


def as_victim(policy: Any, env_id: str | None = None, *, vecnormalize: Any = None) -> Any:
    """Turn ``policy`` into a victim the attacks understand.

    ``policy`` may be a victim already (returned as is), our :class:`~samdp.deep.agents.agent.Agent`
    (:class:`AgentVictim`), a Stable-Baselines3 model (:func:`from_sb3`), a ``torch.nn.Module``
    (:func:`from_module`), a plain callable (:func:`from_callable`) or a spec string for
    :func:`load_victim`. ``env_id`` is required for outside policies.
    """
    from samdp.deep.agents.agent import Agent

    if isinstance(policy, OutsideVictim | AgentVictim):
        return policy
    if isinstance(policy, str | Path):
        return load_victim(str(policy), env_id, vecnormalize=vecnormalize)
    if isinstance(policy, Agent):
        return AgentVictim(policy, env_id)
    if env_id is None:
        raise ValueError(f"an outside policy ({type(policy).__name__}) needs env_id, the "
                         "Gymnasium environment it acts in")
    if hasattr(policy, "policy") and hasattr(policy, "predict"):  # an SB3 BaseAlgorithm
        return from_sb3(policy, env_id, vecnormalize)
    if vecnormalize is not None:
        raise ValueError("vecnormalize is for Stable-Baselines3 models; pass normalization= to "
                         "from_module / from_callable")
    if isinstance(policy, torch.nn.Module):
        return from_module(policy, env_id)
    if callable(policy):
        return from_callable(policy, env_id)
    raise ValueError(f"cannot attack a {type(policy).__name__}: expected an Agent, a "
                     "Stable-Baselines3 model, a torch.nn.Module or a callable obs -> action")


def load_victim(spec: str, env_id: str | None = None, *, vecnormalize: Any = None,
                log: Callable[[str], None] | None = None) -> Any:
    """Load a victim from a spec string (the ``--agent`` of ``python -m samdp.deep.evaluate``).

    ``sb3:MODEL.zip`` or ``sb3:MODEL.zip,VECNORMALIZE.pkl`` (a Stable-Baselines3 model and its
    observation statistics), ``module:PATH.pt`` (a ``torch.nn.Module`` saved whole with
    ``torch.save(module, path)`` or TorchScript; unpickling runs code: load only files you
    trust), ``published:PATH.model`` (a released agent of the SA-PPO / ATLA code family,
    :func:`~samdp.deep.agents.published.load_published`; read without running pickled code; ``env_id``
    defaults to the one it was trained on), else our own agents (a run dir, ``agent.pt`` or
    ``pretrained:NAME``, returned as the :class:`~samdp.deep.agents.agent.Agent` itself). Outside
    policies need ``env_id``. ``log`` receives one line saying in which units ``eps`` is measured.

    Raises
    ------
    FileNotFoundError
        No file at the path given.
    ValueError
        An outside policy without ``env_id``; a file that is not what its prefix says (not a
        Stable-Baselines3 archive, not a saved module or VecNormalize; a
        :class:`~samdp.deep.atomic_io.DamagedFileError` for a damaged one), naming the file.
    """
    kind, _, rest = spec.partition(":")
    if kind == "published":
        from samdp.deep.agents.published import load_published

        victim = load_published(rest, env_id)
        if log is not None:
            log(eps_sentence(victim))
        return victim
    if kind not in ("sb3", "module"):
        from samdp.deep.agents.agent import load_agent

        return load_agent(spec)
    if not env_id:
        raise ValueError(f"--agent {spec}: an outside policy needs the environment (--env ID)")
    if kind == "sb3":
        model_path, _, vn = rest.partition(",")
        victim = from_sb3(model_path, env_id, vn or vecnormalize)
    else:
        path = Path(rest)
        if not path.exists():
            raise FileNotFoundError(f"no torch module at {path}")
        from samdp.deep.atomic_io import torch_load_checked

        module = torch_load_checked(path, what="saved torch module", weights_only=False,
                                    remedy="Give a file written by torch.save(module, path)")
        if not isinstance(module, torch.nn.Module):
            raise ValueError(f"{path} holds a {type(module).__name__}, not a torch.nn.Module "
                             "saved whole (torch.save(module, path)); an agent file of this "
                             "package is given as --agent PATH, without module:")
        victim = from_module(module, env_id, source=f"torch module {path}")
    if log is not None:
        log(eps_sentence(victim))
    return victim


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

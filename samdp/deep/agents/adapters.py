"""An outside policy as an :class:`~samdp.deep.agents.outside.OutsideVictim`, by its source.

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
"""

from __future__ import annotations

import json
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from samdp.deep.agents.outside import (
    DEFAULT_ATTACKER_HIDDEN,
    AgentVictim,
    ObsNormalization,
    OutsideVictim,
    eps_sentence,
)

__all__ = ["from_sb3", "from_module", "from_callable", "as_victim", "load_victim"]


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

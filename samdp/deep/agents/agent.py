"""The one ``Policy`` protocol (MLP and LSTM agents), the trained ``Agent``, and agent files.

Usage, on RAW environment observations (the agent applies its saved, frozen normaliser)::

    agent = load_agent("pretrained:hopper-ppo")          # or a run dir, or a path to agent.pt
    state = agent.initial_state()                        # None for MLP agents
    action, state = agent.act(obs, state, deterministic=True)

For attacks, which perturb NORMALISED observations: ``agent.normalize(obs_raw)`` gives the
normalised observation, ``agent.act_normalized(obs_norm, state)`` acts on a (perturbed) normalised
observation, and the differentiable torch pieces are ``agent.policy_mean(obs_norm_t, state)``,
``agent.policy_std()`` and ``agent.value(obs_norm_t, value_state)``.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import json
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np
import torch

from samdp.deep.atomic_io import DamagedFileError, torch_archive_root, torch_load_checked, torch_save_atomic
from samdp.deep.engine.networks import LSTMState, make_networks
from samdp.deep.engine.normalize import ObsNormalizer

__all__ = ["Policy", "Agent", "save_agent", "load_agent", "agent_digest", "AGENT_FORMAT",
           "PRETRAINED", "PRETRAINED_DIR", "pretrained_sources"]

AGENT_FORMAT = "samdp.deep.agent/1"
#: The folder of the shipped agents, one sub-folder per agent.
PRETRAINED_DIR = Path(__file__).resolve().parents[1] / "pretrained"
#: Names of the shipped agents (``pretrained:NAME``): the folders of ``samdp/deep/pretrained/``
#: holding an ``agent.pt``, so that shipping an agent is adding its folder.
PRETRAINED = tuple(sorted(p.parent.name for p in PRETRAINED_DIR.glob("*/agent.pt")))


def pretrained_sources(root: str | Path = PRETRAINED_DIR) -> dict[str, dict[str, str]]:
    """``{name: {"setup": ENV/METHOD, "trial": ID}}``: the benchmark-sweep trial each shipped
    agent of ``root`` is (its ``source.json``), for the agents that come from a sweep."""
    return {p.parent.name: json.loads(p.read_text())
            for p in sorted(Path(root).glob("*/source.json"))}


@runtime_checkable
class Policy(Protocol):
    """Anything that acts: ``act(obs, state, deterministic) -> (action, state)``.

    ``state`` is opaque (None for memoryless policies); ``initial_state()`` starts an episode, and
    passing ``state=None`` to ``act`` means the same.
    """

    def initial_state(self, batch: int = 1) -> Any: ...

    def act(self, obs: np.ndarray, state: Any = None,
            deterministic: bool = True) -> tuple[np.ndarray, Any]: ...


def library_version() -> str:
    try:
        return importlib.metadata.version("samdp")
    except importlib.metadata.PackageNotFoundError:  # running from a source tree
        return "unknown"


class Agent:
    """A trained Gaussian policy with its value net and frozen observation normaliser.

    Parameters
    ----------
    policy_net, value_net : torch.nn.Module
        Networks on normalised observations (see :mod:`samdp.deep.engine.networks`).
    normalizer : ObsNormalizer
        Observation statistics; frozen here (``act`` never updates them).
    action_low, action_high : ndarray, shape (act_dim,)
        Environment action bounds; ``act`` clips its output to them.
    arch : dict
        Architecture dict for :func:`samdp.deep.engine.networks.make_networks`.
    meta : dict
        Provenance saved with the agent (env id, method, steps trained, config, version).
    """

    def __init__(self, policy_net: torch.nn.Module, value_net: torch.nn.Module,
                 normalizer: ObsNormalizer, action_low: np.ndarray, action_high: np.ndarray,
                 arch: dict, meta: dict | None = None, seed: int = 0) -> None:
        self.policy_net = policy_net.eval()
        self.value_net = value_net.eval()
        self.normalizer = normalizer
        self.normalizer.frozen = True
        self.action_low = np.asarray(action_low, dtype=np.float32)
        self.action_high = np.asarray(action_high, dtype=np.float32)
        self.arch = dict(arch)
        self.meta = dict(meta or {})
        self._rng = np.random.default_rng(seed)

    # -- protocol ---------------------------------------------------------------------------
    @property
    def recurrent(self) -> bool:
        return bool(getattr(self.policy_net, "recurrent", False))

    @property
    def obs_dim(self) -> int:
        return int(self.arch["obs_dim"])

    @property
    def act_dim(self) -> int:
        return int(self.arch["act_dim"])

    def initial_state(self, batch: int = 1) -> LSTMState | None:
        """Policy state at an episode start: None (MLP) or zero ``LSTMState`` ``(1, batch, H)``."""
        return self.policy_net.initial_state(batch) if self.recurrent else None

    def normalize(self, obs_raw: np.ndarray) -> np.ndarray:
        """Raw observation(s) ``(..., obs_dim)`` -> normalised float32, with frozen statistics."""
        return self.normalizer(obs_raw, update=False)

    def act(self, obs: np.ndarray, state: LSTMState | None = None,
            deterministic: bool = True) -> tuple[np.ndarray, LSTMState | None]:
        """Act on raw observation(s) ``(obs_dim,)`` or ``(B, obs_dim)``; returns clipped action(s).

        ``state=None`` starts a new episode. Deterministic actions are the Gaussian mean.
        """
        return self.act_normalized(self.normalize(obs), state, deterministic)

    def act_normalized(self, obs_norm: np.ndarray, state: LSTMState | None = None,
                       deterministic: bool = True) -> tuple[np.ndarray, LSTMState | None]:
        """As :meth:`act`, on already-normalised (possibly perturbed) observations."""
        x = np.asarray(obs_norm, dtype=np.float32)
        single = x.ndim == 1
        if x.shape[-1] != self.obs_dim:
            raise ValueError(f"observation has dimension {x.shape[-1]}, agent expects "
                             f"{self.obs_dim}")
        xb = torch.from_numpy(x.reshape(-1, self.obs_dim))
        with torch.no_grad():
            mean, state = self.policy_mean(xb, state)
            mean = mean.numpy()
            if not deterministic:
                std = self.policy_std().numpy()
                mean = mean + std * self._rng.standard_normal(mean.shape).astype(np.float32)
        a = np.clip(mean, self.action_low, self.action_high)
        return (a[0] if single else a), state

    # -- differentiable pieces, on normalised observations (for attacks) ----------------------
    def policy_mean(self, obs_norm: torch.Tensor, state: LSTMState | None = None
                    ) -> tuple[torch.Tensor, LSTMState | None]:
        """Action mean ``(B, act_dim)`` for normalised ``obs_norm`` ``(B, obs_dim)``, one step.

        For an LSTM agent ``state`` is the policy state (None: episode start) and the new state
        is returned; for an MLP agent the state is None.
        """
        return self._one_step(self.policy_net, obs_norm, state)

    def policy_std(self) -> torch.Tensor:
        """State-independent action std ``(act_dim,)``."""
        return torch.exp(self.policy_net.log_std)

    def value(self, obs_norm: torch.Tensor, state: LSTMState | None = None
              ) -> tuple[torch.Tensor, LSTMState | None]:
        """``V`` ``(B,)`` of normalised ``obs_norm`` ``(B, obs_dim)``; LSTM: value-net state."""
        return self._one_step(self.value_net, obs_norm, state)

    def _one_step(self, net: torch.nn.Module, obs_norm: torch.Tensor, state: LSTMState | None
                  ) -> tuple[torch.Tensor, LSTMState | None]:
        """``net`` on one step of ``obs_norm`` ``(B, obs_dim)``: its output ``(B, ...)`` and, for an
        LSTM agent, the state after the step (``state`` None: zeros, an episode start)."""
        if not self.recurrent:
            return net(obs_norm), None
        out, state = net(obs_norm[:, None, :], state)
        return out[:, 0], state

    def initial_value_state(self, batch: int = 1) -> LSTMState | None:
        return self.value_net.initial_state(batch) if self.recurrent else None

    def __repr__(self) -> str:
        return (f"Agent({self.arch['kind']}, env={self.meta.get('env_id')}, "
                f"steps={self.meta.get('steps')})")


# -- files ----------------------------------------------------------------------------------


def agent_payload(policy_net: torch.nn.Module, value_net: torch.nn.Module,
                  normalizer: ObsNormalizer, action_low: np.ndarray, action_high: np.ndarray,
                  arch: dict, meta: dict) -> dict:
    """The dict stored in ``agent.pt`` (tensors and plain Python only: loads with weights_only)."""
    rms = normalizer.rms
    return {
        "format": AGENT_FORMAT,
        "version": library_version(),
        "arch": dict(arch),
        "policy": {k: v.detach().clone() for k, v in policy_net.state_dict().items()},
        "value": {k: v.detach().clone() for k, v in value_net.state_dict().items()},
        "normalizer": {"mean": torch.from_numpy(rms.mean.copy()),
                       "var": torch.from_numpy(rms.var.copy()), "count": int(rms.count),
                       "clip": normalizer.clip, "eps": normalizer.eps},
        "action_low": torch.from_numpy(np.asarray(action_low, np.float32)),
        "action_high": torch.from_numpy(np.asarray(action_high, np.float32)),
        "meta": meta,
    }


def save_agent(agent: Agent, path: str | Path) -> None:
    """Write ``agent`` to ``path`` (an ``agent.pt`` file), atomically: a reader or a killed
    writer never leaves a partial file (:func:`samdp.deep.atomic_io.torch_save_atomic`)."""
    torch_save_atomic(agent_payload(agent.policy_net, agent.value_net, agent.normalizer,
                                    agent.action_low, agent.action_high, agent.arch, agent.meta),
                      path)


def _resolve(path: str | Path) -> Path:
    s = str(path)
    if s.startswith("pretrained:"):
        name = s.split(":", 1)[1]
        if name not in PRETRAINED:
            raise ValueError(f"unknown pretrained agent {name!r}; available: {', '.join(PRETRAINED)}")
        return PRETRAINED_DIR / name / "agent.pt"
    p = Path(path)
    if p.is_dir():
        p = p / "agent.pt"
    if not p.exists():
        raise FileNotFoundError(f"no agent file at {p} (expected a run dir containing agent.pt, "
                                f"a path to agent.pt, or 'pretrained:NAME')")
    return p


def agent_from_payload(d: dict, seed: int = 0) -> Agent:
    """The :class:`Agent` of an ``agent.pt`` payload (:func:`agent_payload`)."""
    if not isinstance(d, dict) or d.get("format") != AGENT_FORMAT:
        fmt = d.get("format") if isinstance(d, dict) else type(d).__name__
        raise ValueError(f"not a samdp agent file (format {fmt!r}, expected {AGENT_FORMAT!r})")
    arch = d["arch"]
    pol, val = make_networks(arch)
    pol.load_state_dict(d["policy"])
    val.load_state_dict(d["value"])
    nz = d["normalizer"]
    norm = ObsNormalizer(arch["obs_dim"], clip=nz["clip"], eps=nz["eps"])
    norm.rms.load_state_dict({"mean": nz["mean"].numpy(), "var": nz["var"].numpy(),
                              "count": nz["count"]})
    return Agent(pol, val, norm, d["action_low"].numpy(), d["action_high"].numpy(), arch,
                 d.get("meta", {}), seed=seed)


def load_agent(path: str | Path, seed: int = 0) -> Agent:
    """Load an agent from a run directory, an ``agent.pt`` path, ``"pretrained:NAME"`` or
    ``"published:PATH"`` (a released ``.model`` file of the SA-PPO / ATLA code family, on its
    family's ``-v5`` environment: :func:`samdp.deep.agents.published.load_published`).

    ``NAME`` is one of :data:`PRETRAINED`. ``seed`` seeds the agent's stochastic actions.

    Raises
    ------
    FileNotFoundError
        No agent file there.
    samdp.deep.atomic_io.DamagedFileError
        (a ``ValueError``) The file is empty, cut short, or not a samdp agent file.
    ValueError
        The file is a run's training checkpoint (``checkpoint.pt``), not its agent; or ``NAME``
        of ``pretrained:NAME`` is unknown.
    """
    if str(path).startswith("published:"):
        from samdp.deep.agents.published import load_published

        return load_published(str(path).split(":", 1)[1], seed=seed)
    p = _resolve(path)
    remedy = (f"Re-train (or re-run the sweep trial that wrote it), or load a snapshot from "
              f"{p.parent / 'checkpoints'}/ if the run has one.")
    try:
        d = torch_load_checked(p, what="agent file", remedy=remedy, weights_only=True)
    except DamagedFileError:
        if torch_archive_root(p) == "checkpoint":  # intact: torch.save names it after the file
            raise ValueError(f"{p} is a training checkpoint (what train --resume continues), not "
                             f"an agent file: give the run folder {p.parent} or its agent.pt, or "
                             f"a snapshot from {p.parent / 'checkpoints'}/") from None
        raise
    try:
        return agent_from_payload(d, seed=seed)
    except (ValueError, KeyError, RuntimeError, TypeError, AttributeError) as e:
        raise DamagedFileError(p, f"not a samdp agent file: {type(e).__name__}: {e}",
                               remedy) from e


def agent_digest(agent: Any) -> str | None:
    """SHA-256 (16 hex) of an agent's parameters and normaliser statistics, in a fixed order:
    equal digests mean the same policy, value net and normaliser. ``None`` for a victim without
    torch networks to read (an outside policy known only as a callable)."""
    nets = [n for n in (getattr(agent, "policy_net", None), getattr(agent, "value_net", None))
            if n is not None and hasattr(n, "state_dict")]
    if not nets:
        return None
    h = hashlib.sha256()
    for net in nets:
        for k, v in sorted(net.state_dict().items()):
            h.update(k.encode())
            h.update(v.detach().cpu().contiguous().numpy().tobytes())
    rms = getattr(getattr(agent, "normalizer", None), "rms", None)
    if rms is not None:
        for k, v in sorted(rms.state_dict().items()):
            h.update(k.encode())
            h.update(np.asarray(v, dtype=np.float64).tobytes())
    return h.hexdigest()[:16]

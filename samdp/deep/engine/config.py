"""PPO configuration: one frozen dataclass, its presets and config files.

The layers of a run's config (defaults < method < preset ``configs/<env>_<method>.json``, from the
paper's hyperparameter table < config file < explicit steps/seed < overrides) are merged by
:func:`samdp.deep.resolve_config`; every value is checked by
:func:`samdp.deep.cli_args.coerce_fields`.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from samdp.checks import check_values
from samdp.deep.cli_args import coerce_fields, load_yaml
from samdp.deep.envs.ids import env_family

__all__ = ["PPOConfig", "preset_path", "load_config_file", "config_from_dict", "ppo_part"]

CONFIG_DIR = Path(__file__).resolve().parents[1] / "configs"


@dataclass(frozen=True)
class PPOConfig:
    """Hyperparameters of one PPO run (reference values from the ATLA/SA-PPO code).

    Attributes
    ----------
    env_id : str
        Gymnasium id with a Box action space, e.g. "Hopper-v5".
    method : str
        Registered training method ("ppo", "ppo-lstm", ...; see :mod:`samdp.deep.methods`).
    network : str
        "mlp" (64-64 tanh) or "lstm" (embed 64 -> LSTM 64 -> linear).
    total_steps : int
        Environment steps to train for (all envs together); rounded up to whole iterations.
    seed : int
        Seed of torch, numpy and the environments.
    num_envs : int
        Parallel environments (reference: 1 actor).
    num_steps : int
        Steps per environment per iteration (reference: 2048).
    num_minibatches : int
        Minibatches per epoch (reference: 32). For LSTM, minibatches of whole BPTT chunks
        (capped by the number of chunks); the LSTM preset uses 1 (full batch, as the reference).
    epochs : int
        Passes over each batch (reference: 10 for the policy and 10 for the value net).
    gamma, gae_lambda : float
        Discount and GAE lambda (0.99, 0.95).
    clip_eps : float
        PPO ratio clip (0.2).
    clip_value : bool
        Clip the value update around the old values (reference: off for Hopper).
    value_clip_eps : float
        Value clip range, in scaled-reward units (0.2).
    policy_lr, value_lr : float
        Adam learning rates of the policy and value networks.
    anneal_lr : bool
        Anneal both learning rates linearly to 0 over ``num_iterations``.
    adam_eps : float
        Adam epsilon (1e-5).
    entropy_coef : float
        Entropy bonus coefficient (0 for vanilla PPO).
    max_grad_norm : float
        Gradient-norm clip per network; 0 disables it (reference: no clipping).
    init_log_std : float
        Initial log-std of the Gaussian policy (0; HalfCheetah log 0.5).
    hidden : tuple of int
        MLP hidden widths (64, 64); for LSTM the first entry is the embed/LSTM width.
    bptt_len : int
        LSTM truncated-BPTT chunk length, in steps (100).
    obs_clip : float
        Clip of normalised observations (10, normalised units).
    reward_clip : float
        Clip of scaled rewards (10).
    normalize_advantages : bool
        Normalise advantages per minibatch.
    threads : int
        Threads of torch and of the BLAS/OpenMP pools (:func:`samdp.deep.engine.threads.set_threads`;
        1 is fastest for these small nets and makes results independent of the core count).
    checkpoint_every : int
        Iterations between checkpoints (0: only at the end).
    tensorboard : bool
        Also write TensorBoard events (the CSV log is always written).
    vectorization : str
        "sync" (gymnasium SyncVectorEnv) or "async" (subprocesses).
    max_episode_steps : int
        Time limit of training episodes, in steps; 0 keeps the environment's own (1000 for
        MuJoCo). Reaching it is a truncation, bootstrapped.
    """

    env_id: str = "Hopper-v5"
    method: str = "ppo"
    network: str = "mlp"
    total_steps: int = 2_000_000
    seed: int = 0
    num_envs: int = 1
    num_steps: int = 2048
    num_minibatches: int = 32
    epochs: int = 10
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_eps: float = 0.2
    clip_value: bool = False
    value_clip_eps: float = 0.2
    policy_lr: float = 3e-4
    value_lr: float = 2.5e-4
    anneal_lr: bool = True
    adam_eps: float = 1e-5
    entropy_coef: float = 0.0
    max_grad_norm: float = 0.0
    init_log_std: float = 0.0
    hidden: tuple[int, ...] = field(default=(64, 64))
    bptt_len: int = 100
    obs_clip: float = 10.0
    reward_clip: float = 10.0
    normalize_advantages: bool = True
    threads: int = 1
    checkpoint_every: int = 50
    tensorboard: bool = True
    vectorization: str = "sync"
    max_episode_steps: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "hidden", tuple(int(h) for h in self.hidden))
        pos = ["num_envs", "num_steps", "num_minibatches", "epochs", "bptt_len", "threads"]
        for name in pos:
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        check_values({"total_steps": self.total_steps, "seed": self.seed})
        for name in ["gamma", "gae_lambda"]:
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {getattr(self, name)}")
        for name in ["clip_eps", "value_clip_eps", "policy_lr", "value_lr", "adam_eps",
                     "obs_clip", "reward_clip"]:
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        for name in ["entropy_coef", "max_grad_norm", "checkpoint_every", "max_episode_steps"]:
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if self.network not in ("mlp", "lstm"):
            raise ValueError(f"network must be 'mlp' or 'lstm', got {self.network!r}")
        if self.vectorization not in ("sync", "async"):
            raise ValueError(f"vectorization must be 'sync' or 'async', got {self.vectorization!r}")
        if not self.hidden or min(self.hidden) < 1:
            raise ValueError(f"hidden must be positive widths, got {self.hidden}")
        if self.network == "mlp" and self.num_minibatches > self.batch_size:
            raise ValueError(f"num_minibatches ({self.num_minibatches}) exceeds the batch "
                             f"size ({self.batch_size})")

    @property
    def batch_size(self) -> int:
        """Environment steps per iteration, ``num_steps * num_envs``."""
        return self.num_steps * self.num_envs

    @property
    def num_iterations(self) -> int:
        """Iterations to reach ``total_steps`` (rounded up)."""
        return max(1, math.ceil(self.total_steps / self.batch_size))

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["hidden"] = list(self.hidden)
        return d


def ppo_part(config: PPOConfig) -> PPOConfig:
    """The :class:`PPOConfig` fields of ``config`` (an instance of a subclass) as a plain
    :class:`PPOConfig`, e.g. the base of a learned adversary's config (``dataclasses.replace``)."""
    return PPOConfig(**{f.name: getattr(config, f.name) for f in dataclasses.fields(PPOConfig)})


def config_from_dict(cls: type, d: Mapping[str, Any], where: str = "config") -> Any:
    """Build a config dataclass from a mapping, every value checked and converted by
    :func:`samdp.deep.cli_args.coerce_fields` (unknown keys and wrong types raise ``ValueError``),
    then range-checked by the class."""
    return cls(**coerce_fields(cls, d, where, what="config key"))


def preset_path(env_id: str, method: str) -> Path:
    """``configs/<env>_<method>.json``, with ``<env>`` the lower-case family of the id
    (:func:`samdp.deep.envs.ids.env_family`)."""
    base = env_family(env_id).lower()
    return CONFIG_DIR / f"{base}_{method}.json"


def load_config_file(path: str | Path) -> dict[str, Any]:
    """Read a JSON or YAML config file into a dict (values unchecked: see
    :func:`config_from_dict`); YAML numbers like ``1e-4`` are read as numbers."""
    p = Path(path)
    if not p.exists():
        raise ValueError(f"config file {p} does not exist")
    if p.is_dir():
        raise ValueError(f"config file {p} is a folder; give a JSON or YAML file")
    try:
        text = p.read_text()
    except UnicodeDecodeError:
        raise ValueError(f"config file {p} is not text (a binary file?); give a JSON or YAML "
                         "file") from None
    try:
        d = load_yaml(text) if p.suffix in (".yaml", ".yml") else json.loads(text)
    except ValueError as e:  # json.JSONDecodeError and yaml.YAMLError
        raise ValueError(f"config file {p} cannot be read: {e}") from None
    if not isinstance(d, dict):
        raise ValueError(f"config file {p} must hold a mapping of key: value")
    d.pop("_comment", None)
    return d

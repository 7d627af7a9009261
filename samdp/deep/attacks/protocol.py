"""The one ``Attack`` protocol, per-environment radii, and the base class of every attack.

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

from samdp.deep.attacks.projection import project_linf
from samdp.deep.envs.ids import env_family

__all__ = ["Attack", "DEFAULT_EPS", "default_eps", "BaseAttack", "as_batch"]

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

"""Running observation normalisation and reward scaling (numpy only).

Matches the reference PPO (Engstrom et al. 2020, "Implementation Matters in Deep Policy Gradients",
https://arxiv.org/abs/2005.12729, whose ``ZFilter``/``RewardFilter`` the ATLA code inherits):

- observations: ``clip((o - mean) / (std + 1e-8), -10, 10)`` with running statistics updated on every
  clean training observation and FROZEN at test time (``ObsNormalizer.frozen``);
- rewards: divided by the running std of the discounted return (not centred), clipped to +-10.

Statistics are kept in float64 (Welford / Chan parallel update) so that millions of updates do not
drift; normalised outputs are float32, the dtype the networks use.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["RunningMeanStd", "ObsNormalizer", "RewardScaler"]


def _clip(x: np.ndarray, c: float) -> np.ndarray:
    """``np.clip(x, -c, c)`` (same values, NaN included) without its Python-level dispatch,
    which costs more than the arithmetic at the rollout's batch of one."""
    return np.minimum(np.maximum(x, -c), c)


#: an ``eps`` up to which ``float32(x / (1 + eps)) == x`` for every float32 ``x`` (half an ulp
#: is at least ``2**-25`` of ``|x|``): :class:`ObsNormalizer` with no statistics is its clip
_IDENTITY_EPS = 2.0**-26


def _welford(mean: Any, var: Any, n: int, x: Any) -> tuple[Any, Any]:
    """Mean and population variance after adding ``x`` as the ``n``-th sample (``n >= 2``):
    one Welford step, the same operations on Python floats and on numpy arrays."""
    delta = x - mean
    mean = mean + delta / n
    return mean, var + (delta * (x - mean) - var) / n


class RunningMeanStd:
    """Running mean and variance of vectors of a fixed shape.

    ``var`` holds the population variance (exact parallel update, float64); ``std`` follows the
    reference's sample-std convention.

    Parameters
    ----------
    shape : tuple of int
        Shape of one sample (e.g. ``(obs_dim,)``; ``()`` for scalars).
    """

    def __init__(self, shape: tuple[int, ...] = ()) -> None:
        self.shape = tuple(shape)
        self.mean = np.zeros(self.shape, dtype=np.float64)
        self.var = np.ones(self.shape, dtype=np.float64)
        self.count = 0

    def update(self, x: np.ndarray) -> None:
        """Add a batch ``x`` of shape ``(n, *shape)`` (Chan et al. parallel update)."""
        x = np.asarray(x, dtype=np.float64).reshape((-1, *self.shape))
        n = x.shape[0]
        if n == 0:
            return
        if n == 1:  # Welford step; the common case in the rollout loop (no numpy reductions)
            x = x[0]
            self.count += 1
            if self.count == 1:
                self.mean, self.var = x.copy(), np.zeros(self.shape)
                return
            self.mean, self.var = _welford(self.mean, self.var, self.count, x)
            return
        b_mean = x.mean(axis=0)
        b_var = x.var(axis=0)
        if self.count == 0:
            self.mean, self.var, self.count = b_mean, b_var, n
            return
        tot = self.count + n
        delta = b_mean - self.mean
        m2 = self.var * self.count + b_var * n + delta**2 * self.count * n / tot
        self.mean = self.mean + delta * n / tot
        self.var = m2 / tot
        self.count = tot

    def update_scalar(self, x: float) -> float:
        """:meth:`update` with one sample of a scalar statistic (``shape == ()``) in Python
        floats, returning the new :attr:`std`: the same IEEE double operations, without numpy's
        per-call cost on 0-d arrays."""
        self.count += 1
        n = self.count
        if n == 1:
            mean, var, std = x, 0.0, abs(x)
        else:
            mean, var = _welford(float(self.mean), float(self.var), n, x)
            std = math.sqrt(var * (n / (n - 1)))
        self.mean, self.var = np.float64(mean), np.float64(var)
        return std

    @property
    def std(self) -> np.ndarray:
        """Standard deviation as the reference ``RunningStat`` defines it, shape ``shape``.

        Sample std (``n - 1`` in the denominator) for ``n >= 2``; ``|mean|`` after one sample (so the
        very first reward scales to +-1 instead of exploding); 1 before any sample.
        """
        if self.count == 0:
            return np.ones(self.shape)
        if self.count == 1:
            return np.abs(self.mean)
        return np.sqrt(self.var * (self.count / (self.count - 1)))

    def state_dict(self) -> dict[str, Any]:
        return {"mean": self.mean.copy(), "var": self.var.copy(), "count": int(self.count)}

    def load_state_dict(self, d: dict[str, Any]) -> None:
        self.mean = np.array(d["mean"], dtype=np.float64).reshape(self.shape)
        self.var = np.array(d["var"], dtype=np.float64).reshape(self.shape)
        self.count = int(d["count"])


class ObsNormalizer:
    """Observation normaliser ``clip((o - mean) / (std + eps), -clip, clip)``.

    Parameters
    ----------
    obs_dim : int
        Observation dimension.
    clip : float
        Clip of the normalised observation, in normalised units (reference: 10).
    eps : float
        Added to the std (reference ZFilter: 1e-8).

    Notes
    -----
    ``__call__(obs, update=True)`` first adds ``obs`` to the statistics (unless ``frozen``), then
    normalises, as the reference ZFilter does. At test time the agent sets ``frozen = True``; a frozen
    normaliser never changes, whatever ``update`` says.
    """

    def __init__(self, obs_dim: int, clip: float = 10.0, eps: float = 1e-8) -> None:
        self.rms = RunningMeanStd((int(obs_dim),))
        self.clip = float(clip)
        self.eps = float(eps)
        self.frozen = False

    @property
    def obs_dim(self) -> int:
        return self.rms.shape[0]

    def __call__(self, obs: np.ndarray, update: bool = False) -> np.ndarray:
        """Normalise ``obs`` of shape ``(..., obs_dim)``; returns float32 of the same shape."""
        if (self.frozen and self.rms.count == 0 and type(obs) is np.ndarray
                and obs.dtype == np.float32 and self.eps <= _IDENTITY_EPS
                and obs.shape[-1] == self.obs_dim and not self.rms.mean.any()):
            # frozen at no statistics (mean 0, std 1): the float64 division by 1 + eps rounds
            # back to every float32 input, so the result is the clip alone (same values)
            return _clip(obs, np.float32(self.clip)).astype(np.float32)
        obs = np.asarray(obs, dtype=np.float64)
        if obs.shape[-1] != self.obs_dim:
            raise ValueError(f"observation has last dimension {obs.shape[-1]}, "
                             f"the normaliser expects {self.obs_dim}")
        if update and not self.frozen:
            self.rms.update(obs.reshape(-1, self.obs_dim))
        out = (obs - self.rms.mean) / (self.rms.std + self.eps)
        return _clip(out, self.clip).astype(np.float32)

    def state_dict(self) -> dict[str, Any]:
        return {"rms": self.rms.state_dict(), "clip": self.clip, "eps": self.eps}

    def load_state_dict(self, d: dict[str, Any]) -> None:
        self.rms.load_state_dict(d["rms"])
        self.clip = float(d["clip"])
        self.eps = float(d["eps"])


class RewardScaler:
    """Divide rewards by the running std of the discounted return, then clip.

    Parameters
    ----------
    num_envs : int
        Number of parallel environments (one running return each).
    gamma : float
        Discount of the return whose std is tracked (the PPO gamma).
    clip : float
        Clip of the scaled reward (reference: 10).

    Notes
    -----
    As in the reference ``RewardFilter``: ``ret = gamma * ret + r`` is updated before scaling, the
    reward is divided by ``std(ret) + 1e-8`` without centring, and ``ret`` restarts at 0 after an
    episode end (termination or truncation).
    """

    def __init__(self, num_envs: int, gamma: float, clip: float = 10.0, eps: float = 1e-8) -> None:
        self.rms = RunningMeanStd(())
        self.ret = np.zeros(int(num_envs), dtype=np.float64)
        self.gamma = float(gamma)
        self.clip = float(clip)
        self.eps = float(eps)

    def __call__(self, r_t: np.ndarray, done_t: np.ndarray) -> np.ndarray:
        """Scale rewards ``r_t`` (shape ``(num_envs,)``); ``done_t`` marks episode ends."""
        if self.ret.shape == (1,) and np.shape(r_t) == (1,):
            return self._call_one(float(r_t[0]), bool(done_t[0]))
        self.ret = self.ret * self.gamma + r_t
        self.rms.update(self.ret)
        out = _clip(r_t / (self.rms.std + self.eps), self.clip)
        self.ret = np.where(done_t, 0.0, self.ret)
        return out.astype(np.float32)

    def _call_one(self, r: float, done: bool) -> np.ndarray:
        """:meth:`__call__` for one environment in Python floats: the same IEEE double operations
        in the same order (:meth:`RunningMeanStd.update_scalar`), without numpy's per-call cost on
        one-element arrays (tested equal bit for bit)."""
        ret = float(self.ret[0]) * self.gamma + r
        std = self.rms.update_scalar(ret)
        out = min(max(r / (std + self.eps), -self.clip), self.clip)
        self.ret = np.array([0.0 if done else ret])
        return np.array([out], dtype=np.float32)

    def state_dict(self) -> dict[str, Any]:
        return {"rms": self.rms.state_dict(), "ret": self.ret.copy()}

    def load_state_dict(self, d: dict[str, Any]) -> None:
        self.rms.load_state_dict(d["rms"])
        ret = np.asarray(d["ret"], dtype=np.float64)
        if ret.shape == self.ret.shape:
            self.ret = ret

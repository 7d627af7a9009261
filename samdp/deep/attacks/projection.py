"""The one projection onto the l_inf ball, used by every attack and by the SA regulariser.

Perturbations act on NORMALISED observations; ``eps`` is in normalised units.
"""

from __future__ import annotations

from typing import Any, TypeVar

import numpy as np
import torch

__all__ = ["project_linf", "linf_bounds", "clamp_box"]

ArrayT = TypeVar("ArrayT")


def project_linf(x_hat: ArrayT, x: ArrayT, eps: float | ArrayT) -> ArrayT:
    """Euclidean projection of ``x_hat`` onto the box ``[x - eps, x + eps]`` (clamp).

    Parameters
    ----------
    x_hat : Tensor or ndarray, shape (..., d)
        Candidate perturbed observations.
    x : Tensor or ndarray, same shape as ``x_hat``
        Clean observations (ball centres).
    eps : float, Tensor or ndarray broadcastable to ``x``
        l_inf radius, non-negative, in normalised-observation units. A per-sample radius of shape
        (B,) must be given as (B, 1) to broadcast.

    Returns
    -------
    Tensor or ndarray
        Same type and shape as ``x_hat``; every element within ``eps`` of ``x``. For torch inputs
        the result is differentiable (gradient 1 inside the box, 0 where clamped).

    Raises
    ------
    ValueError
        If ``eps`` is negative or NaN, or the shapes of ``x_hat`` and ``x`` differ.
    """
    if tuple(np.shape(x_hat)) != tuple(np.shape(x)):
        raise ValueError(f"x_hat {tuple(np.shape(x_hat))} and x {tuple(np.shape(x))} must have "
                         "the same shape")
    if isinstance(x_hat, torch.Tensor):
        e = torch.as_tensor(eps, dtype=x_hat.dtype, device=x_hat.device)
        if bool(torch.isnan(e).any()) or bool((e < 0).any()):
            raise ValueError(f"eps must be non-negative, got {eps}")
        x = torch.as_tensor(x, dtype=x_hat.dtype, device=x_hat.device)
        return torch.minimum(torch.maximum(x_hat, x - e), x + e)
    x_hat_a = np.asarray(x_hat)
    dtype = x_hat_a.dtype if np.issubdtype(x_hat_a.dtype, np.floating) else np.float64
    lo, hi = linf_bounds(x, eps, dtype)
    return clamp_box(x_hat_a, lo, hi, x_hat_a.dtype)


def linf_bounds(x: np.ndarray, eps: float | np.ndarray, dtype: Any = np.float32
                ) -> tuple[np.ndarray, np.ndarray]:
    """Bounds ``(x - eps, x + eps)`` of the l_inf box around ``x`` (numpy, ``eps`` cast to
    ``dtype``), for projecting many times onto one box with :func:`clamp_box` (PGD steps):
    :func:`project_linf` is ``clamp_box(x_hat, *linf_bounds(x, eps))``.

    Raises
    ------
    ValueError
        If ``eps`` is negative or NaN.
    """
    if isinstance(eps, float | int | np.floating | np.integer):  # one radius: checked in Python
        if not eps >= 0:
            raise ValueError(f"eps must be non-negative, got {eps}")
        e = np.dtype(dtype).type(eps)
    else:
        e = np.asarray(eps, dtype=dtype)
        if np.isnan(e).any() or (e < 0).any():
            raise ValueError(f"eps must be non-negative, got {eps}")
    x_a = np.asarray(x)
    return x_a - e, x_a + e


def clamp_box(x_hat: np.ndarray, lo: np.ndarray, hi: np.ndarray, dtype: Any = np.float32
              ) -> np.ndarray:
    """``x_hat`` clamped into ``[lo, hi]`` (bounds from :func:`linf_bounds`), as ``dtype``."""
    return np.minimum(np.maximum(x_hat, lo), hi).astype(dtype, copy=False)

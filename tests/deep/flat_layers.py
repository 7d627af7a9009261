"""Checking a numpy regulariser's parameter gradients against autograd (``test_fast_paths.py``,
``test_numpy_convex.py``): a torch MLP's layers in the flat-vector layout of
:mod:`samdp.deep.engine.numpy_nets` and the comparison of what the numpy code wrote into them."""

from __future__ import annotations

import numpy as np
import torch


def flat_layers(net: torch.nn.Module) -> tuple[list[torch.nn.Linear], list[tuple]]:
    """``net``'s ``nn.Linear`` layers and, for each, ``(w (out, in), b, gw, gb)``: the weights
    shared with torch, the gradient buffers NaN until the numpy code writes them."""
    linears = [m for m in net.modules() if isinstance(m, torch.nn.Linear)]
    return linears, [(m.weight.detach().numpy(), m.bias.detach().numpy(),
                      np.full(tuple(m.weight.shape), np.nan, np.float32),
                      np.full(tuple(m.bias.shape), np.nan, np.float32)) for m in linears]


def assert_grads_match(pairs: list[tuple[torch.Tensor, np.ndarray]], linears, layers,
                       by_id: dict[int, torch.Tensor]) -> None:
    """Each ``(autograd, numpy)`` gradient of ``pairs`` and of every layer (autograd's by the
    parameter's ``id`` in ``by_id``) agree to 1e-4 of the largest autograd entry."""
    pairs = list(pairs)
    for m, (_, _, gw, gb) in zip(linears, layers, strict=True):
        pairs += [(by_id[id(m.weight)], gw), (by_id[id(m.bias)], gb)]
    for ref, got in pairs:
        scale = float(ref.abs().max()) + 1e-12
        np.testing.assert_allclose(got, ref.numpy(), rtol=0, atol=1e-4 * scale)

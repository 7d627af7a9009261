"""Sound output bounds of a feed-forward MLP over an l_inf ball: IBP and CROWN.

Given a network ``f`` made of ``nn.Linear`` layers and elementwise activations (``nn.Tanh``,
``nn.ReLU``, ``nn.Identity``) and a batch of l_inf balls ``{x : |x - x0|_inf <= eps}``, these
functions return elementwise ``lower <= f(x) <= upper`` for every ``x`` in the ball, as a
:class:`Bounds` of shape ``(B, k)``. Everything is plain torch, batched and differentiable (with
respect to the network's parameters, ``x0`` and ``eps``), so a bound can sit inside a training loss
(the SA regulariser of SA-PPO, :mod:`samdp.deep.methods.sa_reg`; the Robust Sarsa regulariser).

Methods (``method=``):

``"ibp"``
    Interval bound propagation (Gowal et al. 2018, https://arxiv.org/abs/1810.12715): push a box
    through the network in centre/radius form; monotone activations map endpoints to endpoints.
    Cheapest (one forward pass of twice the width); loosest for deep or wide nets.
``"crown-ibp"`` (default)
    CROWN-IBP (Zhang et al. 2020, https://arxiv.org/abs/1906.06316): pre-activation bounds of the
    hidden layers from IBP, then one CROWN backward pass for the output. This is what the SA-PPO
    reference computes (auto_LiRPA ``compute_bounds(IBP=True)`` then ``method="backward"``).
``"crown"``
    Full CROWN (Zhang et al. 2018, https://arxiv.org/abs/1811.00866): every hidden layer's
    pre-activation bounds by their own backward pass (intersected with the IBP box of that layer,
    which is also sound), then the output. Usually the tightest (5x narrower than CROWN-IBP at
    eps 0.075 on a 64-64 tanh policy, ``bench/bounds_tightness.py``), but not always: tighter
    hidden-layer boxes change the tanh relaxations, and at large eps CROWN-IBP can win (use
    :meth:`Bounds.intersect` of both if it matters). Costs one extra backward pass per hidden
    layer, with (B, width, d) coefficient matrices: about 3-5x the time of CROWN-IBP.

Linear relaxations. For each hidden neuron with pre-activation bounds ``[l, u]`` we pick lines
``a_L z + c_L <= sigma(z) <= a_U z + c_U`` valid on ``[l, u]``:

* ReLU: the triangle relaxation, upper chord ``u (z - l) / (u - l)``, adaptive lower slope
  (1 if ``u > -l`` else 0), exact when the neuron is stable.
* tanh (convex on z < 0, concave on z > 0), upper line (the lower line is its mirror image by
  oddness, ``tanh(z) = -tanh(-z)``):

  - ``l >= 0`` (concave): tangent at the midpoint (a concave function lies below its tangents);
  - ``tanh'(u) >= chord slope`` (this includes ``u <= 0``, convex): the chord through
    ``(l, tanh l)`` and ``(u, tanh u)``. Soundness: ``g = tanh - chord`` vanishes at both ends, is
    concave on ``[0, u]`` with ``g'(u) >= 0`` (so ``g <= g(u) = 0`` there) and convex on ``[l, 0]``
    with ``g(l) = 0 >= g(0)`` (so ``g <= 0`` there too);
  - otherwise: the tangent at the point ``d*`` in ``(0, u)`` whose tangent passes through
    ``(l, tanh l)`` (CROWN's construction). ``phi(d) = T_d(l) - tanh(l)`` is increasing in
    ``d > 0``, so any ``d >= d*`` gives a tangent that is above ``tanh`` at ``l``, hence
    (convexity on ``[l, 0]``, concavity on ``[0, inf)``) on the whole of ``[l, u]``. We take
    ``d`` from a precomputed table of ``d*`` (bisection, upper bracket end) at the grid point just
    below ``l`` (``d*`` decreases in ``l``), capped at ``u``; no gradient flows through ``d``,
    and the bound is sound for the ``d`` used whatever the table's resolution (1/256).

  Near-degenerate intervals (``u - l < 1e-6``) use the constant lines ``tanh(l) <= tanh(z) <=
  tanh(u)`` (exact in the limit; avoids a 0/0 chord). Lines are computed in the input's dtype.

Soundness is up to floating-point rounding of the float32 network (about 1e-6 relative): these are
bounds for training and attacks, not a verified-arithmetic certificate.

Accepted networks (:func:`as_layers`): an ``nn.Sequential`` (nested ones are flattened); a list,
tuple or ``nn.ModuleList`` of modules; a single ``nn.Linear``; or the package's own MLP networks
(:class:`~samdp.deep.engine.networks.MLPPolicyNet`: its mean, ``mean_net``;
:class:`~samdp.deep.engine.networks.MLPValueNet`: ``net``). Any other module raises ``TypeError`` (its
``forward`` may compute more than its layers: pass the ``nn.Sequential`` that computes the output),
and so does any other layer type.

Shapes: ``x0`` is ``(B, d)``; ``eps`` is a scalar, ``(B,)`` (one radius per sample), ``(1, d)``
(one per input dimension) or ``(B, d)`` (e.g. zeros on the action part of a Q-network input
``[s, a]`` so that only the state is perturbed); results are ``(B, k)``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import torch
from torch import Tensor, nn

__all__ = [
    "Bounds",
    "as_layers",
    "mlp_forward",
    "linf_box",
    "box_bounds",
    "compute_bounds",
    "interval_bounds",
    "crown_bounds",
    "BOUND_METHODS",
]

Method = Literal["ibp", "crown-ibp", "crown"]
BOUND_METHODS: tuple[str, ...] = ("ibp", "crown-ibp", "crown")

_SUPPORTED = (nn.Linear, nn.Tanh, nn.ReLU, nn.Identity)
DEGENERATE_WIDTH = 1e-6  # below this interval width, tanh uses constant lines
# table of CROWN tanh tangent points d*(l) on l in [-40, 0] (see tangent_table)
TABLE_LMIN = -40.0
TABLE_STEP = 1.0 / 256.0
_D_TABLES: dict[tuple[torch.device, torch.dtype], Tensor] = {}


@dataclass(frozen=True)
class Bounds:
    """Elementwise bounds ``lower <= f(x) <= upper``.

    Attributes
    ----------
    lower, upper : Tensor, shape (B, k)
        Lower and upper bounds (differentiable when computed from differentiable inputs).
    """

    lower: Tensor
    upper: Tensor

    @property
    def width(self) -> Tensor:
        """``upper - lower``, shape (B, k)."""
        return self.upper - self.lower

    @property
    def center(self) -> Tensor:
        """``(upper + lower) / 2``, shape (B, k)."""
        return 0.5 * (self.upper + self.lower)

    def contains(self, y: Tensor, tol: float = 0.0) -> Tensor:
        """Whether ``lower - tol <= y <= upper + tol`` elementwise (``y`` broadcast to (B, k))."""
        return (y >= self.lower - tol) & (y <= self.upper + tol)

    def intersect(self, other: Bounds) -> Bounds:
        """Elementwise intersection of two sound bounds of the same quantity (also sound)."""
        return Bounds(torch.maximum(self.lower, other.lower),
                      torch.minimum(self.upper, other.upper))

    def mix(self, other: Bounds, weight: float) -> Bounds:
        """``(1 - weight) * self + weight * other``: a convex combination of two sound bounds.

        Sound for any ``weight`` in [0, 1]; used for the reference's IBP/CROWN ramp.
        """
        w = float(weight)
        if not 0.0 <= w <= 1.0:
            raise ValueError(f"mixing weight must lie in [0, 1], got {weight}")
        if w == 0.0:
            return self
        if w == 1.0:
            return other
        return Bounds((1 - w) * self.lower + w * other.lower,
                      (1 - w) * self.upper + w * other.upper)


# ----------------------------------------------------------------------------------------------
# accepted networks


def _flatten(mods: Sequence[nn.Module], where: str) -> list[nn.Module]:
    out: list[nn.Module] = []
    for i, m in enumerate(mods):
        if isinstance(m, nn.Sequential | nn.ModuleList):
            out.extend(_flatten(list(m), f"{where}[{i}]"))
        elif isinstance(m, _SUPPORTED):
            out.append(m)
        else:
            raise TypeError(
                f"unsupported layer {type(m).__name__} at {where}[{i}]: bounds support nn.Linear, "
                "nn.Tanh, nn.ReLU and nn.Identity only (feed-forward MLPs)")
    return out


def as_layers(net: nn.Module | Sequence[nn.Module]) -> list[nn.Module]:
    """The flat list of supported layers that makes up ``net``.

    Parameters
    ----------
    net : nn.Sequential, list/tuple/ModuleList of modules, nn.Linear, MLPPolicyNet or MLPValueNet
        See the module docstring.

    Returns
    -------
    list of nn.Module
        ``nn.Linear`` and activation modules in forward order (the modules themselves, so
        gradients reach their parameters).

    Raises
    ------
    TypeError
        For a layer other than Linear/Tanh/ReLU/Identity, or a module holding no such network.
    """
    if isinstance(net, nn.Sequential | nn.ModuleList | list | tuple):
        layers = _flatten(list(net), type(net).__name__)
    elif isinstance(net, _SUPPORTED):
        layers = [net]
    elif isinstance(net, nn.Module):
        from samdp.deep.engine.networks import MLPPolicyNet, MLPValueNet

        if isinstance(net, MLPPolicyNet):
            layers = as_layers(net.mean_net)
        elif isinstance(net, MLPValueNet):
            layers = as_layers(net.net)
        else:
            raise TypeError(
                f"cannot bound {type(net).__name__}: pass the nn.Sequential (or list) of Linear/"
                f"Tanh/ReLU/Identity layers that computes its output (a module's forward may do "
                f"more than its layers), or the package's MLPPolicyNet / MLPValueNet")
    else:
        raise TypeError(f"expected an nn.Module or a list of modules, got {type(net).__name__}")
    if not any(isinstance(m, nn.Linear) for m in layers):
        raise TypeError("the network has no nn.Linear layer: nothing to bound")
    return layers


def mlp_forward(net: nn.Module | Sequence[nn.Module], x: Tensor) -> Tensor:
    """Run the layers found by :func:`as_layers` on ``x`` ``(..., d)`` (differentiable)."""
    for m in as_layers(net):
        x = m(x)
    return x


# ----------------------------------------------------------------------------------------------
# input validation


def linf_box(x0: Tensor, eps: float | Tensor) -> Bounds:
    """The box ``[x0 - eps, x0 + eps]`` as :class:`Bounds`, validating shapes.

    Parameters
    ----------
    x0 : Tensor, shape (B, d)
        Ball centres (normalised observations).
    eps : float or Tensor of shape (), (B,), (1, d) or (B, d)
        l_inf radius, non-negative, in the units of ``x0``.
    """
    if not isinstance(x0, Tensor) or x0.dim() != 2:
        shape = tuple(x0.shape) if isinstance(x0, Tensor) else type(x0).__name__
        raise ValueError(f"x0 must be a (B, d) tensor, got {shape}")
    if not x0.is_floating_point():
        raise ValueError(f"x0 must be a floating-point tensor, got {x0.dtype}")
    e = torch.as_tensor(eps, dtype=x0.dtype, device=x0.device)
    if e.dim() == 1:
        if e.shape[0] != x0.shape[0]:
            raise ValueError(f"a 1-d eps must have one radius per sample ({x0.shape[0]}), got "
                             f"{e.shape[0]}; use shape (1, d) for one radius per input dimension")
        e = e[:, None]
    elif e.dim() == 2:
        if e.shape[1] != x0.shape[1] or e.shape[0] not in (1, x0.shape[0]):
            raise ValueError(f"eps of shape {tuple(e.shape)} does not match x0 {tuple(x0.shape)};"
                             " expected (), (B,), (1, d) or (B, d)")
    elif e.dim() > 2:
        raise ValueError(f"eps must have at most 2 dimensions, got shape {tuple(e.shape)}")
    with torch.no_grad():
        if bool(torch.isnan(e).any()) or bool((e < 0).any()):
            raise ValueError("eps must be non-negative and not NaN")
    return Bounds(x0 - e, x0 + e)


# ----------------------------------------------------------------------------------------------
# linear relaxations: lower line a_l z + c_l <= sigma(z) <= a_u z + c_u on [l, u]


@dataclass(frozen=True)
class _Relaxation:
    a_l: Tensor
    c_l: Tensor
    a_u: Tensor
    c_u: Tensor


def tangent_table(device: torch.device, dtype: torch.dtype = torch.float64) -> Tensor:
    """``d*(l)`` on the grid ``l_i = TABLE_LMIN + i * TABLE_STEP`` (cached per device, dtype).

    ``d*(l) > 0`` is the point whose tangent to tanh passes through ``(l, tanh l)``. It solves
    ``phi(d) = tanh d + tanh'(d) (l - d) - tanh l = 0``; ``phi`` increases in ``d > 0`` from
    ``phi(0) = l - tanh l < 0`` to ``phi(50) = 1 - tanh l > 0`` (float64), so bisection applies;
    the bracket's upper end is stored (``>= d*``), and rounded UP when cast to a lower precision.
    """
    table = _D_TABLES.get((device, dtype))
    if table is None and dtype != torch.float64:
        t64 = tangent_table(device)
        table = t64.to(dtype)
        table = torch.where(table.double() < t64, torch.nextafter(table, torch.full_like(
            table, float("inf"))), table)
        _D_TABLES[(device, dtype)] = table
    if table is None:
        n = round(-TABLE_LMIN / TABLE_STEP)
        l = TABLE_LMIN + TABLE_STEP * torch.arange(n + 1, dtype=torch.float64, device=device)
        l[-1] = 0.0
        tl = torch.tanh(l)
        lo, hi = torch.zeros_like(l), torch.full_like(l, 50.0)
        for _ in range(64):
            mid = 0.5 * (lo + hi)
            tm = torch.tanh(mid)
            up = tm + (1 - tm * tm) * (l - mid) >= tl
            hi = torch.where(up, mid, hi)
            lo = torch.where(up, lo, mid)
        table = _D_TABLES[(device, dtype)] = hi
    return table


def _tangent_point(l: Tensor, u: Tensor) -> Tensor:
    """A tangent point ``d >= d*(l)`` for the upper line of tanh (no gradient).

    ``d*(l)`` decreases in ``l`` (the tangent point moves towards 0 as ``l`` does), so the table
    value at the grid point just BELOW ``l`` is ``>= d*(l)``: sound. It is capped at ``u`` (sound
    where the tangent is used, since there ``d*(l) < u``); below the table (``l < -40``, where
    tanh is -1 to float64 precision) ``d = u``, which is also ``>= d*``.
    """
    with torch.no_grad():
        ld, ud = l.detach(), u.detach()
        table = tangent_table(ld.device, ld.dtype)
        pos = (ld - TABLE_LMIN) / TABLE_STEP - 1e-2  # margin: never round up past l
        idx = torch.floor(pos).clamp(0, table.numel() - 1).long()
        d = torch.minimum(table[idx], ud)
        return torch.where(pos < 0, ud, d)


def _tanh_upper_line(l: Tensor, u: Tensor) -> tuple[Tensor, Tensor]:
    """Slope and intercept of a sound upper line of tanh on [l, u] (elementwise).

    The chord when ``l < 0`` and it is valid; otherwise the tangent at ``p``: the midpoint when
    ``l >= 0``, else ``d >= d*(l)`` (see the module docstring).
    """
    tl, tu = torch.tanh(l), torch.tanh(u)
    width = u - l
    degenerate = width < DEGENERATE_WIDTH
    k = (tu - tl) / torch.where(degenerate, torch.ones_like(width), width)
    chord = (l < 0) & ((u <= 0) | (1 - tu * tu >= k))
    p = torch.where(l >= 0, 0.5 * (l + u), _tangent_point(l, u))
    tp = torch.tanh(p)
    s_p = 1 - tp * tp
    slope = torch.where(chord, k, s_p)
    icpt = torch.where(chord, tl - k * l, tp - s_p * p)
    # near-degenerate interval: the constant line tanh(u) (exact in the limit)
    slope = torch.where(degenerate, torch.zeros_like(slope), slope)
    icpt = torch.where(degenerate, tu, icpt)
    return slope, icpt


def _tanh_relaxation(l: Tensor, u: Tensor) -> _Relaxation:
    # one call for both lines: the lower line is the mirror image of the upper line of tanh on
    # [-u, -l] by oddness, tanh(z) = -tanh(-z) >= -(a (-z) + c) = a z - c
    n = l.shape[0]
    a, c = _tanh_upper_line(torch.cat([l, -u]), torch.cat([u, -l]))
    return _Relaxation(a[n:], -c[n:], a[:n], c[:n])


def _relu_relaxation(l: Tensor, u: Tensor) -> _Relaxation:
    active = l >= 0
    dead = u <= 0
    unstable = ~(active | dead)
    width = torch.where(unstable, u - l, torch.ones_like(u))
    s = u / width
    one, zero = torch.ones_like(l), torch.zeros_like(l)
    a_u = torch.where(active, one, torch.where(dead, zero, s))
    c_u = torch.where(unstable, -s * l, zero)
    # CROWN-Ada lower slope: 1 if the positive part dominates, else 0 (any slope in [0, 1] is sound)
    alpha = (u > -l).to(l.dtype).detach()
    a_l = torch.where(active, one, torch.where(dead, zero, alpha))
    return _Relaxation(a_l, zero, a_u, c_u)


def _relax(layer: nn.Module, l: Tensor, u: Tensor) -> _Relaxation:
    if isinstance(layer, nn.Tanh):
        return _tanh_relaxation(l, u)
    if isinstance(layer, nn.ReLU):
        return _relu_relaxation(l, u)
    one, zero = torch.ones_like(l), torch.zeros_like(l)  # identity
    return _Relaxation(one, zero, one, zero)


def _act_interval(layer: nn.Module, l: Tensor, u: Tensor) -> tuple[Tensor, Tensor]:
    """Monotone activations map interval endpoints to endpoints."""
    if isinstance(layer, nn.Tanh):
        return torch.tanh(l), torch.tanh(u)
    if isinstance(layer, nn.ReLU):
        return torch.relu(l), torch.relu(u)
    return l, u


# ----------------------------------------------------------------------------------------------
# propagation


def _matvec(A: Tensor, v: Tensor) -> Tensor:
    """``A v`` for A (m, n) shared over the batch or (B, m, n), v (B, n) -> (B, m)."""
    if A.dim() == 2:
        return v @ A.T
    return torch.bmm(A, v.unsqueeze(-1)).squeeze(-1)


def _backward(layers: list[nn.Module], j: int, pre: dict[int, tuple[Tensor, Tensor]],
              box: Bounds) -> Bounds:
    """CROWN bounds of the output ``f`` of ``layers[:j]`` over ``box``.

    One backward pass computes UPPER bounds of the stacked outputs ``[f; -f]`` (the lower bound of
    ``f`` is minus the upper bound of ``-f``; for both, a positive coefficient takes the upper
    relaxation line and a negative one the lower line). Coefficients ``A`` are (2m, n)
    (batch-independent, until the first activation) or (B, 2m, n); ``pre[i]`` holds the input
    bounds of activation ``i``.
    """
    A: Tensor | None = None
    bias: Tensor | float = 0.0
    for i in reversed(range(j)):
        layer = layers[i]
        if isinstance(layer, nn.Linear):
            W, b = layer.weight, layer.bias
            if A is None:
                A = torch.cat([W, -W])
                if b is not None:
                    bias = torch.cat([b, -b])
            else:
                if b is not None:
                    bias = bias + A @ b
                A = A @ W
        elif isinstance(layer, nn.Identity):
            continue
        else:
            l, u = pre[i]
            r = _relax(layer, l, u)
            if A is None:  # the network ends with this activation: start from [I; -I]
                A = torch.cat([torch.diag_embed(r.a_u), -torch.diag_embed(r.a_l)], dim=-2)
                bias = torch.cat([r.c_u, -r.c_l], dim=-1)
                continue
            A_p = A.clamp(min=0)
            A_n = A - A_p
            bias = bias + _matvec(A_p, r.c_u) + _matvec(A_n, r.c_l)
            A = A_p * r.a_u.unsqueeze(-2) + A_n * r.a_l.unsqueeze(-2)
    if A is None:  # only identities
        return box
    up = _matvec(A, box.center) + _matvec(A.abs(), 0.5 * box.width) + bias
    m = up.shape[-1] // 2
    return Bounds(-up[..., m:], up[..., :m])


def box_bounds(net: nn.Module | Sequence[nn.Module], box: Bounds, method: Method = "crown-ibp",
               ibp_weight: float = 0.0) -> Bounds:
    """Bounds of ``net`` over an axis-aligned input box.

    Parameters
    ----------
    net : see :func:`as_layers`
    box : Bounds
        Input box, ``lower`` and ``upper`` of shape (B, d) (e.g. from :func:`linf_box`).
    method : {"ibp", "crown-ibp", "crown"}
        See the module docstring.
    ibp_weight : float in [0, 1]
        Return ``ibp_weight * IBP + (1 - ibp_weight) * method`` (a convex combination of sound
        bounds, hence sound). The SA-PPO reference ramps this weight from 0 to 1 together with eps
        (its ``robust_ppo_beta``); ignored for ``method="ibp"``. With ``method="crown"`` the IBP
        part is propagated from the CROWN-tightened hidden boxes (still sound, tighter than IBP).

    Returns
    -------
    Bounds
        Output bounds, shape (B, k).
    """
    if method not in BOUND_METHODS:
        raise ValueError(f"unknown bound method {method!r}; expected one of {BOUND_METHODS}")
    layers = as_layers(net)
    first = next(m for m in layers if isinstance(m, nn.Linear))
    if box.lower.shape[-1] != first.in_features:
        raise ValueError(f"input dimension {box.lower.shape[-1]} does not match the network's "
                         f"first Linear layer ({first.in_features} inputs)")
    if box.lower.shape != box.upper.shape or box.lower.dim() != 2:
        raise ValueError(f"box lower {tuple(box.lower.shape)} and upper {tuple(box.upper.shape)} "
                         "must both be (B, d)")
    with torch.no_grad():
        if bool((box.lower > box.upper).any()):
            raise ValueError("box lower bound exceeds its upper bound")
    pre: dict[int, tuple[Tensor, Tensor]] = {}
    # IBP in centre/radius form: c' = W c + b, r' = |W| r (the same box as splitting W by sign)
    l, u = box.lower, box.upper
    seen_nonlinear = False
    n_linear = 0
    for i, layer in enumerate(layers):
        if isinstance(layer, nn.Linear):
            c, r = 0.5 * (l + u), 0.5 * (u - l)
            c = c @ layer.weight.T
            if layer.bias is not None:
                c = c + layer.bias
            r = r @ layer.weight.abs().T
            l, u = c - r, c + r
            n_linear += 1
        elif isinstance(layer, nn.Identity):
            continue
        else:
            # full CROWN: tighten this layer's input bounds by a backward pass, unless the input
            # is one affine map of the box (then IBP is already exact)
            if method == "crown" and (seen_nonlinear or n_linear > 1):
                cb = _backward(layers, i, pre, box)
                l, u = torch.maximum(l, cb.lower), torch.minimum(u, cb.upper)
            pre[i] = (l, u)
            l, u = _act_interval(layer, l, u)
            seen_nonlinear = True
    ibp = Bounds(l, u)
    if method == "ibp":
        return ibp
    crown = _backward(layers, len(layers), pre, box)
    return crown.mix(ibp, ibp_weight)


def compute_bounds(net: nn.Module | Sequence[nn.Module], x0: Tensor, eps: float | Tensor,
                   method: Method = "crown-ibp", ibp_weight: float = 0.0) -> Bounds:
    """Bounds of ``net(x)`` for all ``x`` with ``|x - x0|_inf <= eps``.

    Parameters
    ----------
    net : nn.Sequential, list of modules, MLPPolicyNet or MLPValueNet (see :func:`as_layers`)
    x0 : Tensor, shape (B, d)
        Ball centres.
    eps : float or Tensor of shape (), (B,), (1, d) or (B, d)
        l_inf radius (non-negative), in the units of ``x0``.
    method : {"ibp", "crown-ibp", "crown"}
        Bound algorithm; see the module docstring.
    ibp_weight : float in [0, 1]
        Weight of the IBP bound in a convex mix with ``method`` (see :func:`box_bounds`).

    Returns
    -------
    Bounds
        ``lower``, ``upper`` of shape (B, k), differentiable.

    Examples
    --------
    >>> net = nn.Sequential(nn.Linear(3, 8), nn.Tanh(), nn.Linear(8, 2))
    >>> b = compute_bounds(net, torch.zeros(4, 3), 0.1)
    >>> tuple(b.lower.shape)
    (4, 2)
    """
    return box_bounds(net, linf_box(x0, eps), method=method, ibp_weight=ibp_weight)


def interval_bounds(net: nn.Module | Sequence[nn.Module], x0: Tensor,
                    eps: float | Tensor) -> Bounds:
    """IBP bounds over the l_inf ball (``compute_bounds(..., method="ibp")``)."""
    return compute_bounds(net, x0, eps, method="ibp")


def crown_bounds(net: nn.Module | Sequence[nn.Module], x0: Tensor, eps: float | Tensor,
                 intermediate: Literal["ibp", "crown"] = "ibp") -> Bounds:
    """CROWN bounds over the l_inf ball; hidden-layer bounds from IBP (CROWN-IBP) or CROWN."""
    if intermediate not in ("ibp", "crown"):
        raise ValueError(f"intermediate must be 'ibp' or 'crown', got {intermediate!r}")
    return compute_bounds(net, x0, eps, method="crown-ibp" if intermediate == "ibp" else "crown")

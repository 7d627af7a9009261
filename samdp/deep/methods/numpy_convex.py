"""The convex-relaxation SA regulariser of a tanh-MLP policy in numpy, for the numpy PPO step.

:func:`samdp.deep.methods.sa_reg.sa_regularizer_convex` (IBP, CROWN-IBP or their mix,
:mod:`samdp.deep.methods.crown`) builds an autograd graph of a few hundred small torch operations per
64-sample minibatch (the interval pass, the tanh relaxation lines, the batched CROWN coefficient
matrices), whose per-call overhead makes its forward and backward cost many times the numpy
PPO step itself.
:func:`convex_regularizer` is the same computation on the numpy step's flat parameters, with the
backward pass written out:

* the same bounds: IBP in centre/radius form, the same tanh relaxation lines (chord, midpoint
  tangent, or the tangent at the tabulated point ``d >= d*(l)`` of
  :func:`samdp.deep.methods.crown._tangent_point`, through which no gradient flows), the same CROWN
  backward pass over ``[f; -f]``, and the mix ``(1 - w) * CROWN-IBP + w * IBP``;
* the same value ``mean_b sum_j max((u - mu)^2, (l - mu)^2)_j / sigma_j^2`` and its gradient with
  respect to the policy's parameters (``log_std`` too unless detached) and to the clean mean
  ``mu`` (the convex regulariser does not detach it); torch's tie rules (``maximum`` and
  ``clamp``) are followed.

Only the floating-point evaluation order differs from the torch path, so values and gradients
agree to float32 rounding (tested against autograd). Full CROWN (``method="crown"``) is not
covered: the trainer keeps the torch path for it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from samdp.deep.methods.crown import DEGENERATE_WIDTH, TABLE_LMIN, TABLE_STEP, tangent_table

__all__ = ["convex_regularizer", "ConvexParts", "NUMPY_BOUNDS"]

#: bound methods :func:`convex_regularizer` computes
NUMPY_BOUNDS = ("ibp", "crown-ibp")

Layers = list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]
f32 = np.float32
_TABLE: np.ndarray | None = None


def _table() -> np.ndarray:
    global _TABLE
    if _TABLE is None:
        _TABLE = tangent_table(torch.device("cpu"), torch.float32).numpy()
    return _TABLE


@dataclass(frozen=True)
class ConvexParts:
    """The regulariser of each bound alone, on the same minibatch (no gradient): ``ibp`` and
    ``crown`` (CROWN-IBP; NaN where it was not computed, i.e. IBP weight 1 or ``method="ibp"``)."""

    ibp: float
    crown: float


class _TanhLines:
    """The relaxation lines ``a_l z + c_l <= tanh z <= a_u z + c_u`` on boxes ``[l, u]`` (B, n), as
    :func:`samdp.deep.methods.crown._tanh_relaxation` computes them: the upper line of tanh on
    ``[L, U] = [l, u]`` and, mirrored by oddness, on ``[-u, -l]`` (the lower line), both halves
    in one stacked ``(2B, n)`` array; :meth:`backward` maps the lines' gradients to ``l``, ``u``.
    """

    def __init__(self, l: np.ndarray, u: np.ndarray, tl: np.ndarray, tu: np.ndarray) -> None:
        n = l.shape[0]
        L, U = np.concatenate([l, -u]), np.concatenate([u, -l])
        tL = np.concatenate([tl, -tu])  # tanh is odd
        # width, chord slope and tanh' are the same numbers in both halves (negation is exact)
        width = u - l
        deg1 = width < DEGENERATE_WIDTH
        any_deg = bool(deg1.any())
        w1 = np.where(deg1, f32(1.0), width) if any_deg else width
        k1 = (tu - tl) / w1
        dl1, du1 = f32(1.0) - tl * tl, f32(1.0) - tu * tu
        w, k = np.concatenate([w1, w1]), np.concatenate([k1, k1])
        dtL, dtU = np.concatenate([dl1, du1]), np.concatenate([du1, dl1])
        deg = np.concatenate([deg1, deg1]) if any_deg else None
        chord = (L < 0) & ((U <= 0) | (dtU >= k))
        mid = L >= 0
        pos = (L - f32(TABLE_LMIN)) / f32(TABLE_STEP) - f32(1e-2)
        # floor(pos) clipped to the table (truncation is floor where pos >= 0; d is U elsewhere)
        looked_up = _table().take(pos.astype(np.intp), mode="clip")
        d = np.where(pos < 0, U, np.minimum(looked_up, U))  # no gradient flows through d
        p = np.where(mid, f32(0.5) * (L + U), d)
        tp = np.tanh(p)
        s_p = f32(1.0) - tp * tp
        a = np.where(chord, k, s_p)
        c = np.where(chord, tL - k * L, tp - s_p * p)
        if deg is not None:  # near-degenerate box: the constant line tanh(U)
            a = np.where(deg, f32(0.0), a)
            c = np.where(deg, np.concatenate([tu, -tl]), c)
        self.n, self.L, self.k, self.w, self.p = n, L, k, w, p
        self.dtL, self.dtU, self.chord = dtL, dtU, chord
        self.deg = deg
        # d slope / d L = d slope / d U at a midpoint tangent (p = (L + U) / 2); 0 at d
        self.half = np.where(mid, f32(-1.0) * tp * s_p, f32(0.0))
        self.a_l, self.c_l, self.a_u, self.c_u = a[n:], -c[n:], a[:n], c[:n]

    def backward(self, g_al: np.ndarray, g_cl: np.ndarray, g_au: np.ndarray,
                 g_cu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Gradients ``(d l, d u)`` (B, n) of ``<g_al, a_l> + <g_cl, c_l> + <g_au, a_u> +
        <g_cu, c_u>``."""
        n, L, k, w = self.n, self.L, self.k, self.w
        ga = np.concatenate([g_au, g_al])
        gc = np.concatenate([g_cu, -g_cl])  # the lower intercept is minus the mirrored one
        # chord: a = k = (tU - tL) / w, c = tL - k L
        t = ga - L * gc
        chord_L = (k - self.dtL) / w * t + gc * (self.dtL - k)
        chord_U = (self.dtU - k) / w * t
        tangent = self.half * (ga - self.p * gc)  # a = s(p), c = tanh p - s(p) p
        dL = np.where(self.chord, chord_L, tangent)
        dU = np.where(self.chord, chord_U, tangent)
        if self.deg is not None:  # a = 0, c = tanh(U)
            dL = np.where(self.deg, f32(0.0), dL)
            dU = np.where(self.deg, gc * self.dtU, dU)
        # upper half on [l, u]; lower half on [-u, -l]
        return dL[:n] - dU[n:], dU[:n] - dL[n:]


def _worst(lo: np.ndarray, up: np.ndarray, mu: np.ndarray, inv_s2: np.ndarray):
    du2, dl2 = (up - mu) ** 2, (lo - mu) ** 2
    return du2, dl2, np.maximum(du2, dl2) * inv_s2


def convex_regularizer(layers: Layers, log_std: np.ndarray, obs: np.ndarray, mu: np.ndarray,
                       eps: float, *, ibp_weight: float, method: str = "crown-ibp",
                       g_log_std: np.ndarray | None = None
                       ) -> tuple[float, np.ndarray, ConvexParts]:
    """SA regulariser by convex relaxation of a tanh-MLP policy mean; writes its gradient.

    Parameters
    ----------
    layers : list of (w, b, gw, gb)
        The mean network's linear layers (at least two), ``w`` (out, in) and ``b`` (out,)
        float32, tanh between them; ``gw``, ``gb`` (same shapes) receive the gradient
        (overwritten).
    log_std : ndarray, shape (A,)
        The policy's log-std.
    obs : ndarray, shape (B, D), float32
        Normalised observations (ball centres).
    mu : ndarray, shape (B, A), float32
        The policy mean at ``obs`` (its gradient is returned).
    eps : float
        l_inf radius, normalised units (>= 0).
    ibp_weight : float in [0, 1]
        Weight of IBP in the mix with CROWN-IBP (ignored for ``method="ibp"``).
    method : {"ibp", "crown-ibp"}
        Bound algorithm (:data:`NUMPY_BOUNDS`).
    g_log_std : ndarray, shape (A,), optional
        Receives the gradient with respect to ``log_std`` (overwritten); None: detached.

    Returns
    -------
    value : float
        The regulariser (mean over the batch, squared units of the policy's standard deviation).
    d_mu : ndarray, shape (B, A)
        Its gradient with respect to ``mu``.
    parts : ConvexParts
        The value by each bound alone, for the log.
    """
    if method not in NUMPY_BOUNDS:
        raise ValueError(f"method must be one of {NUMPY_BOUNDS}, got {method!r}")
    if len(layers) < 2:
        raise ValueError("the numpy convex regulariser needs at least one hidden layer")
    w_mix = float(ibp_weight)
    if not 0.0 <= w_mix <= 1.0:
        raise ValueError(f"ibp_weight must lie in [0, 1], got {ibp_weight}")
    if not eps >= 0:
        raise ValueError(f"eps must be >= 0, got {eps}")
    if method == "ibp":
        w_mix = 1.0
    e = f32(eps)
    B = obs.shape[0]
    lo0, hi0 = obs - e, obs + e
    c0, r0 = f32(0.5) * (lo0 + hi0), f32(0.5) * (hi0 - lo0)
    # IBP, centre/radius form; cs/rs: each linear layer's input box, hs: tanh outputs at (l, u)
    cs, rs, pre, hs = [c0], [r0], [], []
    c, r = c0, r0
    for i, (w, b, _, _) in enumerate(layers):
        zc = c @ w.T + b
        zr = r @ np.abs(w).T
        lo, up = zc - zr, zc + zr
        if i == len(layers) - 1:
            break
        pre.append((lo, up))
        hl, hu = np.tanh(lo), np.tanh(up)
        hs.append((hl, hu))
        c, r = f32(0.5) * (hl + hu), f32(0.5) * (hu - hl)
        cs.append(c)
        rs.append(r)
    ibp_lo, ibp_up = lo, up
    inv_s2 = np.exp(f32(-2.0) * log_std.astype(np.float32))
    ibp_du2, ibp_dl2, ibp_worst = _worst(ibp_lo, ibp_up, mu, inv_s2)
    reg_ibp = float(np.add.reduce(ibp_worst, axis=None)) / B
    crown = None
    if w_mix < 1.0:
        crown = _crown(layers, pre, hs, c0, r0)
        cr_lo, cr_up = crown["lower"], crown["upper"]
        cr_du2, cr_dl2, cr_worst = _worst(cr_lo, cr_up, mu, inv_s2)
        reg_crown = float(np.add.reduce(cr_worst, axis=None)) / B
    else:
        reg_crown = float("nan")
    if w_mix == 1.0:
        m_lo, m_up, du2, dl2, worst = ibp_lo, ibp_up, ibp_du2, ibp_dl2, ibp_worst
    elif w_mix == 0.0:
        m_lo, m_up, du2, dl2, worst = cr_lo, cr_up, cr_du2, cr_dl2, cr_worst
    else:
        m_lo = f32(1 - w_mix) * cr_lo + f32(w_mix) * ibp_lo
        m_up = f32(1 - w_mix) * cr_up + f32(w_mix) * ibp_up
        du2, dl2, worst = _worst(m_lo, m_up, mu, inv_s2)
    value = float(np.add.reduce(worst, axis=None)) / B
    # d/d worst = inv_s2 / B; torch.maximum sends half the gradient to each side at a tie
    g = inv_s2 * f32(1.0 / B)
    sel = (du2 > dl2) + f32(0.5) * (du2 == dl2)
    d_up = g * f32(2.0) * sel * (m_up - mu)
    d_lo = g * f32(2.0) * (f32(1.0) - sel) * (m_lo - mu)
    d_mu = -(d_up + d_lo)
    if g_log_std is not None:
        g_log_std[...] = np.add.reduce(worst, axis=0) * f32(-2.0 / B)
    for _, _, gw, gb in layers:
        gw[...] = 0.0
        gb[...] = 0.0
    n_hidden = len(layers) - 1
    dl_pre = [np.zeros_like(lo_) for lo_, _ in pre]
    du_pre = [np.zeros_like(lo_) for lo_, _ in pre]
    if crown is not None:
        k = f32(1.0 - w_mix)
        _crown_backward(layers, crown, c0, r0, k * d_up, k * d_lo, dl_pre, du_pre)
    # IBP backward, top down, adding the relaxations' gradients at each pre-activation box
    d_zc = f32(w_mix) * (d_lo + d_up)
    d_zr = f32(w_mix) * (d_up - d_lo)
    for i in range(n_hidden, -1, -1):
        w, _, gw, gb = layers[i]
        gw += d_zc.T @ cs[i] + (d_zr.T @ rs[i]) * np.sign(w)
        gb += np.add.reduce(d_zc, axis=0)
        if i == 0:
            break
        dc, dr = d_zc @ w, d_zr @ np.abs(w)
        hl, hu = hs[i - 1]
        d_l = f32(0.5) * (dc - dr) * (f32(1.0) - hl * hl) + dl_pre[i - 1]
        d_u = f32(0.5) * (dc + dr) * (f32(1.0) - hu * hu) + du_pre[i - 1]
        d_zc, d_zr = d_l + d_u, d_u - d_l
    return value, d_mu, ConvexParts(reg_ibp, reg_crown)


def _crown(layers: Layers, pre: list[tuple[np.ndarray, np.ndarray]],
           hs: list[tuple[np.ndarray, np.ndarray]], c0: np.ndarray, r0: np.ndarray) -> dict:
    """CROWN bounds of the output over the box ``c0 +- r0`` from the hidden boxes ``pre`` and
    their tanh values ``hs`` (:func:`samdp.deep.methods.crown._backward`), with what its backward pass
    needs."""
    w, b, _, _ = layers[-1]
    m = w.shape[0]
    A = np.concatenate([w, -w])            # (2m, n), batched (B, 2m, n) after the first tanh
    bias = np.concatenate([b, -b])[None]   # (1 or B, 2m)
    steps = []
    for i in range(len(layers) - 2, -1, -1):
        lines = _TanhLines(*pre[i], *hs[i])
        a_l, c_l, a_u, c_u = lines.a_l, lines.c_l, lines.a_u, lines.c_u
        A_p = np.maximum(A, f32(0.0))
        A_n = A - A_p
        bias = bias + _matvec(A_p, c_u) + _matvec(A_n, c_l)
        A_in = A
        A = A_p * a_u[:, None, :] + A_n * a_l[:, None, :]
        wi, bi, _, _ = layers[i]
        steps.append((i, A_in, A_p, A_n, lines, A))
        bias = bias + (_rows(A) @ bi).reshape(A.shape[:-1])
        A = _rows_matmul(A, wi)
    up = _matvec(A, c0) + _matvec(np.abs(A), r0) + bias
    return {"lower": -up[:, m:], "upper": up[:, :m], "A": A, "steps": steps, "m": m}


def _matvec(A: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``A v`` for A (r, n) shared over the batch or (B, r, n), v (B, n) -> (B, r)."""
    if A.ndim == 2:
        return v @ A.T
    return np.matmul(A, v[:, :, None])[:, :, 0]


def _rowdot(X: np.ndarray, A: np.ndarray) -> np.ndarray:
    """``sum_r X[b, r, n] A[b, r, n]`` for X (B, r, n) and A (B, r, n) or (r, n) -> (B, n)."""
    if A.ndim == 2:
        return np.einsum("brn,rn->bn", X, A)
    return np.einsum("brn,brn->bn", X, A)


def _bias_dot(d: np.ndarray, A: np.ndarray) -> np.ndarray:
    """``sum_r d[b, r] A[b, r, n]`` for d (B, r) and A (B, r, n) or (r, n) -> (B, n)."""
    if A.ndim == 2:
        return d @ A
    return np.matmul(d[:, None, :], A)[:, 0, :]


def _rows(A: np.ndarray) -> np.ndarray:
    """(B, r, n) -> (B * r, n) rows, reshaped back by the callers (one matrix product instead
    of numpy's per-matrix loop over a stack)."""
    return A.reshape(-1, A.shape[-1])


def _rows_matmul(A: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``A @ w`` for a stack A (B, r, n) and a matrix w (n, k), as one matrix product."""
    return (_rows(A) @ w).reshape(*A.shape[:-1], w.shape[-1])


def _crown_backward(layers: Layers, crown: dict, c0: np.ndarray, r0: np.ndarray,
                    d_up: np.ndarray, d_lo: np.ndarray, dl_pre: list[np.ndarray],
                    du_pre: list[np.ndarray]) -> None:
    """Add the gradient of ``<d_up, upper> + <d_lo, lower>`` of :func:`_crown` to the layers'
    ``gw``, ``gb`` and to the hidden boxes' ``dl_pre``, ``du_pre`` (the boxes' own dependence
    on the parameters is IBP's, back-propagated by the caller)."""
    A = crown["A"]
    d_o = np.concatenate([d_up, -d_lo], axis=1)           # d up, (B, 2m)
    dA = d_o[:, :, None] * c0[:, None, :] + (d_o[:, :, None] * np.sign(A)) * r0[:, None, :]
    d_bias = d_o
    for i, A_in, A_p, A_n, lines, A_mid in reversed(crown["steps"]):
        wi, bi, gw, gb = layers[i]
        gw += _rows(A_mid).T @ _rows(dA)
        gb += d_bias.reshape(-1) @ _rows(A_mid)
        dA_mid = _rows_matmul(dA, wi.T) + d_bias[:, :, None] * bi
        db3 = d_bias[:, :, None]
        d_l, d_u = lines.backward(_rowdot(dA_mid, A_n), _bias_dot(d_bias, A_n),
                                  _rowdot(dA_mid, A_p), _bias_dot(d_bias, A_p))
        dl_pre[i] += d_l
        du_pre[i] += d_u
        a_l, c_l, a_u, c_u = lines.a_l, lines.c_l, lines.a_u, lines.c_u
        if A_in.ndim == 2:  # coefficients shared over the batch: only the batch sum is needed
            dA_p = np.einsum("brn,bn->rn", dA_mid, a_u) + d_bias.T @ c_u
            dA_n = np.einsum("brn,bn->rn", dA_mid, a_l) + d_bias.T @ c_l
        else:
            dA_p = dA_mid * a_u[:, None, :] + db3 * c_u[:, None, :]
            dA_n = dA_mid * a_l[:, None, :] + db3 * c_l[:, None, :]
        dA = dA_n + (A_in >= 0) * (dA_p - dA_n)           # clamp(min=0) passes the tie
    # the first coefficients were [W; -W] and the bias [b; -b] of the last layer
    m = crown["m"]
    _, _, gw, gb = layers[-1]
    gw += dA[:m] - dA[m:]
    db = np.add.reduce(d_bias, axis=0)
    gb += db[:m] - db[m:]

"""The SA regulariser of an LSTM policy over the real steps of padded BPTT chunks
(:func:`samdp.deep.methods.sa_ppo.sa_regularizer_lstm`): equal to an independent per-chunk SGLD at each
chunk's real length with the same noise, blind to the padding (value and gradient), and a seeded
ATLA-LSTM+SA training with it is deterministic."""

import math

import pytest
import torch

from samdp.deep.engine.networks import LSTMPolicyNet, LSTMState
from samdp.deep.methods.atla_ppo import ATLAConfig, ATLATrainer
from samdp.deep.methods.sa_ppo import sa_regularizer_lstm
from samdp.deep.methods.sa_reg import sa_regularizer_sgld

NOISE = 1e-5  # sgld_max_deviation's default noise scale


def random_problem(seed: int, dtype=torch.float64, empty_chunk: bool = False):
    """A random small LSTM policy (outputs scaled to O(1)), chunks, entering states, real lengths
    (a prefix of each chunk; several chunks full, some short, optionally one without real step)."""
    g = torch.Generator().manual_seed(seed)
    D, A, H = (int(torch.randint(lo, hi, (1,), generator=g)) for lo, hi in ((2, 6), (1, 4),
                                                                            (3, 9)))
    M, C = int(torch.randint(3, 9, (1,), generator=g)), int(torch.randint(4, 13, (1,), generator=g))
    torch.manual_seed(seed)
    net = LSTMPolicyNet(D, A, hidden=H).to(dtype)
    with torch.no_grad():
        net.head.weight.mul_(300.0)  # initial gain 0.01: make the means move visibly
        net.log_std.copy_(0.3 * torch.randn(A, generator=g, dtype=dtype))
    x = torch.randn(M, C, D, generator=g, dtype=dtype)
    lengths = torch.randint(1, C + 1, (M,), generator=g)
    lengths[0] = C
    if empty_chunk:
        lengths[-1] = 0
    mask = torch.arange(C)[None, :] < lengths[:, None]
    st = LSTMState(0.5 * torch.randn(1, M, H, generator=g, dtype=dtype),
                   0.5 * torch.randn(1, M, H, generator=g, dtype=dtype))
    mean, _ = net(x, st)
    return net, x, st, mean, mask, lengths


def reference_regulariser(net, x, st, mean, lengths, eps, steps, seed):
    """Per chunk, at its real length, from the documented draws: U[0,1) (R, D) for the start, then
    N(0,1) (R, D) per step, R real steps in (chunk, step) order. Sign-SGLD with step eps/steps,
    noise sqrt(2 * step * NOISE) / (i + 2), clamp to the box, keep the best iterate by its summed
    divergence; the regulariser is the mean over real steps of the divergence at the kept
    iterates, with mu(s) detached."""
    gen = torch.Generator().manual_seed(seed)
    R, D = int(lengths.sum()), x.shape[-1]
    u = torch.rand((R, D), generator=gen, dtype=x.dtype)
    xis = [torch.randn((R, D), generator=gen, dtype=x.dtype) for _ in range(steps)]
    sigma = torch.exp(net.log_std).detach()
    step = eps / steps
    total, off = 0.0, 0
    for m, L in enumerate(lengths.tolist()):
        if L == 0:
            continue
        xm = x[m:m + 1, :L]
        sm = LSTMState(st.h[:, m:m + 1], st.c[:, m:m + 1])
        mu0 = mean[m:m + 1, :L].detach()

        def score(o, sm=sm, mu0=mu0):
            return (((net(o, sm)[0] - mu0) / sigma) ** 2).sum()

        rows = slice(off, off + L)
        off += L
        xa = torch.clamp(xm + (2 * u[rows] - 1) * step, xm - eps, xm + eps)
        best_x, best_v = None, -math.inf
        for i in range(steps + 1):
            xr = xa.detach().requires_grad_(True)
            v = score(xr)
            if float(v.detach()) > best_v:
                best_x, best_v = xr.detach(), float(v.detach())
            if i == steps:
                break
            (gx,) = torch.autograd.grad(v, xr)
            n_i = math.sqrt(2 * step * NOISE) / (i + 2)
            xa = torch.clamp(xr.detach() + torch.sign(gx + n_i * xis[i][rows]) * step,
                             xm - eps, xm + eps)
        sig = torch.exp(net.log_std)
        total = total + (((net(best_x, sm)[0] - mu0) / sig) ** 2).sum()
    return total / R


def grads(net, v):
    return torch.autograd.grad(v, list(net.parameters()), allow_unused=True)


@pytest.mark.parametrize("seed", range(6))
def test_equals_independent_per_chunk_sgld(seed):
    """float64, so that the batched group forwards and the per-chunk forwards (different GEMM
    shapes, hence summation orders: ~1e-16 relative) agree to 1e-10 and no sign or keep-best
    decision can tip between them."""
    net, x, st, mean, mask, lengths = random_problem(seed, empty_chunk=seed % 3 == 2)
    assert (lengths < x.shape[1]).any() and (lengths == x.shape[1]).any()
    eps, steps = 0.2, 1 + seed % 3
    got = sa_regularizer_lstm(net, x, st, mean, mask, eps, steps=steps,
                              generator=torch.Generator().manual_seed(100 + seed))
    ref = reference_regulariser(net, x, st, mean, lengths, eps, steps, 100 + seed)
    assert ref.item() > 1e-4  # a real, nonzero objective
    torch.testing.assert_close(got, ref, rtol=1e-10, atol=0)
    for a, b in zip(grads(net, got), grads(net, ref), strict=True):
        if a is None or b is None:
            assert a is None and b is None
        else:
            torch.testing.assert_close(a, b, rtol=1e-9, atol=1e-14)


@pytest.mark.parametrize("seed", (7, 8, 9))
def test_padding_changes_neither_value_nor_gradient(seed):
    """Changing padded observations (and the centre's padded outputs), or appending padded steps,
    leaves the regulariser and its gradient bit for bit unchanged (float32, the training dtype);
    the former objective (keep-best score and signed steps summed over padded slots too) does
    change under the same padding change."""
    net, x, st, mean, mask, lengths = random_problem(seed, dtype=torch.float32)
    assert (~mask).sum() >= 5
    g = torch.Generator().manual_seed(3)
    x2 = torch.where(mask[..., None], x, 10 * torch.randn(x.shape, generator=g))
    mean2 = torch.where(mask[..., None], mean, torch.randn(mean.shape, generator=g))
    M, C, D = x.shape
    x3 = torch.cat([x, torch.randn(M, 5, D, generator=g)], 1)
    mask3 = torch.cat([mask, torch.zeros(M, 5, dtype=torch.bool)], 1)
    mean3 = torch.cat([mean, torch.randn(M, 5, mean.shape[-1], generator=g)], 1)

    def new(xx, mm, mk):
        v = sa_regularizer_lstm(net, xx, st, mm, mk, 0.3, steps=5,
                                generator=torch.Generator().manual_seed(5))
        return v, grads(net, v)

    v, gr = new(x, mean, mask)
    assert v.item() > 0
    for xx, mm, mk in ((x2, mean2, mask), (x3, mean3, mask3)):
        v2, gr2 = new(xx, mm, mk)
        assert torch.equal(v2, v)
        assert all(torch.equal(a, b) for a, b in zip(gr, gr2, strict=True) if a is not None)

    def old(xx):  # before: SGLD on the whole padded chunks, padded slots at radius 0
        v = sa_regularizer_sgld(lambda o: net(o, st)[0], net.log_std, xx, 0.3 * mask[..., None],
                                steps=5, generator=torch.Generator().manual_seed(5),
                                best_per="sequence", mean=net(xx, st)[0], detach_center=True,
                                reduction="none")
        return v[mask].mean()

    assert old(x2).item() != old(x).item()


def test_mask_validation():
    net, x, st, mean, mask, _ = random_problem(1)
    with pytest.raises(ValueError, match="prefix"):
        bad = mask.clone()
        bad[0, 0] = False
        sa_regularizer_lstm(net, x, st, mean, bad, 0.1, steps=1)
    with pytest.raises(ValueError, match="shape"):
        sa_regularizer_lstm(net, x, st, mean, mask[:, :-1], 0.1, steps=1)
    with pytest.raises(ValueError, match="no real"):
        sa_regularizer_lstm(net, x, st, mean, torch.zeros_like(mask), 0.1, steps=1)


@pytest.mark.parametrize("seed,eps", [(s, e) for s in range(4) for e in (0.2, 10.0)])
def test_reused_last_forward_gives_the_same_value_and_gradient(seed, eps):
    """``reuse_forward``: the value and gradient of a forward of its own at the maximiser, whether
    the last SGLD iterate wins on every chunk (its forward reused) or not (one of its own; a
    radius of 10 overshoots on some chunk). Torch's LSTM kernels with and without gradient
    round differently, so the agreement is to float32 rounding."""
    net, x, st, mean, mask, _ = random_problem(seed, dtype=torch.float32)
    outs = []
    for reuse in (False, True):
        net.zero_grad()
        reg = sa_regularizer_lstm(net, x, st, mean.detach(), mask, eps, steps=2,
                                  generator=torch.Generator().manual_seed(seed),
                                  reuse_forward=reuse)
        reg.backward()
        outs.append([reg.detach()] + [p.grad.clone() for p in net.parameters()])
    for a, b in zip(*outs, strict=True):
        assert torch.allclose(a, b, rtol=1e-5, atol=1e-7)


def test_sgld_output_graph_only_when_the_last_iterate_wins_everywhere():
    """:attr:`SGLDResult.output` is the forward at the result where the last iterate is the
    maximiser of every sequence, else None (radius 10: an overshoot on some sequence); the
    search is the same (float32 rounding of the LSTM kernels with and without gradient apart)."""
    from samdp.deep.methods.sa_reg import sgld_max_deviation

    seen = set()
    for seed in range(12):
        net, x, st, mean, mask, _ = random_problem(seed, dtype=torch.float32)

        def f(o, net=net, st=st):
            return net(o, st)[0]

        res = sgld_max_deviation(f, net.log_std, x, 10.0, steps=2, best_per="sequence",
                                 mask=mask, generator=torch.Generator().manual_seed(seed),
                                 output_graph=True)
        ref = sgld_max_deviation(f, net.log_std, x, 10.0, steps=2, best_per="sequence",
                                 mask=mask, generator=torch.Generator().manual_seed(seed))
        assert torch.equal(res.obs_adv, ref.obs_adv)
        assert torch.allclose(res.value, ref.value, rtol=1e-5, atol=1e-6)
        seen.add(res.output is not None)
        if res.output is not None:
            assert res.output.requires_grad
            assert torch.allclose(res.output.detach()[mask], f(res.obs_adv).detach()[mask])
    assert seen == {True, False}  # both cases met


def _atla_run(seed: int, reuse: bool = True):
    cfg = ATLAConfig(env_id="Pendulum-v1", network="lstm", kappa=0.3, sa_sgld_steps=2, eps=0.1,
                     hidden=(16,), bptt_len=16, max_episode_steps=25, num_steps=64,
                     num_minibatches=1, epochs=2, total_steps=3 * 64, seed=seed,
                     tensorboard=False, checkpoint_every=0)
    tr = ATLATrainer(cfg)
    tr.sgld_reuse_forward = reuse
    regs = [tr.iterate()["sa_reg"] for _ in range(cfg.num_iterations)]
    out = [torch.cat([p.detach().flatten() for p in net.parameters()])
           for net in (tr.policy_net, tr.value_net, tr.adv.policy_net)]
    out.append(tr._sa_gen.get_state().clone())
    tr.close()
    return out, regs


def test_seeded_atla_lstm_sa_training_is_deterministic():
    """One minibatch per epoch (the one-pass, trimmed update) and 25-step episodes in 16-step
    chunks (padding in most chunks): same seed, same parameters and generator state."""
    (a, ra), (b, rb) = _atla_run(0), _atla_run(0)
    assert math.isnan(ra[0]) and all(r > 0 for r in ra[1:])  # eps ramps from 0
    assert ra == rb
    for p, q in zip(a, b, strict=True):
        assert torch.equal(p, q)
    c, _ = _atla_run(1)
    assert not torch.equal(a[0], c[0])


def test_reused_forward_training_matches_the_reference_path():
    """The trainer's default (SGLD's last forward reused) against ``sgld_reuse_forward = False``
    (a forward of its own): the same regulariser values and parameters, to float rounding."""
    (a, ra), (b, rb) = _atla_run(0), _atla_run(0, reuse=False)
    assert math.isnan(ra[0]) and math.isnan(rb[0])
    assert ra[1:] == pytest.approx(rb[1:], rel=1e-5)
    for p, q in zip(a[:-1], b[:-1], strict=True):
        assert torch.allclose(p, q, rtol=1e-4, atol=1e-6)
    assert torch.equal(a[-1], b[-1])  # the same draws

"""Speed paths of the PPO core against the reference paths they replace.

- the numpy MLP step (hand-written backward, Adam on a flat vector) against torch autograd and
  ``torch.optim.Adam``: gradients on random minibatches, and whole updates (several epochs of
  minibatches) from the same state on the same rollout, with and without the SA regulariser hook
  (convex, in torch; SGLD, in numpy), value clipping, entropy bonus and gradient-norm clipping;
- ``step_vec_env`` against ``SyncVectorEnv.step`` (exactly equal transitions, resets included);
- the paired policy+value LSTM acting step against two single-network steps;
- the one-pass (and length-grouped) LSTM update against chunk states + forward, with and without
  the SGLD regulariser.

Tolerances: the numpy and torch paths evaluate the same float32 expressions in a different order
(BLAS kernels, reductions, fused Adam), so they agree to float32 rounding, not bit for bit; an
update of a few dozen Adam steps moves parameters by ~1e-2, and the paths stay within 1e-6 of each
other (measured ~1e-7), far below any algorithmic difference (a wrong sign, a missing term or a
different minibatch order shows up at >= 1e-4).
"""

import copy

import gymnasium as gym
import numpy as np
import pytest
import torch
from conftest import tiny_config
from flat_layers import assert_grads_match, flat_layers

from samdp.deep.engine.networks import LSTMPolicyNet, LSTMValueNet
from samdp.deep.engine.numpy_nets import lstm_pair_snapshot, lstm_snapshot
from samdp.deep.engine.ppo import PPOTrainer
from samdp.deep.envs.vector import make_vec_env, step_vec_env
from samdp.deep.methods.sa_ppo import SAPPOConfig, SAPPOTrainer


def flat_params(tr: PPOTrainer) -> torch.Tensor:
    return torch.cat([p.detach().flatten().clone() for g in tr.optimizer.param_groups
                      for p in g["params"]])


def _trainer_with_state(**kw) -> tuple[PPOTrainer, object, dict]:
    """A trainer after one (torch) update, so that Adam has moments, plus a fresh rollout."""
    tr = PPOTrainer(tiny_config(**kw))
    with torch.no_grad():
        tr.policy_net.mean_net[-1].weight.mul_(50)  # non-trivial means and ratios
    tr.update_backend = "torch"
    tr._update_mlp(tr.collect()[0])
    buf, _ = tr.collect()
    return tr, buf, copy.deepcopy(tr.state_dict())


SETTINGS = [dict(),
            dict(clip_value=True, entropy_coef=0.01),
            dict(normalize_advantages=False, clip_eps=0.05),
            dict(max_grad_norm=0.05, clip_value=True, value_clip_eps=0.01)]


@pytest.mark.parametrize("kw", SETTINGS)
def test_numpy_gradient_equals_autograd(kw):
    tr, buf, _ = _trainer_with_state(**kw)
    d = tr._prepare_mlp(buf)
    mb = torch.arange(0, 64, 3)
    step = tr._numpy_step()
    step.load()
    args = [d[k][mb].numpy() for k in ("obs", "act", "old_logp", "adv", "old_v", "ret")]
    # move the parameters away from the rollout's so that ratios leave the clip range
    step.theta += np.random.default_rng(0).normal(0, 0.05, step.theta.shape).astype(np.float32)
    step.store_params()
    st = step.loss_and_grad(*args, want_stats=True)
    obs = d["obs"][mb]
    pg, vl, ent, ref = tr._losses(tr.policy_net(obs), tr.policy_net.log_std, d["act"][mb],
                                  d["old_logp"][mb], d["adv"][mb], tr.value_net(obs),
                                  d["old_v"][mb], d["ret"][mb])
    loss = pg + vl - tr.config.entropy_coef * ent
    tr.optimizer.zero_grad()
    loss.backward()
    g_ref = torch.cat([p.grad.flatten() for g in tr.optimizer.param_groups for p in g["params"]])
    assert ref["clip_frac"] > 0  # the clipped branch is exercised
    np.testing.assert_allclose(step.grad, g_ref.numpy(), rtol=1e-4, atol=1e-6)
    for k in ("approx_kl", "clip_frac", "ratio_dev"):
        assert st[k] == pytest.approx(ref[k], rel=1e-4, abs=1e-6)
    assert st["pg_loss"] == pytest.approx(pg.item(), rel=1e-4, abs=1e-6)
    assert st["v_loss"] == pytest.approx(vl.item(), rel=1e-4, abs=1e-6)
    tr.close()


def _run_both(tr: PPOTrainer, buf, start: dict):
    out = {}
    for backend in ("torch", "numpy"):
        tr.load_state_dict(copy.deepcopy(start))
        tr.update_backend = backend
        stats = tr._update_mlp(buf)
        out[backend] = (flat_params(tr), stats, copy.deepcopy(tr.optimizer.state_dict()),
                        tr.rng.bit_generator.state)
    return out


@pytest.mark.parametrize("kw", SETTINGS)
def test_numpy_update_equals_torch_update(kw):
    tr, buf, start = _trainer_with_state(num_steps=256, num_minibatches=8, epochs=3, **kw)
    before = torch.cat([p.flatten() for k in ("policy", "value") for p in start[k].values()])
    out = _run_both(tr, buf, start)
    (pt, st_t, opt_t, rng_t), (pn, st_n, opt_n, rng_n) = out["torch"], out["numpy"]
    assert (pt - before).abs().max() > 1e-3  # the update moved the parameters
    torch.testing.assert_close(pn, pt, rtol=0, atol=1e-6)
    for i, s in opt_t["state"].items():
        assert float(opt_n["state"][i]["step"]) == float(s["step"])
        torch.testing.assert_close(opt_n["state"][i]["exp_avg"], s["exp_avg"], rtol=0, atol=1e-7)
        torch.testing.assert_close(opt_n["state"][i]["exp_avg_sq"], s["exp_avg_sq"], rtol=1e-4,
                                   atol=1e-10)
    assert rng_t == rng_n  # the same minibatch permutations were drawn
    for k in ("pg_loss", "v_loss", "entropy", "approx_kl", "clip_frac"):
        assert st_n[k] == pytest.approx(st_t[k], rel=1e-4, abs=1e-6)
    assert st_n["ratio_dev0"] < 1e-5 and st_t["ratio_dev0"] < 1e-5
    tr.close()


def _sa_updates_both_backends(scale_mean: float = 1.0, **kw) -> tuple[dict, dict]:
    """One SA-PPO update on the same rollout from the same state by the torch and the numpy
    path: per backend (parameters, regulariser values, SA generator state), and the start."""
    cfg = SAPPOConfig(env_id="Pendulum-v1", total_steps=4 * 128, num_steps=128, num_minibatches=4,
                      epochs=2, kappa=0.5, tensorboard=False, checkpoint_every=0, **kw)
    tr = SAPPOTrainer(cfg)
    with torch.no_grad():
        tr.policy_net.mean_net[-1].weight.mul_(scale_mean)
    tr.iteration = 3  # past the ramp: the regulariser is on
    buf, _ = tr.collect()
    start = copy.deepcopy(tr.state_dict())
    out = {}
    for backend in ("torch", "numpy"):
        tr.load_state_dict(copy.deepcopy(start))
        tr._sa_values = []
        tr.update_backend = backend
        tr._update_mlp(buf)
        out[backend] = (flat_params(tr), list(tr._sa_values), tr._sa_gen.get_state())
    tr.close()
    return out, start


def test_numpy_update_with_sa_regulariser_hook_equals_torch():
    """SA-PPO's convex regulariser runs in torch inside the numpy step: same update as autograd."""
    out, _ = _sa_updates_both_backends(eps=0.1)
    assert len(out["numpy"][1]) == 8 and min(out["numpy"][1]) > 0
    np.testing.assert_allclose(out["numpy"][1], out["torch"][1], rtol=1e-4)
    torch.testing.assert_close(out["numpy"][0], out["torch"][0], rtol=0, atol=1e-6)


@pytest.mark.parametrize("detach_std", [False, True])
def test_numpy_update_with_sgld_regulariser_equals_torch(detach_std):
    """The SGLD regulariser in numpy (samdp.deep.methods.numpy_sa): the same draws from the trainer's
    generator, the same regulariser values and the same update as the torch path."""
    out, start = _sa_updates_both_backends(scale_mean=50.0, eps=0.2, sa_method="sgld",
                                           sa_sgld_steps=5, sa_detach_std=detach_std)
    before = torch.cat([p.flatten() for k in ("policy", "value") for p in start[k].values()])
    assert (out["torch"][0] - before).abs().max() > 1e-3
    assert len(out["numpy"][1]) == 8 and min(out["numpy"][1]) > 1e-5
    np.testing.assert_allclose(out["numpy"][1], out["torch"][1], rtol=1e-4)
    torch.testing.assert_close(out["numpy"][0], out["torch"][0], rtol=0, atol=1e-6)
    assert torch.equal(out["numpy"][2], out["torch"][2])  # the same number of draws


@pytest.mark.parametrize("seed", range(4))
def test_numpy_sgld_regulariser_equals_autograd(seed):
    from samdp.deep.engine.networks import MLPPolicyNet
    from samdp.deep.methods.numpy_sa import sgld_regularizer
    from samdp.deep.methods.sa_reg import sa_regularizer_sgld

    rng = np.random.default_rng(seed)
    d, a, b = int(rng.integers(2, 12)), int(rng.integers(1, 5)), int(rng.integers(1, 40))
    eps, steps = float(rng.uniform(0.01, 0.3)), int(rng.integers(1, 12))
    torch.manual_seed(seed)
    net = MLPPolicyNet(d, a, (16, 8))
    with torch.no_grad():
        net.log_std.uniform_(-1.0, 0.5)
        net.mean_net[-1].weight.mul_(30)
    obs = torch.randn(b, d)
    mean = net(obs)
    g_t = torch.Generator().manual_seed(seed)
    reg = sa_regularizer_sgld(net, None, obs, eps, steps=steps, generator=g_t, mean=mean,
                              detach_center=True)
    params = list(net.parameters())
    grads = dict(zip(map(id, params), torch.autograd.grad(reg, params), strict=True))
    linears, layers = flat_layers(net)
    g_log_std = np.full(a, np.nan, np.float32)
    g_n = torch.Generator().manual_seed(seed)
    value = sgld_regularizer(layers, net.log_std.detach().numpy(), obs.numpy(),
                             mean.detach().numpy(), eps, steps, g_n, g_log_std=g_log_std)
    assert value == pytest.approx(float(reg.detach()), rel=1e-5, abs=1e-9)
    assert torch.equal(g_t.get_state(), g_n.get_state())
    assert_grads_match([(grads[id(net.log_std)], g_log_std)], linears, layers, grads)


def test_seeded_training_with_fast_paths_is_deterministic():
    def run():
        tr = PPOTrainer(tiny_config(total_steps=3 * 64))
        while not tr.done:
            tr.iterate()
        p = flat_params(tr)
        tr.close()
        return p

    assert torch.equal(run(), run())


@pytest.mark.parametrize("env_id", ["Hopper-v5", "Pendulum-v1"])
def test_step_vec_env_equals_sync_vector_env_step(env_id):
    """Same observations, rewards, flags, final observations and resets as gymnasium's step."""
    fast, ref = make_vec_env(env_id, 2), make_vec_env(env_id, 2)
    o1, _ = fast.reset(seed=3)
    o2, _ = ref.reset(seed=3)
    np.testing.assert_array_equal(o1, o2)
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(450):
        a = rng.uniform(-1, 1, (2, *fast.single_action_space.shape)).astype(np.float32)
        a = np.clip(a, fast.single_action_space.low, fast.single_action_space.high)
        got, want = step_vec_env(fast, a), ref.step(a)
        for x, y in zip(got[:4], want[:4], strict=True):
            assert x.dtype == y.dtype
            np.testing.assert_array_equal(x, y)
        done = want[2] | want[3]
        if done.any():
            ends += int(done.sum())
            for n in np.flatnonzero(done):
                np.testing.assert_array_equal(got[4]["final_obs"][n], want[4]["final_obs"][n])
        else:
            assert "final_obs" not in got[4]
    assert ends >= 2  # resets were exercised
    fast.close()
    ref.close()


def test_step_vec_env_passes_other_envs_through():
    class Proxy:
        def __init__(self, env):
            self.env = env

        def step(self, a):
            return ("proxied", a)

    assert step_vec_env(Proxy(None), 1) == ("proxied", 1)
    env = gym.vector.SyncVectorEnv([lambda: gym.make("Pendulum-v1")],
                                   autoreset_mode=gym.vector.AutoresetMode.NEXT_STEP)
    env.reset(seed=0)
    out = step_vec_env(env, np.zeros((1, 1), np.float32))
    assert "final_obs" not in out[4] and out[0].shape == (1, 3)
    env.close()


def test_lstm_pair_step_equals_two_single_steps():
    torch.manual_seed(0)
    pol, val = LSTMPolicyNet(5, 2, hidden=8), LSTMValueNet(5, hidden=8)
    with torch.no_grad():
        pol.head.weight.mul_(50)
    fp, fv, f2 = lstm_snapshot(pol), lstm_snapshot(val), lstm_pair_snapshot(pol, val)
    rng = np.random.default_rng(1)
    hp = cp = hv = cv = np.zeros((3, 8), np.float32)
    h = c = np.zeros((3, 16), np.float32)
    for _ in range(200):
        x = (3 * rng.standard_normal((3, 5))).astype(np.float32)
        m1, hp, cp = fp(x, hp, cp)
        _, hv, cv = fv(x, hv, cv)
        m2, h, c = f2(x, h, c)
        # same float32 expressions; only BLAS blocking of the wider products could reorder sums
        np.testing.assert_allclose(m2, m1, rtol=0, atol=1e-6)
        np.testing.assert_allclose(h, np.concatenate([hp, hv], 1), rtol=0, atol=1e-6)
        np.testing.assert_allclose(c, np.concatenate([cp, cv], 1), rtol=0, atol=1e-6)
    assert np.abs(m1).max() > 0.1
    with pytest.raises(ValueError, match="differ in width"):
        lstm_pair_snapshot(pol, LSTMValueNet(5, hidden=4))


def test_unknown_update_backend_is_rejected():
    tr = PPOTrainer(tiny_config())
    tr.update_backend = "jax"
    with pytest.raises(ValueError, match="update_backend"):
        tr._update_mlp(tr.collect()[0])
    tr.close()


def _lstm_updates_both_ways(tr: PPOTrainer, buf) -> dict[str, torch.Tensor]:
    start = copy.deepcopy(tr.state_dict())
    gen = tr._sa_gen.get_state() if hasattr(tr, "_sa_gen") else None
    out = {}
    for backend in ("torch", "numpy"):
        tr.load_state_dict(copy.deepcopy(start))
        if gen is not None:
            tr._sa_gen.set_state(gen.clone())
        tr.update_backend = backend
        tr._update_lstm(buf)
        out[backend] = flat_params(tr)
    before = torch.cat([p.flatten() for k in ("policy", "value") for p in start[k].values()])
    assert (out["torch"] - before).abs().max() > 3e-4  # a few Adam steps moved the parameters
    return out


def test_lstm_one_pass_update_equals_chunk_states_then_forward():
    """Pendulum (200-step episodes) over 2 x 256 steps: segments of 2-3 BPTT chunks, some
    continuing from the previous rollout; one minibatch per epoch."""
    tr = PPOTrainer(tiny_config(network="lstm", num_steps=256, num_envs=2, num_minibatches=1,
                                epochs=3))
    tr.collect()
    buf, _ = tr.collect()
    d = tr._prepare_lstm(buf)
    assert d["K"] >= 2 and not buf.episode_start.all()
    mean, st = tr._chunked_forward(tr.policy_net, d, d["s_pol"])
    sp = tr._stack_chunk_states(tr.policy_net.chunk_states(d["x"], 100, d["s_pol"]), d["keep"])
    with torch.no_grad():
        ref, _ = tr.policy_net(d["xc"], sp)
    torch.testing.assert_close(st.h, sp.h, rtol=0, atol=1e-6)
    torch.testing.assert_close(mean.detach(), ref, rtol=0, atol=1e-6)
    # trimmed groups: same outputs on the real steps, zeros on the padding, same entering states
    lengths = d["valid"].sum(1)
    assert len(set(lengths.tolist())) >= 3 and lengths.min() < 100  # partial chunks, mixed
    mean_t, st_t = tr._chunked_forward(tr.policy_net, d, d["s_pol"], trim=True)
    torch.testing.assert_close(st_t.h, sp.h, rtol=0, atol=1e-6)
    torch.testing.assert_close(mean_t.detach()[d["valid"]], ref[d["valid"]], rtol=0, atol=1e-6)
    assert (mean_t[~d["valid"]] == 0).all()
    out = _lstm_updates_both_ways(tr, buf)
    torch.testing.assert_close(out["numpy"], out["torch"], rtol=0, atol=1e-6)
    tr.close()


def test_lstm_one_pass_update_with_sgld_regulariser_equals_reference():
    from samdp.deep.methods.atla_ppo import ATLAConfig, ATLATrainer

    tr = ATLATrainer(ATLAConfig(env_id="Pendulum-v1", network="lstm", kappa=0.3,
                                sa_method="sgld", sa_sgld_steps=2, eps=0.1, hidden=(16,),
                                num_steps=256, num_minibatches=1, epochs=2, total_steps=4 * 256,
                                tensorboard=False, checkpoint_every=0))
    tr.iteration = 3  # regulariser at full radius
    tr.collect()
    buf, _ = tr.collect()
    tr._sa_values = []
    out = _lstm_updates_both_ways(tr, buf)
    assert len(tr._sa_values) == 2 * 2 and min(tr._sa_values) > 0
    torch.testing.assert_close(out["numpy"], out["torch"], rtol=0, atol=1e-6)
    tr.close()


def test_lstm_snapshot_equals_reference_cell_bit_for_bit():
    """The one-tanh acting step (sigmoid gates through pre-halved weights) against the plain
    sigmoid cell of the attacks' numpy LSTM (:class:`NumpyLSTMStep`): identical float32 values."""
    from samdp.deep.engine.numpy_nets import NumpyLSTMStep

    torch.manual_seed(0)
    pol = LSTMPolicyNet(11, 3, hidden=64)
    with torch.no_grad():
        pol.head.weight.mul_(50)
    f, ref = lstm_snapshot(pol), NumpyLSTMStep(pol)
    rng = np.random.default_rng(2)
    for B in (1, 3):
        h = c = np.zeros((B, 64), np.float32)
        for _ in range(300):
            x = (3 * rng.standard_normal((B, 11))).astype(np.float32)
            m1, h1, c1 = f(x, h, c)
            m2, h2, c2, _ = ref.cell(x, h, c)
            np.testing.assert_array_equal(m1, m2)
            np.testing.assert_array_equal(h1, h2)
            np.testing.assert_array_equal(c1, c2)
            h, c = h1, c1
        assert np.abs(m1).max() > 0.1 and np.abs(c).max() > 0.5  # gates far from their middle


def test_frozen_normaliser_without_statistics_is_its_clip_bit_for_bit():
    """A frozen observation normaliser with no statistics (ATLA's adversary) on float32 input:
    the clip alone, against the float64 formula, over a sweep of float32 bit patterns (NaN stays
    NaN, whatever its payload); float64 input, statistics, or not frozen take the formula."""
    from samdp.deep.engine.normalize import ObsNormalizer

    norm = ObsNormalizer(7)
    norm.frozen = True
    bits = np.arange(0, 2**32, 4099, dtype=np.uint64).astype(np.uint32)
    x = bits[: len(bits) // 7 * 7].view(np.float32).reshape(-1, 7)
    x = np.concatenate([x, np.float32([[10, -10, 0, -0.0, 1e-45, 9.999999, 10.000001]])])
    with np.errstate(invalid="ignore", over="ignore"):
        want = np.minimum(np.maximum(x.astype(np.float64) / (1.0 + 1e-8), -10), 10)
        want = want.astype(np.float32)
    got = norm(x)
    assert got.dtype == np.float32 and got is not x
    nan = np.isnan(want)
    assert np.array_equal(np.isnan(got), nan)
    np.testing.assert_array_equal(got.view(np.uint32)[~nan], want.view(np.uint32)[~nan])
    x64 = np.float64([[1 + 2**-40] * 7])  # not a float32: the formula, which rounds it away
    assert norm(x64)[0, 0] == np.float32(x64[0, 0] / (1 + 1e-8))
    norm.rms.update(np.ones((2, 7)) * [[1.0], [3.0]])
    np.testing.assert_array_equal(norm(np.float32([[2.0] * 7])), np.zeros((1, 7), np.float32))


def test_reward_scaler_one_env_float_path_equals_array_path_bit_for_bit():
    """One environment: Python-float reward scaling against the array formula (running return,
    RunningMeanStd's Welford step and std, clip, reset at episode ends), bit for bit."""
    from samdp.deep.engine.normalize import RewardScaler, RunningMeanStd

    rng = np.random.default_rng(3)
    fast = RewardScaler(1, 0.99, clip=3.0)
    rms, ret = RunningMeanStd(()), np.zeros(1)
    clipped = 0
    for t in range(3000):
        r = rng.normal(0.5, 1.0, 1) + (40.0 if t % 500 == 499 else 0.0)  # a jump: clipped
        done = np.array([rng.random() < 0.02])
        got = fast(r, done)
        ret = ret * 0.99 + r
        rms.update(ret)
        want = np.minimum(np.maximum(r / (rms.std + 1e-8), -3.0), 3.0).astype(np.float32)
        ret = np.where(done, 0.0, ret)
        assert got.dtype == want.dtype and got.shape == (1,)
        np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(fast.ret, ret)
        clipped += int(abs(want[0]) == 3.0)
    assert fast.rms.count == rms.count and fast.rms.mean == rms.mean and fast.rms.var == rms.var
    assert clipped > 0
    d = fast.state_dict()  # a state that loads back and continues identically
    again = RewardScaler(1, 0.99, clip=3.0)
    again.load_state_dict(d)
    np.testing.assert_array_equal(again(np.array([1.5]), np.array([False])),
                                  fast(np.array([1.5]), np.array([False])))


def test_rollout_noise_drawn_at_once_equals_per_step_draws():
    """The rollout draws its action noise for all steps at once: same numbers and the same
    generator state afterwards as one draw per step (what the minibatch permutations then use)."""
    a, b = np.random.default_rng(5), np.random.default_rng(5)
    at_once = a.standard_normal((2048, 2, 3)).astype(np.float32)
    per_step = np.stack([b.standard_normal((2, 3)).astype(np.float32) for _ in range(2048)])
    np.testing.assert_array_equal(at_once, per_step)
    assert a.bit_generator.state == b.bit_generator.state
    tr = PPOTrainer(tiny_config(num_steps=64))
    state = copy.deepcopy(tr.rng.bit_generator.state)
    buf, _ = tr.collect()
    ref = np.random.default_rng()
    ref.bit_generator.state = state
    noise = ref.standard_normal((64, 1, buf.act.shape[-1])).astype(np.float32)
    std = torch.exp(tr.policy_net.log_std).detach().numpy()
    np.testing.assert_array_equal(buf.act, buf.mean + std * noise)
    assert tr.rng.bit_generator.state == ref.bit_generator.state
    tr.close()

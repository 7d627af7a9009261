"""WocaR-PPO: soundness of the action box, PGD inside the box, the TD target's min (brute force on
a hand-built linear critic), the advantage mix and its ramp, seeded determinism and resume, the
registry, presets and the CLI. Tiny budgets, CPU."""

import copy
import itertools
import json

import numpy as np
import pytest
import torch
from torch import nn

from samdp.deep.engine.networks import MLPPolicyNet
from samdp.deep.engine.ppo import PPOTrainer
from samdp.deep.methods import get_method
from samdp.deep.methods.crown import Bounds
from samdp.deep.methods.sa_reg import linear_ramp
from samdp.deep.methods.wocar import (
    WocaRConfig,
    WocaRTrainer,
    WorstCaseQNet,
    action_box,
    mix_advantages,
    polyak_update,
    worst_action,
    worst_case_td_target,
)

EPS = 0.1


def wocar_config(**kw):
    base = dict(env_id="Pendulum-v1", total_steps=4 * 64, num_steps=64, num_minibatches=2,
                epochs=1, hidden=(16, 16), eps=EPS, tensorboard=False, checkpoint_every=0,
                sa_sgld_steps=2, wocar_q_epochs=2, wocar_pgd_steps=5)
    base.update(kw)
    return WocaRConfig(**base)


def all_params(tr):
    nets = (tr.policy_net, tr.value_net, tr.q_net, tr.q_target)
    return [torch.cat([p.detach().flatten().clone() for p in n.parameters()]) for n in nets]


def random_policy(obs_dim, act_dim, seed):
    torch.manual_seed(seed)
    net = MLPPolicyNet(obs_dim, act_dim, hidden=(16, 16))
    for m in net.mean_net:  # larger weights than the 0.01 output gain: a non-trivial box
        if isinstance(m, nn.Linear):
            nn.init.normal_(m.weight, std=1.0)
            nn.init.normal_(m.bias, std=0.5)
    return net


@pytest.mark.parametrize("method", ["ibp", "crown-ibp", "crown"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_action_box_contains_the_mean_of_every_perturbed_input(method, seed):
    net = random_policy(5, 3, seed)
    g = torch.Generator().manual_seed(seed)
    obs = torch.randn(8, 5, generator=g)
    eps = 0.2
    box = action_box(net, obs, eps, method)
    assert box.lower.shape == (8, 3) and not box.lower.requires_grad
    assert bool(box.contains(net(obs)).all())
    for _ in range(64):  # uniform points of the ball, and its vertices
        u = 2 * torch.rand(obs.shape, generator=g) - 1
        for x in (obs + eps * u, obs + eps * torch.sign(u)):
            with torch.no_grad():
                assert bool(box.contains(net(x), tol=1e-5).all())


def test_worst_action_stays_in_the_box_and_beats_centre_and_random_points():
    torch.manual_seed(0)
    q = WorstCaseQNet(4, 3, hidden=(16, 16))
    g = torch.Generator().manual_seed(1)
    obs = torch.randn(32, 4, generator=g)
    c = torch.randn(32, 3, generator=g) * 0.5
    w = torch.rand(32, 3, generator=g) * 0.6
    w[0] = 0.0  # a degenerate box: the centre itself
    box = Bounds(c - w / 2, c + w / 2)
    a = worst_action(q, obs, box, steps=50)
    assert a.shape == (32, 3) and bool(box.contains(a).all())
    assert torch.equal(a[0], c[0])
    assert all(p.grad is None for p in q.parameters())  # parameters untouched
    with torch.no_grad():
        qa, qc = q(obs, a), q(obs, box.center)
        assert bool((qa <= qc).all())
        assert float((qc - qa)[1:].min()) > 0  # PGD moved every non-degenerate row
        pts = box.lower + box.width * torch.rand(512, 32, 3, generator=g)
        q_rand = q(obs.expand(512, -1, -1), pts)  # (512, 32)
        assert bool((qa <= q_rand.min(0).values + 1e-5).all())


@pytest.mark.parametrize("hidden", [(16, 16), (8,), (12, 10, 6)])
def test_worst_action_numpy_path_takes_the_autograd_steps(hidden):
    torch.manual_seed(2)
    q = WorstCaseQNet(5, 3, hidden=hidden)
    g = torch.Generator().manual_seed(4)
    obs = torch.randn(64, 5, generator=g)
    c = torch.randn(64, 3, generator=g) * 0.5
    w = torch.rand(64, 3, generator=g) * 0.6
    box = Bounds(c - w / 2, c + w / 2)
    a_np = worst_action(q, obs, box, steps=30)  # a WorstCaseQNet: numpy by default
    a_t = worst_action(q, obs, box, steps=30, numpy=False)
    assert a_np.dtype == torch.float32 and bool(box.contains(a_np).all())
    # the same signed steps: float32 rounding of another kernel may flip a sign where the
    # gradient is ~0, so almost every coordinate equals the autograd path's
    same = (a_np - a_t).abs() <= 1e-6
    assert float(same.float().mean()) > 0.98
    with torch.no_grad():
        torch.testing.assert_close(q(obs, a_np), q(obs, a_t), rtol=1e-3, atol=1e-3)
        assert bool((q(obs, a_np) <= q(obs, box.center)).all())
    with pytest.raises(TypeError, match="WorstCaseQNet"):
        worst_action(lambda s, a: a.sum(-1), obs, box, steps=3, numpy=True)


def test_td_target_is_the_target_critic_at_the_minimising_vertex():
    """Linear policy (exact box W s' + b +- |W| eps) and linear critics: the min over the box is at
    a vertex, found here by enumerating all 2^A vertices; the target critic is evaluated there."""
    g = torch.Generator().manual_seed(3)
    D, A, B, eps, gamma = 4, 3, 6, 0.15, 0.9
    policy = nn.Sequential(nn.Linear(D, A))
    with torch.no_grad():
        policy[0].weight.copy_(torch.randn(A, D, generator=g))
        policy[0].bias.copy_(torch.randn(A, generator=g))
    cq, dq = torch.randn(A, generator=g), torch.randn(D, generator=g)
    ct = torch.randn(A, generator=g)

    def q_net(s, a):
        return a @ cq + s @ dq

    def q_target(s, a):
        return (a @ ct + s @ dq).tanh() + 2.0

    nxt = torch.randn(B, D, generator=g)
    r = torch.randn(B, generator=g)
    term = torch.tensor([False, True, False, False, True, False])
    box = action_box(policy, nxt, eps, "ibp")
    W, b = policy[0].weight.detach(), policy[0].bias.detach()
    centre, rad = nxt @ W.T + b, eps * W.abs().sum(1)
    torch.testing.assert_close(box.lower, centre - rad, rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(box.upper, centre + rad, rtol=1e-5, atol=1e-5)
    y = worst_case_td_target(q_net, q_target, nxt, r, term, gamma, box, pgd_steps=50)
    expected = []
    for i in range(B):
        verts = [centre[i] + torch.tensor(s) * rad for s in itertools.product((-1.0, 1.0),
                                                                                repeat=A)]
        best = min(verts, key=lambda v: float(q_net(nxt[i:i + 1], v[None])))
        boot = 0.0 if term[i] else float(q_target(nxt[i:i + 1], best[None]))
        expected.append(float(r[i]) + gamma * boot)
    torch.testing.assert_close(y, torch.tensor(expected), rtol=1e-5, atol=1e-5)
    # the min matters: at the box centre the bootstrapped targets would differ
    y_c = r + gamma * (~term) * q_target(nxt, box.center)
    assert float((y - y_c).abs()[~term].min()) > 1e-4


def test_mix_advantages_and_polyak():
    g = torch.Generator().manual_seed(0)
    adv, q = torch.randn(100, generator=g) * 3 + 1, torch.randn(100, generator=g) * 7 - 2
    z = lambda x: (x - x.mean()) / x.std()  # noqa: E731
    torch.testing.assert_close(mix_advantages(adv, q, 0.0), z(adv))
    torch.testing.assert_close(mix_advantages(adv, q, 0.5), z(adv) + 0.5 * z(q))
    with pytest.raises(ValueError, match="differ"):
        mix_advantages(adv, q[:5], 0.5)
    a, b = nn.Linear(2, 2), nn.Linear(2, 2)
    wa, wb = a.weight.detach().clone(), b.weight.detach().clone()
    polyak_update(a, b, 0.25)
    torch.testing.assert_close(a.weight.detach(), 0.75 * wa + 0.25 * wb)


def test_weight_follows_its_ramp_and_enters_the_advantage():
    tr = WocaRTrainer(wocar_config(wocar_weight=0.6, wocar_ramp_fraction=0.5))
    rows = []
    while not tr.done:
        rows.append(tr.iterate())
    assert [r["wocar_weight"] for r in rows] == pytest.approx(
        [linear_ramp(i, 4, 0.6, 0.5) for i in range(4)])
    assert [r["wocar_weight"] for r in rows] == pytest.approx([0.0, 0.3, 0.6, 0.6])
    for r in rows:
        assert np.isfinite(r["q_loss"]) and r["box_width"] > 0 and r["wocar_s"] > 0
    assert rows[-1]["sa_reg"] > 0
    # the advantage PPO updates on is the mix of PPO's GAE advantage and Q_w_target(s, a)
    tr.iteration = 1
    buf, _ = tr.collect()
    base = PPOTrainer._prepare_mlp(tr, buf)
    d = tr._prepare_mlp(buf)
    with torch.no_grad():
        q = tr.q_target(d["obs"], d["act"])
    torch.testing.assert_close(d["adv"], mix_advantages(base["adv"], q, 0.3))
    tr.close()


def test_seeded_training_on_hopper_is_deterministic_and_resume_round_trips():
    cfg = wocar_config(env_id="Hopper-v5", eps=-1.0, wocar_eps=-1.0)  # the paper's radius
    assert cfg.box_eps == cfg.attack_eps == 0.075

    def run():
        tr = WocaRTrainer(cfg)
        tr.iterate()
        tr.iterate()
        return tr

    a, b = run(), run()
    for x, y in zip(all_params(a), all_params(b), strict=True):
        assert torch.equal(x, y)
    c = WocaRTrainer(wocar_config(env_id="Hopper-v5", eps=-1.0, seed=1))
    c.iterate()
    c.iterate()
    assert not torch.equal(all_params(a)[2], all_params(c)[2])
    # resume: a fresh trainer restored from a's state continues exactly like a restored to it
    state = copy.deepcopy(a.state_dict())
    fresh = WocaRTrainer(cfg)
    fresh.load_state_dict(copy.deepcopy(state))
    a.load_state_dict(state)
    for x, y in zip(all_params(a), all_params(fresh), strict=True):
        assert torch.equal(x, y)
    sa, sf = a.iterate(), fresh.iterate()
    assert sa["q_loss"] == sf["q_loss"] and fresh.iteration == 3
    for x, y in zip(all_params(a), all_params(fresh), strict=True):
        assert torch.equal(x, y)
    ppo = PPOTrainer(cfg)
    with pytest.raises(ValueError, match="worst-attack critic"):
        fresh.load_state_dict(ppo.state_dict())
    for tr in (a, b, c, fresh, ppo):
        tr.close()


def test_registry_presets_and_validation():
    from samdp.deep import resolve_config

    assert get_method("wocar-ppo").load_trainer() is WocaRTrainer

    def resolve(env):
        return resolve_config(env, "wocar-ppo")

    expect = {"Hopper-v5": (0.075, 0.1, 0.8, 2_000_000), "Walker2d-v5": (0.05, 0.1, 0.8, 2_000_000),
              "HalfCheetah-v5": (0.15, 0.1, 0.5, 2_000_000), "Ant-v5": (0.15, 0.003, 0.8, 10_000_000)}
    for env, (eps, kappa, w, steps) in expect.items():
        c = resolve(env)
        assert isinstance(c, WocaRConfig) and c.network == "mlp"
        assert (c.attack_eps, c.box_eps, c.kappa, c.wocar_weight, c.total_steps) == (
            eps, 0.01, kappa, w, steps)  # the released code's box radius, whatever the eps
        assert (c.sa_method, c.sa_sgld_steps, c.wocar_bound, c.wocar_pgd_steps) == (
            "sgld", 10, "ibp", 50)
    with pytest.raises(ValueError, match="MLP"):
        WocaRConfig(env_id="Hopper-v5", network="lstm")
    with pytest.raises(ValueError, match="wocar_bound"):
        WocaRConfig(env_id="Hopper-v5", wocar_bound="exact")
    with pytest.raises(ValueError, match="wocar_weight"):
        WocaRConfig(env_id="Hopper-v5", wocar_weight=-0.1)
    with pytest.raises(ValueError, match="wocar_q_tau"):
        WocaRConfig(env_id="Hopper-v5", wocar_q_tau=0.0)
    assert WocaRConfig(env_id="Hopper-v5", eps=0.075, wocar_eps=-1.0).box_eps == 0.075


def test_cli_trains_and_resumes(tmp_path):
    from samdp.deep.train import main

    out = tmp_path / "run"
    argv = ["--env", "Hopper-v5", "--method", "wocar-ppo", "--steps", "128", "--out", str(out),
            "--no-progress", "--set", "num_steps=64", "--set", "num_minibatches=2",
            "--set", "epochs=1", "--set", "hidden=16,16", "--set", "tensorboard=false",
            "--set", "sa_sgld_steps=2", "--set", "wocar_q_epochs=1", "--set", "wocar_pgd_steps=5"]
    assert main(argv) == 0
    header = (out / "log.csv").read_text().splitlines()[0].split(",")
    assert {"q_loss", "q_worst", "box_width", "wocar_weight", "sa_reg"} <= set(header)
    assert json.loads((out / "config.json").read_text())["wocar_q_epochs"] == 1
    assert main(["--resume", str(out), "--steps", "192", "--no-progress"]) == 0
    ck = torch.load(out / "checkpoint.pt", map_location="cpu", weights_only=False)
    assert ck["iteration"] == 3 and "q_target" in ck["wocar"]


@pytest.mark.parametrize("iterations", [1, 2])
def test_numpy_critic_steps_equal_the_torch_path(iterations):
    """The critic's TD epochs in numpy (the default) against the torch reference
    (``update_backend = "torch"``), from the same state on the same batch: critic, target and
    Adam state agree to float32 rounding, after Adam's first steps and later ones."""
    cfg = wocar_config(env_id="Hopper-v5", eps=-1.0, wocar_q_epochs=3, num_minibatches=4)
    tr = WocaRTrainer(cfg)
    for _ in range(iterations - 1):
        tr.iterate()
    buf, _ = tr.collect()
    start = copy.deepcopy(tr.state_dict())
    out = {}
    for backend in ("torch", "numpy"):
        tr.load_state_dict(copy.deepcopy(start))
        tr.update_backend = backend
        stats = tr.train_worst_q(buf)
        st = tr.q_optimizer.state_dict()["state"]
        out[backend] = (stats, all_params(tr)[2:],
                        torch.cat([st[i]["exp_avg_sq"].flatten() for i in sorted(st)]),
                        {int(float(st[i]["step"])) for i in st})
    tr.close()
    (s_t, p_t, v_t, n_t), (s_n, p_n, v_n, n_n) = out["torch"], out["numpy"]
    assert n_t == n_n == {iterations * 3 * 4}
    assert s_n["q_loss"] == pytest.approx(s_t["q_loss"], rel=1e-4)
    assert s_n["box_width"] == s_t["box_width"]
    before = torch.cat([v.flatten() for v in start["wocar"]["q"].values()])
    assert (p_t[0] - before).abs().max() > 1e-4  # the critic moved
    for a, b in zip(p_n, p_t, strict=True):
        torch.testing.assert_close(a, b, rtol=0, atol=1e-5)
    torch.testing.assert_close(v_n, v_t, rtol=1e-3, atol=1e-12)

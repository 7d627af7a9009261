"""Released agents (SA-PPO / ATLA ``.model`` files) load as our agents, without their code."""

import os
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from released_files import reference_filter, reference_lstm, reference_mlp, write_released

from samdp.deep.agents.published import (
    PublishedFormatError,
    load_published,
    load_published_adversary,
    published_key,
)
from samdp.deep.agents.safe_unpickle import UnsafePickleError

RELEASED = Path(os.environ.get("SAMDP_SHARED", Path(__file__).resolve().parents[3] / "shared")
                ) / "released-agents"


def _hopper_obs(steps: int = 30, seed: int = 3) -> np.ndarray:
    """Raw Hopper-v5 observations along a random-action episode ``(steps, 11)``."""
    import gymnasium as gym

    env = gym.make("Hopper-v5")
    o, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(steps):
        out.append(o)
        o, _, term, trunc, _ = env.step(rng.uniform(-1, 1, 3))
        if term or trunc:
            o, _ = env.reset()
    env.close()
    return np.array(out)


@pytest.mark.parametrize("legacy", [False, True], ids=["zip", "legacy"])
def test_mlp_file_acts_as_the_authors_forward_pass(tmp_path, legacy):
    f = tmp_path / "model-sappo-hopper.model"
    ref = write_released(f, legacy=legacy)
    assert "policy_gradients" not in sys.modules and "gym" not in sys.modules
    agent = load_published(f)
    assert "policy_gradients" not in sys.modules and "gym" not in sys.modules
    assert agent.meta["env_id"] == "Hopper-v5" and agent.meta["layout"] == "mlp"
    assert agent.meta["format"] == ("legacy" if legacy else "zip")
    assert set(agent.meta["ignored_keys"]) == {"policy_opt", "val_opt"}
    obs = _hopper_obs()
    x = reference_filter(obs, ref["mean"], ref["s"], ref["n"])
    want = np.clip(reference_mlp(ref["policy"], x), -1, 1)
    got, _ = agent.act(obs, None, deterministic=True)
    np.testing.assert_allclose(got, want, atol=2e-5)
    v, _ = agent.value(torch.from_numpy(agent.normalize(obs)))
    np.testing.assert_allclose(v.detach().numpy(), reference_mlp(ref["value"], x, "final")[:, 0],
                               atol=2e-5)
    np.testing.assert_allclose(agent.policy_std().detach().numpy(),
                               np.exp(ref["policy"]["log_stdev"].numpy()), rtol=1e-6)


@pytest.mark.parametrize("legacy", [False, True], ids=["zip", "legacy"])
def test_lstm_file_acts_as_the_authors_forward_pass(tmp_path, legacy):
    f = tmp_path / "model-lstm-ppo-hopper.model"
    ref = write_released(f, kind="lstm", legacy=legacy, seed=1)
    agent = load_published(f)
    assert agent.recurrent and agent.meta["layout"] == "lstm"
    obs = _hopper_obs(25, seed=5)
    want = np.clip(reference_lstm(ref["policy"], reference_filter(obs, ref["mean"], ref["s"],
                                                                   ref["n"])), -1, 1)
    state, got = None, []
    for o in obs:
        a, state = agent.act(o, state, deterministic=True)
        got.append(a)
    np.testing.assert_allclose(np.array(got), want, atol=5e-5)


def test_a_foreign_pickled_class_is_refused_and_never_runs(tmp_path):
    marker = tmp_path / "ran"

    class Payload:
        def __reduce__(self):
            return (os.system, (f"touch {marker}",))

    f = tmp_path / "model-ppo-hopper.model"
    write_released(f, extra={"note": Payload()})
    with pytest.raises(UnsafePickleError) as e:
        load_published(f)
    assert str(f) in str(e.value) and "system" in str(e.value)
    assert not marker.exists()


def test_ant_v2_layout_maps_onto_ant_v5(tmp_path):
    import gymnasium as gym

    rng = np.random.default_rng(4)
    mean, s = rng.normal(0, 1, 111), rng.uniform(1, 2, 111) * 999
    mean[27:33], s[27:33] = 0.0, 0.0           # the world body: always 0 in -v2
    s[40:46] = 0.0                             # a body that never touched anything in training
    f = tmp_path / "model-ppo-ant.model"
    ref = write_released(f, env="ant", obs_dim=111, act_dim=8, filter_mean=mean, filter_s=s)
    agent = load_published(f)
    assert agent.obs_dim == 105 and agent.meta["env_id"] == "Ant-v5"
    env = gym.make("Ant-v5")
    o, _ = env.reset(seed=0)
    for _ in range(20):  # a recorded observation with contacts
        o, *_ = env.step(rng.uniform(-1, 1, 8))
    env.close()
    v2 = np.insert(o, 27, np.zeros(6))         # -v2's layout: the world body's 6 entries at 27
    assert v2.shape == (111,)
    x = reference_filter(v2, mean, s, 1000)
    x[40:46] = 0.0                             # held at what the agent always saw in training
    want = np.clip(reference_mlp(ref["policy"], x[None]), -1, 1)[0]
    got, _ = agent.act(o, None)
    np.testing.assert_allclose(got, want, atol=2e-5)
    # the constant entries stay at 0 after normalisation whatever -v5 reports there
    o2 = o.copy()
    o2[40 - 6:46 - 6] = 0.7
    assert np.abs(agent.normalize(o2)[34:40]).max() < 1e-20


def test_ant_file_with_moving_world_entries_is_refused(tmp_path):
    s = np.full(111, 999.0)
    f = tmp_path / "model-ppo-ant.model"
    write_released(f, env="ant", obs_dim=111, act_dim=8, filter_mean=np.zeros(111), filter_s=s)
    with pytest.raises(PublishedFormatError, match="world-body"):
        load_published(f)


def test_mismatched_environment_is_refused(tmp_path):
    f = tmp_path / "model-ppo-hopper.model"
    write_released(f)
    with pytest.raises(PublishedFormatError, match="trained on Hopper"):
        load_published(f, "Walker2d-v5")
    anon = tmp_path / "agent.model"            # says nothing about its environment
    write_released(anon, env=None)
    with pytest.raises(PublishedFormatError) as e:
        load_published(anon, "Walker2d-v5")
    assert "observes 11" in str(e.value) and "Walker2d-v5 observes 17" in str(e.value)
    assert load_published(anon).meta["env_id"] == "Hopper-v5"  # 11 numbers: only Hopper


def test_ambiguous_file_asks_for_the_environment(tmp_path):
    f = tmp_path / "agent.model"
    write_released(f, env=None, obs_dim=17, act_dim=6)
    with pytest.raises(PublishedFormatError, match="pass env_id"):
        load_published(f)
    assert load_published(f, "HalfCheetah-v5").obs_dim == 17


@pytest.mark.parametrize("kind", ["mlp", "lstm"])
def test_released_adversary_perturbs_as_the_authors_attack(tmp_path, kind):
    from samdp.deep.attacks.optimal import OptimalAttack

    f = tmp_path / "attack-ppo-hopper.model"
    ref = write_released(f, kind=kind, adversary=True, seed=2)
    victim = load_published(f)
    adv = load_published_adversary(f, victim)
    eps = 0.075
    attack = OptimalAttack(victim, adv, eps)
    attack.reset(1, 0)
    x = victim.normalize(_hopper_obs(12, seed=7)).astype(np.float64)
    got = np.array([attack.perturb(xi[None].astype(np.float32))[0] for xi in x])
    mean = (reference_mlp(ref["adversary"], x) if kind == "mlp"
            else reference_lstm(ref["adversary"], x))
    np.testing.assert_allclose(got, x + eps * np.clip(mean, -1, 1), atol=5e-5)
    assert np.abs(got - x).max() <= eps + 1e-6


def test_adversary_file_setting_applies_a_released_adversary(tmp_path):
    from samdp.deep.workflows.attack_run import run_attack

    f = tmp_path / "attack-ppo-hopper.model"
    write_released(f, adversary=True, seed=3)
    victim = load_published(f)
    res = run_attack(victim, "optimal", eps=0.075, episodes=2, natural=False,
                     overrides={"adversary_file": str(f)})
    assert len(res.episodes) == 2 and res.seconds < 60  # applied, not trained
    assert res.settings["adversary_file"] == str(f)


def test_published_spec_loads_through_load_victim(tmp_path):
    from samdp.deep.agents.adapters import as_victim, load_victim

    f = tmp_path / "model-ppo-hopper.model"
    write_released(f)
    lines = []
    agent = load_victim(f"published:{f}", log=lines.append)
    assert agent.meta["published_file"] == str(f) and "released file" in lines[0]
    assert as_victim(f"published:{f}").obs_dim == 11


def test_published_key():
    p = Path("/x/released-agents/atla/SAPPO/model-sappo-convex-hopper.model")
    assert published_key(p) == "atla/SAPPO/model-sappo-convex-hopper"
    assert published_key(Path("/tmp/foo.model")) == "foo"


@pytest.mark.skipif(not RELEASED.is_dir(), reason=f"no released agents at {RELEASED}")
def test_every_released_file_loads():
    files = sorted(RELEASED.rglob("*.model"))
    assert files
    sizes = {"Hopper-v5": 11, "Walker2d-v5": 17, "HalfCheetah-v5": 17, "Ant-v5": 105}
    for f in files:
        agent = load_published(f)
        assert agent.obs_dim == sizes[agent.meta["env_id"]], f
        a, _ = agent.act(np.zeros(agent.obs_dim), None)
        assert np.all(np.isfinite(a)), f
        if f.name.startswith("attack-"):
            adv = load_published_adversary(f, agent)
            assert adv.act_dim == agent.obs_dim


def test_release_layout_names_method_and_adversary(tmp_path):
    from samdp.deep.agents.published import RELEASED_METHODS, authors_adversary_file, released_method
    from samdp.deep.methods import method_names

    assert released_method("atla/SAPPO/model-sappo-convex-hopper") == "sa-ppo"
    assert released_method("atla/ATLA-LSTM-SAPPO/model-atla-lstm-sappo-ant") == "atla-ppo-lstm-sa"
    assert released_method("wocar/wocar_ant") == "wocar-ppo" and released_method("x/y") is None
    known = set(method_names())
    assert set(RELEASED_METHODS.values()) <= known
    assert released_method("pa-atla/pa_atla_hopper") == "pa-atla-ppo-sa"
    assert released_method("pa-atla/pa_atla_halfcheetah", "lstm") == "pa-atla-ppo-lstm-sa"
    assert released_method("wocar/wocar_ant", "lstm") == "wocar-ppo"  # no LSTM variant
    assert released_method("x/y", "lstm") is None
    d = tmp_path / "atla" / "PPO"
    d.mkdir(parents=True)
    (d / "model-ppo-hopper.model").write_bytes(b"")
    assert authors_adversary_file(d / "model-ppo-hopper.model") is None  # none beside it
    (d / "attack-ppo-hopper.model").write_bytes(b"")
    assert authors_adversary_file(d / "model-ppo-hopper.model") == d / "attack-ppo-hopper.model"
    assert authors_adversary_file(d / "attack-ppo-hopper.model") is None


def test_load_agent_takes_the_published_spec(tmp_path):
    from samdp.deep.agents.agent import load_agent

    f = tmp_path / "model-ppo-hopper.model"
    write_released(f)
    a, b = load_agent(f"published:{f}"), load_published(f)
    obs = np.random.default_rng(1).normal(0, 1, (4, 11)).astype(np.float32)
    assert a.meta["env_id"] == "Hopper-v5"
    assert np.array_equal(a.act(obs)[0], b.act(obs)[0])
    with pytest.raises(FileNotFoundError):
        load_agent(f"published:{tmp_path / 'missing.model'}")


@pytest.mark.parametrize("legacy", [False, True], ids=["zip", "legacy"])
def test_the_saved_optimizers_tell_the_runs_learning_rates_and_updates(tmp_path, legacy):
    """A file's ``*_opt`` entries (Adam state dicts with a linear-annealing scheduler, as the
    authors save them) give the starting and final learning rate and the update count."""
    from samdp.deep.agents.published import OptimizerRecord, read_published

    def run(lr: float, updates: int, total: int) -> dict:
        w = torch.nn.Parameter(torch.zeros(3))
        opt = torch.optim.Adam([w], lr=lr)
        sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda i: 1 - i / total)
        for _ in range(updates):
            opt.zero_grad()
            w.sum().backward()
            opt.step()
            sched.step()
        return opt.state_dict()

    no_scheduler = torch.optim.Adam([torch.nn.Parameter(torch.zeros(2))], lr=0.5).state_dict()
    f = tmp_path / "model-atla-ppo-hopper.model"
    write_released(f, legacy=legacy, extra={
        "policy_opt": run(3e-4, 7, 10), "val_opt": run(1e-2, 10, 10),
        "adversary_policy_opt": no_scheduler, "other_opt": [1, 2]})
    got = read_published(f).optimizers
    assert set(got) == {"policy_opt", "val_opt", "adversary_policy_opt"}  # other_opt: no optimizer
    assert got["policy_opt"].initial_lr == pytest.approx(3e-4)
    assert got["policy_opt"].lr == pytest.approx(3e-4 * 0.3) and got["policy_opt"].updates == 7
    assert got["val_opt"].lr == pytest.approx(0.0, abs=1e-12) and got["val_opt"].updates == 10
    assert got["adversary_policy_opt"] == OptimizerRecord(initial_lr=None, lr=0.5, updates=None)

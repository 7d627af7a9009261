"""Outside policies as victims (samdp.deep.agents.outside, ObservationAttack, evaluate_robustness): an SB3
PPO model trained for a few hundred steps on Pendulum-v1, a torch module, a black-box callable,
and our own agent through the adapter (bit-identical to the native path). Tiny budgets."""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
gym = pytest.importorskip("gymnasium")

from test_attacks import all_attacks, tiny_agent  # noqa: E402  (tests/deep is on sys.path)

from samdp.deep.agents.adapters import as_victim, from_callable, from_module, from_sb3  # noqa: E402
from samdp.deep.agents.outside import AgentVictim, ObsNormalization  # noqa: E402
from samdp.deep.attacks import REGISTRY, CriticAttack, MADAttack, PAADAttack, RandomAttack, attack_names  # noqa: E402
from samdp.deep.attacks.capabilities import MissingCapability, require, supported_attacks  # noqa: E402
from samdp.deep.workflows import attack_suite as S  # noqa: E402
from samdp.deep.workflows.attack_run import run_attack  # noqa: E402
from samdp.deep.workflows.episodes import run_episodes  # noqa: E402
from samdp.deep.workflows.robustness_eval import evaluate_robustness, plan_attacks  # noqa: E402
from samdp.deep.workflows.wrappers import ObservationAttack  # noqa: E402

ENV = "Pendulum-v1"
EPS = 0.1
#: seconds-long budgets of the learned attacks
TINY = {"rs": {"iterations": 1, "steps_per_iteration": 128, "epochs": 1, "num_minibatches": 2},
        "snooping": {"episodes": 2, "epochs": 2},
        "optimal": {"steps": 64, "num_steps": 64, "num_minibatches": 2},
        "paad": {"steps": 64, "num_steps": 64, "num_minibatches": 2, "actor_steps": 2}}
TINY.update({f"{k}-memory": TINY[k] for k in ("optimal", "paad")})


def run_tiny(name, victim, eps=EPS, **kw):
    """Attack ``name`` trained on a tiny budget and evaluated on one episode."""
    return run_attack(victim, name, eps=eps, episodes=1, seed=0, overrides=TINY.get(name),
                      natural=False, **kw)


@pytest.fixture(scope="module")
def sb3_files(tmp_path_factory):
    """(model.zip, vecnormalize.pkl) of an SB3 PPO trained 256 steps on Pendulum-v1."""
    sb3 = pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    d = tmp_path_factory.mktemp("sb3")
    venv = VecNormalize(make_vec_env(ENV, n_envs=1, seed=0))
    model = sb3.PPO("MlpPolicy", venv, n_steps=128, batch_size=64, n_epochs=2, seed=0,
                    device="cpu", policy_kwargs={"net_arch": [16, 16]})
    model.learn(256)
    model.save(d / "ppo.zip")
    venv.save(str(d / "vecnormalize.pkl"))
    return d / "ppo.zip", d / "vecnormalize.pkl"


def load_sb3(sb3_files):
    """The saved model and its VecNormalize, loaded the SB3 way (a peer of the adapter)."""
    from stable_baselines3 import PPO

    with open(sb3_files[1], "rb") as f:
        vn = pickle.load(f)
    return PPO.load(sb3_files[0], device="cpu"), vn


def test_sb3_adapter_is_the_models_own_policy(sb3_files):
    zip_path, vn_path = sb3_files
    model, vn = load_sb3(sb3_files)
    v = from_sb3(zip_path, ENV, vn_path)
    obs = np.random.default_rng(0).normal(size=(7, 3)) * 3
    np.testing.assert_array_equal(v.normalize(obs), vn.normalize_obs(obs))
    a, _ = v.act(obs)
    np.testing.assert_array_equal(a, model.predict(vn.normalize_obs(obs), deterministic=True)[0])
    x = torch.from_numpy(v.normalize(obs))
    with torch.no_grad():
        np.testing.assert_array_equal(v.value(x)[0].numpy(), model.policy.predict_values(x)[:, 0])
    np.testing.assert_array_equal(v.policy_std().numpy(), torch.exp(model.policy.log_std).detach())
    assert v.capabilities.action_gradients and v.capabilities.value_function
    assert v.capabilities.stochastic and not v.capabilities.recurrent
    assert v.eps_units == "normalised" and supported_attacks(v) == list(attack_names())
    # the attacks' numpy fast path sees the same MLP (mean action and value)
    from samdp.deep.attacks.victims import AgentTarget

    t = AgentTarget(v)
    assert t.np_mean is not None and t.np_value is not None
    with torch.no_grad():
        np.testing.assert_allclose(t.np_mean.forward(x.numpy())[0], v.policy_mean(x)[0],
                                   rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(t.np_value.forward(x.numpy())[0][:, 0], v.value(x)[0],
                                   rtol=1e-5, atol=1e-6)
    # denormalize inverts normalize up to float rounding (inside the clip)
    s = v.normalize(obs)
    np.testing.assert_allclose(v.normalize(v.denormalize(s)), s, atol=1e-5)
    raw = from_sb3(zip_path, ENV)  # without statistics: raw units, the policy on raw obs
    assert raw.eps_units == "raw"
    np.testing.assert_array_equal(raw.act(obs)[0], model.predict(obs, deterministic=True)[0])
    with pytest.raises(ValueError, match="eps explicitly"):
        evaluate_robustness(raw, ENV, attacks="random", episodes=1)


def test_every_attack_and_evaluate_robustness_on_sb3(sb3_files, tmp_path):
    zip_path, vn_path = sb3_files
    victim = from_sb3(zip_path, ENV, vn_path)
    for name in attack_names():  # learned ones train against the SB3 policy
        res = run_tiny(name, victim, out_dir=tmp_path / name)
        assert res.attack == name and len(res.episodes) == 1 and np.isfinite(res.mean)
    assert (tmp_path / "optimal" / "adversary.pt").exists()
    assert (tmp_path / "paad" / "director.pt").exists()
    r = evaluate_robustness(f"sb3:{zip_path},{vn_path}", ENV, attacks="random,critic,mad",
                            episodes=2, eps=EPS, log=None)
    assert set(r.attacks) == {"random", "critic", "mad"} and r.skipped == {}
    means = {k: v.mean for k, v in r.attacks.items()}
    assert r.worst == min(means, key=means.get)
    for v in r.attacks.values():
        assert v.eps == EPS and len(v.episodes) == 2 and v.env_id == ENV
        assert v.natural_mean == pytest.approx(r.natural.mean)
    assert r.victim["eps_units"] == "normalised"
    assert "VecNormalize" in r.victim["normalization"]
    json.dumps(r.to_json())  # the same JSON-able structure as evaluate --out


def test_evaluate_cli_on_sb3_and_module(sb3_files, tmp_path, capsys):
    from samdp.deep import evaluate

    zip_path, vn_path = sb3_files
    out = tmp_path / "sb3.json"
    rc = evaluate.main(["--agent", f"sb3:{zip_path},{vn_path}", "--env", ENV, "--attacks",
                        "random,mad", "--episodes", "2", "--eps", str(EPS), "--out", str(out)])
    assert rc == 0
    d = json.loads(out.read_text())
    assert set(d["attacks"]) == {"random", "mad"} and d["victim"]["eps_units"] == "normalised"
    assert "normalised observation units" in capsys.readouterr().err
    # the same numbers as the library call
    r = evaluate_robustness(f"sb3:{zip_path},{vn_path}", ENV, "random,mad", 2, EPS, log=None)
    assert r.to_json()["attacks"]["mad"]["episodes"] == d["attacks"]["mad"]["episodes"]
    assert r.to_json().keys() == d.keys()

    torch.manual_seed(0)
    net = torch.nn.Sequential(torch.nn.Linear(3, 16), torch.nn.Tanh(), torch.nn.Linear(16, 1))
    torch.save(net, tmp_path / "pi.pt")
    out = tmp_path / "module.json"
    module = ["--agent", f"module:{tmp_path / 'pi.pt'}", "--env", ENV, "--episodes", "1",
              "--eps", str(EPS)]
    assert evaluate.main(module + ["--attacks", "random,mad", "--out", str(out)]) == 0
    d = json.loads(out.read_text())
    assert set(d["attacks"]) == {"random", "mad"} and d["victim"]["eps_units"] == "raw"
    assert not d["victim"]["capabilities"]["value_function"]
    assert "RAW observation units" in capsys.readouterr().err
    # the critic attack refuses a policy without a value
    assert evaluate.main(module + ["--attacks", "random,critic"]) == 2
    assert "'critic' needs a differentiable value function" in capsys.readouterr().err
    # an outside policy needs --env
    assert evaluate.main(["--agent", f"module:{tmp_path / 'pi.pt'}", "--attacks", "random"]) == 2


def test_wrapper_observations_stay_in_the_ball(sb3_files):
    model, vn = load_sb3(sb3_files)
    victim = from_sb3(model, ENV, vn)
    env = ObservationAttack(gym.make(ENV), "mad", victim, eps=EPS, seed=3)
    obs, _ = env.reset(seed=0)
    devs = []
    for _ in range(50):
        a, _ = model.predict(vn.normalize_obs(obs), deterministic=True)  # the user's own loop
        obs, _, term, trunc, info = env.step(a)
        clean = info["clean_obs"]
        devs.append(np.abs(vn.normalize_obs(obs) - vn.normalize_obs(clean)).max())
        if term or trunc:
            break
    assert max(devs) <= EPS + 1e-5  # in the normalised units the policy sees
    assert max(devs) > 0.5 * EPS  # and the attack does move the observation


def test_wrapper_runs_the_suites_episodes(sb3_files):
    """A raw-units victim under the wrapper in a plain loop gives exactly the suite's returns."""
    from stable_baselines3 import PPO

    zip_path, _ = sb3_files
    model = PPO.load(zip_path, device="cpu")
    victim = from_sb3(model, ENV)
    suite = run_episodes(victim, RandomAttack(EPS, seed=0, obs_dim=3), episodes=2, seed=10,
                           batch=1)
    env = ObservationAttack(gym.make(ENV), RandomAttack(EPS, seed=0, obs_dim=3), victim)
    returns = []
    for k in range(2):
        obs, _ = env.reset(seed=10 + k)
        ret, done = 0.0, False
        while not done:
            obs, r, term, trunc, info = env.step(model.predict(obs, deterministic=True)[0])
            assert np.abs(obs - info["clean_obs"]).max() <= EPS + 1e-6
            ret += r
            done = term or trunc
        returns.append(ret)
    np.testing.assert_array_equal(returns, suite.returns)


def test_black_box_callable_refused_by_gradient_attacks(sb3_files):
    from stable_baselines3 import PPO

    model = PPO.load(sb3_files[0], device="cpu")
    cb = from_callable(lambda o: model.predict(o, deterministic=True)[0], ENV)
    assert supported_attacks(cb) == ["random", "snooping", "optimal", "optimal-memory"]
    with pytest.raises(MissingCapability, match="'mad' needs gradients of the action"):
        MADAttack(cb, EPS)
    with pytest.raises(ValueError, match="'paad' needs gradients.*callable"):
        PAADAttack(cb, tiny_agent("mlp", obs_dim=3, act_dim=1), EPS)
    with pytest.raises(ValueError, match="'critic' needs a differentiable value function"):
        CriticAttack(cb, EPS)
    with pytest.raises(ValueError, match="'rs' needs gradients"):
        require(cb, "rs")
    with pytest.raises(ValueError, match="'mad' needs"):  # before anything runs
        evaluate_robustness(cb, ENV, attacks="random,mad", episodes=1, eps=EPS, log=None)
    names, skipped = plan_attacks(cb, "all")
    assert names == ["random", "snooping", "optimal"]  # optimal-memory equals optimal here
    assert set(skipped) == {"critic", "mad", "rs", "paad", "paad-memory", "optimal-memory"}
    assert "equals 'optimal' on a victim without memory" in skipped["optimal-memory"]
    assert plan_attacks(cb, "optimal-memory")[0] == ["optimal-memory"]  # by name it still runs
    net = torch.nn.Linear(3, 1)  # a module: gradients, but no value function and no std
    mod = as_victim(net, ENV)
    with pytest.raises(ValueError, match="'critic' needs a differentiable value function"):
        CriticAttack(mod, EPS)
    with pytest.raises(ValueError, match="'rs' needs a stochastic Gaussian"):
        require(mod, "rs")
    MADAttack(mod, EPS)  # fine
    assert {n for n in REGISTRY if "value_function" in REGISTRY[n].needs} == {"critic"}
    # the black-box attacks do run on it (the imitator and the adversary learn from the callable)
    for name in ("random", "snooping", "optimal"):
        assert np.isfinite(run_tiny(name, cb).mean)


def test_all_keeps_memory_attacks_only_for_victims_with_memory():
    mlp, lstm = tiny_agent("mlp", obs_dim=3, act_dim=1), tiny_agent("lstm", obs_dim=3, act_dim=1)
    names_mlp, skipped_mlp = plan_attacks(mlp, "all")
    names_lstm, skipped_lstm = plan_attacks(lstm, "all")
    memory = {n for n in REGISTRY if REGISTRY[n].memoryless_equivalent}
    assert memory == {"optimal-memory", "paad-memory"}
    assert not memory & set(names_mlp) and memory <= set(skipped_mlp)
    assert memory <= set(names_lstm) and skipped_lstm == {}
    assert set(names_mlp) == set(names_lstm) - memory


def test_module_with_distribution_value_and_normalization():
    torch.manual_seed(1)

    class Gauss(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.mu = torch.nn.Linear(3, 1)

        def forward(self, x):
            return torch.distributions.Normal(self.mu(x), torch.ones(x.shape[0], 1))

    pi, vf = Gauss(), torch.nn.Linear(3, 1)
    norm = ObsNormalization(np.array([0.1, -0.2, 0.3]), np.array([1.0, 4.0, 9.0]))
    v = from_module(pi, ENV, value=vf, std=[0.5], normalization=norm)
    assert supported_attacks(v) == list(attack_names()) and v.eps_units == "normalised"
    obs = np.array([[1.0, 2.0, 3.0]])
    x = (obs - norm.mean) / np.sqrt(norm.var + 1e-8)
    np.testing.assert_allclose(v.normalize(obs), x, rtol=1e-6)
    with torch.no_grad():
        mu = pi.mu(torch.tensor(x, dtype=torch.float32)).numpy()
    np.testing.assert_allclose(v.act(obs)[0], np.clip(mu, -2, 2), rtol=1e-6)
    c = CriticAttack(v, EPS)
    s = v.normalize(obs)
    assert np.abs(c.perturb(s) - s).max() <= EPS + 1e-7


@pytest.mark.parametrize("kind", ["mlp", "lstm"])
def test_our_agent_through_the_adapter_is_bit_identical(kind):
    agent = tiny_agent(kind, seed=5)
    wrapped = as_victim(agent)
    assert isinstance(wrapped, AgentVictim) and wrapped.capabilities.recurrent == (kind == "lstm")
    native = all_attacks(agent, 0.075, seed=2)
    adapted = all_attacks(wrapped, 0.075, seed=2)
    for name in native:
        a = run_episodes(agent, native[name], episodes=2, seed=7, max_steps=30)
        b = run_episodes(wrapped, adapted[name], episodes=2, seed=7, max_steps=30)
        np.testing.assert_array_equal(a.returns, b.returns, err_msg=name)
    # the wrapper's raw observations re-normalise to the attacked ones (agent's own normaliser)
    env = ObservationAttack(gym.make("Hopper-v5"), adapted["mad"], wrapped)
    obs, _ = env.reset(seed=0)
    clean = env.unwrapped._get_obs()
    assert np.abs(agent.normalize(obs) - agent.normalize(clean)).max() <= 0.075 + 1e-5


def test_our_agent_with_learned_attacks_is_bit_identical():
    agent = tiny_agent("mlp", seed=6)
    for name in ("rs", "snooping", "optimal", "paad"):  # trained against each, then evaluated
        a, b = run_tiny(name, agent, 0.075), run_tiny(name, as_victim(agent), 0.075)
        assert a.episodes == b.episodes, name
    native = S.run_attack_suite(agent, "random,critic,mad", episodes=2, seed=3).to_json()
    adapted = evaluate_robustness(agent, attacks="random,critic,mad", episodes=2, seed=3, log=None)
    assert list(adapted.natural.episodes) == native["natural"]["episodes"]
    for name in ("random", "critic", "mad"):
        assert list(adapted.attacks[name].episodes) == native["attacks"][name]["episodes"], name
    assert adapted.worst == native["worst"] and adapted.skipped == {}


@pytest.mark.parametrize("algo", ["SAC", "TD3", "A2C"])
def test_sb3_other_algorithms(algo, tmp_path):
    sb3 = pytest.importorskip("stable_baselines3")
    cls = getattr(sb3, algo)
    kw = {"learning_starts": 20, "batch_size": 16} if algo != "A2C" else {"n_steps": 16}
    model = cls("MlpPolicy", ENV, seed=0, device="cpu", policy_kwargs={"net_arch": [16, 16]},
                **kw)
    model.learn(40)
    model.save(tmp_path / "m.zip")
    v = from_sb3(tmp_path / "m.zip", ENV)  # the algorithm is read from the archive
    assert algo in v.meta["source"]
    obs = np.random.default_rng(1).normal(size=(6, 3))
    np.testing.assert_allclose(v.act(obs)[0], model.predict(obs, deterministic=True)[0],
                               rtol=1e-6, atol=1e-6)
    assert v.capabilities.value_function and v.capabilities.stochastic == (algo == "A2C")
    x = torch.from_numpy(v.normalize(obs))
    assert v.value(x)[0].shape == (6,)
    for att in (CriticAttack(v, EPS), MADAttack(v, EPS)):
        att.reset(6)
        assert np.abs(att.perturb(v.normalize(obs)) - v.normalize(obs)).max() <= EPS + 1e-6
    if algo != "A2C":  # the critics at the deterministic action: V(s) = min_i Q_i(s, mu(s))
        with torch.no_grad():
            mu = model.actor(x, deterministic=True) if algo == "SAC" else model.actor(x)
            q = model.critic(x, mu)
            np.testing.assert_allclose(v.value(x)[0], torch.min(*q)[:, 0], rtol=1e-5, atol=1e-6)
        with pytest.raises(MissingCapability, match="'rs' needs a stochastic"):
            require(v, "rs")


def test_readme_example_runs_as_printed(tmp_path, monkeypatch):
    """The README's "Evaluate your own agent" example, executed verbatim."""
    pytest.importorskip("stable_baselines3")
    text = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    section = text.split("## Evaluate your own agent", 1)[1]
    code = section.split("```python\n", 1)[1].split("```", 1)[0]
    assert "evaluate_robustness" in code and "ObservationAttack" in code
    monkeypatch.chdir(tmp_path)
    ns: dict = {}
    exec(compile(code, "README.md", "exec"), ns)  # noqa: S102 - the example is the test
    res = ns["res"]
    assert set(res.attacks) == {"random", "critic", "mad"}
    assert res.worst in res.attacks and np.isfinite(ns["reward"])

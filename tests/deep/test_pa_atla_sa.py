"""PA-ATLA-PPO + SA Reg (``pa-atla-ppo-sa``, ``pa-atla-ppo-lstm-sa``): the authors' PA-ATLA-PPO
configurations train the agent with the SA-PPO step. The registry and presets, the regulariser
in a tiny seeded run (MLP and LSTM agents, Pendulum-v1), and the presets against the learning
rates the released files record."""

import os
from pathlib import Path

import pytest
import torch
from test_pa_atla import pa_config
from test_pa_atla_lstm import lstm_config
from trainer_rounds import run_rounds

from samdp.deep import resolve_config
from samdp.deep.methods import get_method, with_network
from samdp.deep.methods.pa_atla_ppo import PAATLATrainer

RELEASED = Path(os.environ.get("SAMDP_SHARED", Path(__file__).resolve().parents[3] / "shared")
                ) / "released-agents"
SA = dict(kappa=0.3, sa_method="sgld", sa_sgld_steps=2)


def test_registry_and_presets():
    for name, network in (("pa-atla-ppo-sa", "mlp"), ("pa-atla-ppo-lstm-sa", "lstm")):
        spec = get_method(name)
        assert spec.load_trainer() is PAATLATrainer
        assert spec.overrides == {"network": network, **SA}
        assert "SA Reg" in spec.label
        for env in ("Hopper-v5", "Walker2d-v5", "HalfCheetah-v5", "Ant-v5"):
            c, plain = resolve_config(env, name), resolve_config(env, with_network(
                "pa-atla-ppo", network))
            assert c.network == network and c.kappa > 0, (name, env)
            assert c.sa_method == ("convex" if (env, network) == ("Walker2d-v5", "mlp")
                                   else "sgld")
            assert (c.attack_eps, c.actor_steps, c.actor_objective) == (
                plain.attack_eps, plain.actor_steps, plain.actor_objective)
            assert c.total_steps == (10_000_000 if env == "Ant-v5" else 5_000_000)


def test_with_network_finds_the_same_method_for_the_other_network():
    pairs = (("pa-atla-ppo-sa", "pa-atla-ppo-lstm-sa"), ("pa-atla-ppo", "pa-atla-ppo-lstm"),
             ("atla-ppo", "atla-ppo-lstm"), ("ppo", "ppo-lstm"))
    for mlp, lstm in pairs:
        assert with_network(mlp, "lstm") == lstm and with_network(lstm, "mlp") == mlp
        assert with_network(mlp, "mlp") == mlp and with_network(lstm, "lstm") == lstm
    assert with_network("wocar-ppo", "lstm") == "wocar-ppo"  # no LSTM variant registered
    assert with_network("atla-ppo-lstm-sa", "mlp") == "atla-ppo-lstm-sa"
    with pytest.raises(ValueError, match="method"):
        with_network("no-such-method", "mlp")


@pytest.mark.parametrize("make", [pa_config, lstm_config], ids=["mlp", "lstm"])
def test_the_regulariser_moves_the_agent_and_a_seeded_run_repeats(make):
    """Two rounds with the regulariser on: bit-identical when repeated; a logged positive
    regulariser once its radius has ramped up; an agent (not a director in its first round)
    other than the same run's without it."""
    two_rounds = {"total_steps": 2 * 64 * make().num_envs}
    cfg = make(**SA, sa_ramp_fraction=0.5, **two_rounds)
    (a, ret_a, _), (b, ret_b, _) = run_rounds(cfg, 2), run_rounds(cfg, 2)
    for x, y in zip(a, b, strict=True):
        assert torch.equal(x, y)
    assert ret_a == ret_b
    tr = PAATLATrainer(cfg)
    last = [tr.iterate() for _ in range(2)][-1]
    tr.close()
    assert last["sa_eps"] == pytest.approx(cfg.attack_eps) and last["sa_reg"] > 0
    plain, _, _ = run_rounds(make(**two_rounds), 2)
    assert not torch.equal(a[0], plain[0])


@pytest.mark.skipif(not RELEASED.is_dir(), reason=f"no released agents at {RELEASED}")
def test_presets_start_from_the_rates_the_released_files_record():
    """Each released PA-ATLA-PPO file's saved optimizers against the preset of its network's
    variant: the agent's and (where the file keeps them) the director's starting rates."""
    from samdp.deep.agents.published import published_key, read_published, released_method

    files = sorted((RELEASED / "pa-atla").glob("*.model"))
    assert len(files) == 4
    for f in files:
        pf = read_published(f)
        method = with_network(released_method(published_key(f)), pf.layout)
        c = resolve_config(f"{pf.family}-v5", method)
        for opt, key in (("policy_opt", "policy_lr"), ("val_opt", "value_lr"),
                         ("adversary_policy_opt", "adv_policy_lr"),
                         ("adversary_val_opt", "adv_value_lr")):
            rec = pf.optimizers.get(opt)
            if rec is not None:
                assert rec.initial_lr == pytest.approx(getattr(c, key)), (f.name, key)

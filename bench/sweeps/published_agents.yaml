# The authors' released agents (ATLA, PA-ATLA, WocaR; ../shared/released-agents/, see its
# README) under the attack protocol of our -v5 benchmark (base/suite_v5.yaml: the same suite,
# budgets, adversary-seed rule and 50 episodes), each on the -v5 environment of its family, as it
# is (frozen observation statistics, deterministic actions). First the settings the authors'
# README reports (PPO, SA-PPO, ATLA-PPO (LSTM) + SA of all four environments), PA-ATLA-PPO and
# WocaR-PPO; the other three ATLA settings are in published_agents_more.yaml. Every agent is
# its own setup, attacked by the learned attacks too (learned_on: all).
#   nohup python bench/published_agents.py &      (this sweep, the authors' own adversaries, tables)
extends: base/suite_v5.yaml
name: published_agents
train:
  eval_episodes: 50
  agents:
    - published:../../../shared/released-agents/atla/PPO/model-ppo-hopper.model
    - published:../../../shared/released-agents/atla/SAPPO/model-sappo-convex-hopper.model
    - published:../../../shared/released-agents/atla/ATLA-LSTM-SAPPO/model-atla-lstm-sappo-hopper.model
    - published:../../../shared/released-agents/atla/PPO/model-ppo-walker.model
    - published:../../../shared/released-agents/atla/SAPPO/model-sappo-convex-walker.model
    - published:../../../shared/released-agents/atla/ATLA-LSTM-SAPPO/model-atla-lstm-sappo-walker.model
    - published:../../../shared/released-agents/atla/PPO/model-ppo-halfcheetah.model
    - published:../../../shared/released-agents/atla/SAPPO/model-sappo-convex-halfcheetah.model
    - published:../../../shared/released-agents/atla/ATLA-LSTM-SAPPO/model-atla-lstm-sappo-halfcheetah.model
    - published:../../../shared/released-agents/atla/PPO/model-ppo-ant.model
    - published:../../../shared/released-agents/atla/SAPPO/model-sappo-convex-ant.model
    - published:../../../shared/released-agents/atla/ATLA-LSTM-SAPPO/model-atla-lstm-sappo-ant.model
    - published:../../../shared/released-agents/pa-atla/pa_atla_hopper.model
    - published:../../../shared/released-agents/pa-atla/pa_atla_walker.model
    - published:../../../shared/released-agents/pa-atla/pa_atla_halfcheetah.model
    - published:../../../shared/released-agents/pa-atla/pa_atla_ant.model
    - published:../../../shared/released-agents/wocar/wocar_hopper.model
    - published:../../../shared/released-agents/wocar/wocar_walker.model
    - published:../../../shared/released-agents/wocar/wocar_halfcheetah.model
    - published:../../../shared/released-agents/wocar/wocar_ant.model
selection:
  learned_on: all

# The authors' released agents (ATLA, PA-ATLA, WocaR; ../shared/released-agents/, see its
# README) under the attack protocol of our -v5 benchmark (base/suite_v5.yaml: the same suite,
# budgets, adversary-seed rule and 50 episodes), each on the -v5 environment of its family, as it
# is (frozen observation statistics, deterministic actions). This file: the three ATLA settings
# after those of published_agents.yaml (PPO (LSTM), ATLA-PPO, ATLA-PPO (LSTM)), and the released
# Walker2d agents also on Walker2d-v5 with gym -v2's model file (v2model/Walker2d-v5: foot
# friction 0.9 and 1.9 where -v5 has 1.9 and 1.9), a separate column. Every agent is
# its own setup, attacked by the learned attacks too (learned_on: all).
#   nohup python bench/published_agents.py --more &
extends: base/suite_v5.yaml
name: published_agents_more
train:
  eval_episodes: 50
  agents:
    - published:../../../shared/released-agents/atla/LSTM-PPO/model-lstm-ppo-hopper.model
    - published:../../../shared/released-agents/atla/ATLA-PPO/model-atla-ppo-hopper.model
    - published:../../../shared/released-agents/atla/ATLA-LSTM-PPO/model-lstm-atla-ppo-hopper.model
    - published:../../../shared/released-agents/atla/LSTM-PPO/model-lstm-ppo-walker.model
    - published:../../../shared/released-agents/atla/ATLA-PPO/model-atla-ppo-walker.model
    - published:../../../shared/released-agents/atla/ATLA-LSTM-PPO/model-lstm-atla-ppo-walker.model
    - published:../../../shared/released-agents/atla/LSTM-PPO/model-lstm-ppo-halfcheetah.model
    - published:../../../shared/released-agents/atla/ATLA-PPO/model-atla-ppo-halfcheetah.model
    - published:../../../shared/released-agents/atla/ATLA-LSTM-PPO/model-lstm-atla-ppo-halfcheetah.model
    - published:../../../shared/released-agents/atla/LSTM-PPO/model-lstm-ppo-ant.model
    - published:../../../shared/released-agents/atla/ATLA-PPO/model-atla-ppo-ant.model
    - published:../../../shared/released-agents/atla/ATLA-LSTM-PPO/model-lstm-atla-ppo-ant.model
    - {agent: published:../../../shared/released-agents/atla/PPO/model-ppo-walker.model, env: v2model/Walker2d-v5}
    - {agent: published:../../../shared/released-agents/atla/SAPPO/model-sappo-convex-walker.model, env: v2model/Walker2d-v5}
    - {agent: published:../../../shared/released-agents/atla/ATLA-LSTM-SAPPO/model-atla-lstm-sappo-walker.model, env: v2model/Walker2d-v5}
    - {agent: published:../../../shared/released-agents/pa-atla/pa_atla_walker.model, env: v2model/Walker2d-v5}
    - {agent: published:../../../shared/released-agents/wocar/wocar_walker.model, env: v2model/Walker2d-v5}
selection:
  learned_on: all

# HalfCheetah-v5 PA-ATLA-PPO (LSTM) + SA Reg (pa-atla-ppo-lstm-sa): ATLA with an LSTM agent
# against an LSTM PA-AD director and its actor, the agent trained with the SA-PPO step (an SGLD
# regulariser): the authors' configuration of their released PA-ATLA-PPO HalfCheetah agent
# (samdp/deep/configs/halfcheetah_pa-atla-ppo-lstm-sa.json, rates confirmed by its saved
# optimizers), 3 training seeds under the protocol of bench/sweeps/halfcheetah_v5.yaml (its base):
# the suite on every agent, then the median agent under the learned attacks (the memory-aware
# ones included). Steps: 2M agent steps, the budget of every other -v5 method, so that its row
# compares with theirs; the authors trained 5M.
# Cost (bench/ppo_vs_sb3.py, --only ppo-lstm,atla-ppo-lstm,pa-atla-ppo-lstm): about 5x PPO
# (LSTM)'s CPU time per agent step before the regulariser, so 1.5-2 h of one core per 2M-step
# agent; a training trial resumes from its checkpoint across runs of the sweep.
#   nohup python -m samdp.deep.sweep bench/sweeps/halfcheetah_v5_pa_atla_lstm_sa.yaml \
#       --workers 1 --out bench/campaign/live/halfcheetah_v5_pa_atla_lstm_sa --resume &
extends: halfcheetah_v5.yaml
name: halfcheetah_v5_pa_atla_lstm_sa
train:
  methods: [pa-atla-ppo-lstm-sa]
  seeds: [0, 1, 2]
  steps: 2000000

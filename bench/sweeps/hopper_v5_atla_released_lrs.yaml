# Hopper-v5 ATLA-PPO (LSTM) + SA Reg with the value learning rate the authors' released agent was
# trained with: 0.01 (the saved optimizer of atla/ATLA-LSTM-SAPPO/model-atla-lstm-sappo-hopper,
# read by bench/released_training_settings.py), where the preset keeps the paper table's 3e-4;
# everything else the preset's (the released run's policy and adversary rates are the preset's
# too). 3 training seeds at the -v5 protocol's 2M agent steps under the cheap suite, then the
# learned attacks on the median agent: the protocol of the preset's three agents in
# hopper_v5.yaml, so the two median agents compare the value rate alone. About 50 min of one
# core per agent, 10 min of suite each, then 1-2 h of learned attacks on the median one.
#   nohup python -m samdp.deep.sweep bench/sweeps/hopper_v5_atla_released_lrs.yaml --workers 1 \
#       --out bench/campaign/live/hopper_v5_atla_released_lrs --resume &
extends: hopper_v5.yaml
name: hopper_v5_atla_released_lrs
train:
  methods: [atla-ppo-lstm-sa]
  seeds: [0, 1, 2]
  per_method: {atla-ppo-lstm-sa: {value_lr: 0.01}}

# Hopper-v5 ATLA-PPO (LSTM) + SA Reg at the paper's budget, 5M agent steps (2441 PPO iterations
# in the authors' released agent, as its saved optimizers count), the preset otherwise: 3
# training seeds under the protocol of hopper_v5.yaml (the cheap suite on every agent, the
# learned attacks on the median one), against the same method's 2M-step agents there. The
# co-trained adversary of the released agents ends with most of its mean beyond hardtanh's knee
# (bench/atla_adversary_means.py: 72% of entries on Hopper, ours 56% at 2M): whether the
# longer alternation is what gives the released agent its robustness is what this measures.
# About 2-2.5 h of one core per agent; a training trial resumes from its checkpoint.
#   nohup python -m samdp.deep.sweep bench/sweeps/hopper_v5_atla_5m.yaml --workers 1 \
#       --out bench/campaign/live/hopper_v5_atla_5m --resume &
extends: hopper_v5.yaml
name: hopper_v5_atla_5m
train:
  methods: [atla-ppo-lstm-sa]
  seeds: [0, 1, 2]
  steps: 5000000

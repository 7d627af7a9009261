# Hopper-v5 PA-ATLA-PPO (ATLA whose adversary is a PA-AD director and actor, MLP agent), 3
# training seeds, under the protocol of bench/sweeps/hopper_v5.yaml (its base): the suite on every
# agent, then the median agent under the learned attacks (best of 2 to 4 adversary seeds).
# Steps: 2M agent steps, the budget of every other -v5 method (ATLA-PPO (LSTM) + SA Reg included),
# so that its row compares with theirs at one budget; the preset's 5M (the authors' PA-ATLA
# budget, -v2 environments) is not what the other rows had. Cost, measured with
# `bench/ppo_vs_sb3.py --steps 20480 --interleave --only ppo,atla-ppo,pa-atla-ppo` (bench/RESULTS.md,
# "PA-ATLA-PPO against PPO's CPU time per agent step"): 4.2-4.3x PPO's CPU time per agent step
# (ATLA-PPO 2.2-2.3x), director and actor included; at the 15.5 min of a 2M-step PPO training on
# the sweep boxes that is about 67 min per 2M-step agent (5M: about 2.8 h, 8.3 h for the three
# seeds; a training trial resumes from its checkpoint, so that would also fit across runs of the
# sweep, with steps: 5000000 here, but its row would not compare with the others).
#   nohup python -m samdp.deep.sweep bench/sweeps/hopper_v5_pa_atla.yaml --workers 1 &
extends: hopper_v5.yaml
name: hopper_v5_pa_atla
train:
  methods: [pa-atla-ppo]
  seeds: [0, 1, 2]
  steps: 2000000

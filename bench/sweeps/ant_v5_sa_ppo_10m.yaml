# Ant-v5 SA-PPO at the paper's Ant budget, 10M agent steps (4882 PPO iterations in the authors'
# released Ant agents, as their saved optimizers count), the preset otherwise (its learning
# rates, 5e-5 / 1e-5, are the authors' and were set for that budget): 3 training seeds under the
# protocol of bench/sweeps/ant_v5.yaml (its base: the suite on every agent, the learned attacks
# on the median one), against the same method's 3M-step agent there. Our Ant-v5 agents reach
# 40-70% of the released agents' natural returns at 3M; SA-PPO is the cheapest robust method
# (about 2x PPO's CPU time per step), so this measures what the budget alone gives on Ant.
# About 6 h of one core per agent (113 min for 3M steps in ant_v5-singles); a training trial
# resumes from its checkpoint across runs of the sweep.
#   nohup python -m samdp.deep.sweep bench/sweeps/ant_v5_sa_ppo_10m.yaml --workers 1 \
#       --out bench/campaign/live/ant_v5_sa_ppo_10m --resume &
extends: ant_v5.yaml
name: ant_v5_sa_ppo_10m
train:
  methods: [sa-ppo]
  seeds: [0, 1, 2]
  steps: 10000000

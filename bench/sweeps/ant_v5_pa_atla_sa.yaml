# Ant-v5 PA-ATLA-PPO + SA Reg (pa-atla-ppo-sa): the authors' PA-ATLA-PPO configuration
# (samdp/deep/configs/ant_pa-atla-ppo-sa.json: the SA-PPO step with an SGLD regulariser, and
# the agent's rates 3e-4 / 3e-4, 6x and 30x those of the other Ant presets), the released
# PA-ATLA-PPO Ant agent's method, 3 training seeds under the protocol of bench/sweeps/ant_v5.yaml
# (its base): the suite on every agent, then the median agent under the learned attacks. Steps:
# 3M agent steps, the budget of every other Ant-v5 method, so that its row of the head-to-head
# tables compares with theirs (the authors trained 10M).
# Cost: PA-ATLA-PPO is 4.2-4.3x PPO's CPU time per agent step (bench/RESULTS.md, "PA-ATLA-PPO
# against PPO's CPU time per agent step"), the SA regulariser on top; a training trial resumes
# from its checkpoint across runs of the sweep.
#   nohup python -m samdp.deep.sweep bench/sweeps/ant_v5_pa_atla_sa.yaml --workers 1 \
#       --out bench/campaign/live/ant_v5_pa_atla_sa --resume &
extends: ant_v5.yaml
name: ant_v5_pa_atla_sa
train:
  methods: [pa-atla-ppo-sa]
  seeds: [0, 1, 2]
  steps: 3000000

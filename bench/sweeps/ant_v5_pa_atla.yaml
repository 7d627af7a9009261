# Ant-v5 PA-ATLA-PPO (ATLA whose adversary is a PA-AD director and actor, MLP agent, the setting
# of the authors' released PA-ATLA-PPO Ant agent), 3 training seeds under the protocol of
# bench/sweeps/ant_v5.yaml (its base): the suite on every agent, then the median agent under the
# learned attacks. Steps: 3M agent steps, the budget of every other Ant-v5 method, so that its
# row of the head-to-head tables compares with theirs (the authors trained 10M).
# Cost: 4.2-4.3x PPO's CPU time per agent step (bench/RESULTS.md, "PA-ATLA-PPO against PPO's CPU
# time per agent step"), about 2 h of one core per agent; a training trial resumes from its
# checkpoint across runs of the sweep.
#   nohup python -m samdp.deep.sweep bench/sweeps/ant_v5_pa_atla.yaml --workers 1 \
#       --out bench/campaign/live/ant_v5_pa_atla --resume &
extends: ant_v5.yaml
name: ant_v5_pa_atla
train:
  methods: [pa-atla-ppo]
  seeds: [0, 1, 2]
  steps: 3000000

# Hopper-v5 SA-PPO, 5 training seeds (2M steps), every agent under the full suite of
# bench/sweeps/mujoco_v5.yaml with the learned attacks (learned_on: all), so that the agents can
# be ranked by worst case as the authors ranked 21 and the seed spread measured against the gap
# to the released SA-PPO agent. Seed 0 is the agent of bench/sweeps/hopper_v5.yaml (same trial
# ids: copying that sweep's trials into this one's folder reuses them).
#   nohup python -m samdp.deep.sweep bench/sweeps/hopper_v5_seeds.yaml --workers 1 &
extends: hopper_v5.yaml
name: hopper_v5_seeds
train:
  methods: [sa-ppo]
  seeds: [0, 1, 2, 3, 4]
selection:
  by: [random, critic, mad, rs]
  learned_on: all

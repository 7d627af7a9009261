# HalfCheetah-v5 ATLA-PPO (LSTM) + SA Reg, 5 training seeds (2M agent steps), every agent under
# the full suite of bench/sweeps/mujoco_v5.yaml with the learned attacks (learned_on: all), so
# that the agents can be ranked by worst case as the authors ranked 21 and the seed spread
# measured against the gap to the released agent. Seeds 0-2 are the agents of
# bench/sweeps/halfcheetah_v5.yaml (same trial ids: copying that sweep's trials reuses them).
#   nohup python -m samdp.deep.sweep bench/sweeps/halfcheetah_v5_seeds.yaml --workers 1 &
extends: halfcheetah_v5.yaml
name: halfcheetah_v5_seeds
train:
  methods: [atla-ppo-lstm-sa]
  seeds: [0, 1, 2, 3, 4]
selection:
  by: [random, critic, mad, rs]
  learned_on: all

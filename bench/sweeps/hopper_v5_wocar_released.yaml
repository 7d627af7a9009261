# WocaR-PPO on Hopper-v5 with the worst-attack critic's action box as the authors' released code
# computes it (IBP bounds of the policy at observation radius 0.01, hard-coded there) instead of
# the package's preset (CROWN bounds at the attack's eps, 0.075): the same 3 seeds, suite and
# learned attacks as bench/sweeps/hopper_v5.yaml (its base). The setting is a training-grid point,
# so the tables show it as its own row.
#   python -m samdp.deep.sweep bench/sweeps/hopper_v5_wocar_released.yaml --workers 1
extends: hopper_v5.yaml
name: hopper_v5_wocar_released
train:
  methods: [wocar-ppo]
  seeds: [0, 1, 2]
  grid: {wocar_bound: [ibp], wocar_eps: [0.01]}

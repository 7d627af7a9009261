# Infrastructure check without MuJoCo or torch: deterministic stand-in trials (kind: toy, the test
# kind of tests/deep/sweep_toy.py; run by tests/deep/test_tables.py and bench/sweeps/overhead.py).
name: toy
kind: toy
train:
  envs: [Hopper-v5, Walker2d-v5]
  methods: [ppo, sa-ppo, atla-ppo-lstm, atla-ppo-lstm-sa]
  seeds: {count: 5}
  steps: 1000
  eval_episodes: 10
attacks:
  episodes: 10
  eps: {Hopper-v5: 0.075, Walker2d-v5: 0.05}
  suite:
    - random
    - critic
    - mad
    - snooping
    - {name: rs, grid: {sarsa_eps: [0.02, 0.1], reg: [0.1, 1.0]}}
  learned:
    - {name: optimal, grid: {policy_lr: [1.0e-4, 3.0e-4]}}
    - paad
selection:
  by: [random, critic, mad, rs]

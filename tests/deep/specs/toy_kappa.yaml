# Toy (kind: toy, tests/deep/sweep_toy.py) version of the SA-PPO kappa sweep, for testing
# paper_figs/kappa_sweep.py (tests/deep/test_tables.py).
name: toy_kappa
kind: toy
train:
  envs: [Hopper-v5]
  methods: [sa-ppo]
  seeds: {count: 3}
  grid: {kappa: [0.003, 0.01, 0.03, 0.1, 0.3, 1.0]}
attacks:
  episodes: 10
  eps: 0.075
  suite: [random, critic, mad, rs]
  learned: [optimal]

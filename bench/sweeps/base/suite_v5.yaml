# The attack protocol of the -v5 MuJoCo benchmark, for every agent of any environment: 50
# deterministic episodes per attack at the paper's eps (the deep kind's default radii: Hopper-v5
# 0.075, Walker2d-v5 0.05, HalfCheetah-v5 0.15, Ant-v5 0.15); random/critic/MAD/Snooping/RS (6 RS
# settings sharing one data collection) on every agent, then the learned attacks on the selected
# agents (the memory-aware variants on LSTM agents only).
#
# The learned attacks are the best of 2 adversary training seeds, with a 3rd and then a 4th only
# while the two strongest seeds so far differ by more than 10% of the agent's natural return
# (`more_seeds`). Measured on the 20 pairs of seeds of the first sweeps: the two seeds differed
# by a median 8% of the natural return, by more than 10% in 10 pairs and by more than 1000 in 6,
# so the best of 2 alone is a loose bound there, and a tight one where the seeds agree.
#
# Not a sweep by itself (it trains nothing): ../mujoco_v5.yaml (our agents) and
# ../published_agents.yaml (the authors' released agents) extend it.
attacks:
  episodes: 50
  suite:
    - random
    - critic
    - mad
    - snooping
    - {name: rs, split: false, grid: {sarsa_eps: [0.05, 0.1, 0.2], reg: [1.0, 10.0]}}
  learned:
    - {name: optimal, steps: 1000000, params: {select_every: 10, select_episodes: 5},
       grid: {train_seed: [1, 2]}, more_seeds: {train_seed: [3, 4], gap: 0.1}}
    - {name: paad, steps: 300000, params: {select_every: 10, select_episodes: 5},
       grid: {train_seed: [1, 2]}, more_seeds: {train_seed: [3, 4], gap: 0.1}}
    # the memory-aware attacks, on LSTM agents only (on an MLP agent they equal the two above)
    - {name: optimal-memory, steps: 200000, params: {select_every: 4, select_episodes: 5},
       grid: {train_seed: [1, 2]}, more_seeds: {train_seed: [3, 4], gap: 0.1}}
    - {name: paad-memory, steps: 200000, params: {select_every: 4, select_episodes: 5},
       grid: {train_seed: [1, 2]}, more_seeds: {train_seed: [3, 4], gap: 0.1}}
selection:
  by: [random, critic, mad, rs]
  learned_on: median

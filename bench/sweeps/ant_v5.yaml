# Ant-v5 at the paper's eps (0.15): PPO, ATLA-PPO (LSTM) + SA Reg and WocaR-PPO, 3 seeds
# each; SA-PPO, ATLA-PPO and PPO-LSTM one seed each; 3M agent steps each (the paper trains Ant
# for 10M: a stated smaller budget that fits a 2-core box); under
# random/critic/MAD/Snooping/RS (6 RS settings sharing one data collection), then each method's
# median agent under the learned attacks (the memory-aware variants on LSTM agents only), best
# of 2 adversary training seeds.
# Long: start the trainings early with `python -m samdp.deep.train` (resumable with --resume) and
# adopt them when they finish, e.g.
#   python -m samdp.deep.sweep.adopt bench/sweeps/ant_v5.yaml --run ppo:0=runs/ant-ppo-s0
#   nohup python -m samdp.deep.sweep bench/sweeps/ant_v5.yaml --only ppo --workers 2 &
# (--only METHOD takes one method through training, attacks, selection and the learned
# attacks before the next; bench/campaign/ holds the finished runs to adopt)
#   python paper_figs/tables.py runs/sweeps/ant_v5
name: ant_v5
kind: deep
train:
  envs: [Ant-v5]
  methods: [ppo, atla-ppo-lstm-sa, wocar-ppo, sa-ppo, atla-ppo, ppo-lstm]
  seeds: {ppo: [0, 1, 2], atla-ppo-lstm-sa: [0, 1, 2], wocar-ppo: [0, 1, 2], default: [0]}
  steps: 3000000
  eval_episodes: 50
attacks:
  episodes: 50
  eps: {Ant-v5: 0.15}
  suite:
    - random
    - critic
    - mad
    - snooping
    - {name: rs, split: false, grid: {sarsa_eps: [0.05, 0.1, 0.2], reg: [1.0, 10.0]}}
  learned:
    - {name: optimal, steps: 1000000, params: {select_every: 10, select_episodes: 5},
       grid: {train_seed: [1, 2]}}
    - {name: paad, steps: 300000, params: {select_every: 10, select_episodes: 5},
       grid: {train_seed: [1, 2]}}
    # the memory-aware attacks, on LSTM agents only (on an MLP agent they equal the two above)
    - {name: optimal-memory, steps: 200000, params: {select_every: 4, select_episodes: 5},
       grid: {train_seed: [1, 2]}}
    - {name: paad-memory, steps: 200000, params: {select_every: 4, select_episodes: 5},
       grid: {train_seed: [1, 2]}}
selection:
  by: [random, critic, mad, rs]
  learned_on: median

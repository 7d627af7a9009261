# The Hopper benchmark at the budget a 2-core box allows in a day: Hopper-v5, PPO vs
# ATLA-PPO (LSTM) + SA Reg, 3 seeds each, 2M agent steps each (the paper trains ATLA for 5M:
# bench/sweeps/hopper_ppo_vs_atla.yaml), under random/critic/MAD/Snooping/RS (6 RS settings
# sharing one data collection), then the median agent of each method under the learned attacks
# (best adversary snapshot, scored every 10 PPO iterations on 5 held-out episodes). Adversary
# learning rates: absolute values from the attack scans of the paper's reference code (policy and
# value lr in {3e-4, 1e-3, 3e-3} against PPO, {1e-3, 3e-3, 1e-2} against ATLA-PPO (LSTM) + SA Reg),
# the three policy rates covering both; the victim's own 3e-4 learns far slower on Hopper.
# Agents trained beforehand by `python -m samdp.deep.train` with the same settings can be adopted:
#   python -m samdp.deep.sweep.adopt bench/sweeps/hopper_ppo_vs_atla_2m.yaml \
#       --run ppo:0=runs/hopper-ppo --run atla-ppo-lstm-sa:0=runs/hopper-atla-lstm-sa
#   nohup python -m samdp.deep.sweep bench/sweeps/hopper_ppo_vs_atla_2m.yaml --workers 2 &
# Trial ids do not depend on the spec's name or on its other setups, so a copy of this spec with
# one method runs that method's trials (and its median agent's learned attacks) into another
# directory; copying its trials/ here later reuses them.
#   python paper_figs/tables.py runs/sweeps/hopper_ppo_vs_atla_2m
name: hopper_ppo_vs_atla_2m
kind: deep
train:
  envs: [Hopper-v5]
  methods: [ppo, atla-ppo-lstm-sa]
  seeds: [0, 1, 2]
  steps: 2000000
  eval_episodes: 50
attacks:
  episodes: 50
  eps: {Hopper-v5: 0.075}
  suite:
    - random
    - critic
    - mad
    - snooping
    - {name: rs, split: false, grid: {sarsa_eps: [0.05, 0.1, 0.2], reg: [1.0, 10.0]}}
  learned:
    - {name: optimal, steps: 300000, params: {value_lr: 3.0e-3, select_every: 10, select_episodes: 5},
       grid: {policy_lr: [1.0e-3, 3.0e-3, 1.0e-2]}}
    - {name: paad, steps: 150000, params: {policy_lr: 3.0e-3, value_lr: 3.0e-3, select_every: 10,
                                           select_episodes: 5}}
selection:
  by: [random, critic, mad, rs]
  learned_on: median

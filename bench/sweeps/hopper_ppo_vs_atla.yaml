# Hopper-v5, PPO vs ATLA-PPO (LSTM) vs ATLA-PPO (LSTM) + SA Reg, 3 seeds each, under the full
# attack suite; median agent of each method attacked by the learned attacks.
# The paper's budgets: PPO 2M steps, ATLA 5M agent steps (2441 iterations).
# Attack grids are reduced from the paper's (RS 30 settings, optimal ~200) to fit a 2-core box:
# RS 6 settings sharing one data collection (split: false), optimal/PA-AD 6 and 2 settings.
#   python -m samdp.deep.sweep bench/sweeps/hopper_ppo_vs_atla.yaml --dry-run
#   nohup python -m samdp.deep.sweep bench/sweeps/hopper_ppo_vs_atla.yaml --workers 2 &
#   python paper_figs/tables.py runs/sweeps/hopper_ppo_vs_atla
name: hopper_ppo_vs_atla
kind: deep
train:
  envs: [Hopper-v5]
  methods: [ppo, atla-ppo-lstm, atla-ppo-lstm-sa]
  seeds: [0, 1, 2]
  steps: {ppo: 2000000, default: 5000000}
  eval_episodes: 50
attacks:
  episodes: 50
  eps: {Hopper-v5: 0.075}
  suite:
    - random
    - critic
    - mad
    - snooping
    - {name: rs, split: false, grid: {sarsa_eps: [0.02, 0.1, 0.3], reg: [0.1, 1.0]}}
  learned:
    # absolute adversary rates from the reference's scans (the victim's own 3e-4 learns far slower)
    - {name: optimal, steps: 1000000, params: {value_lr: 3.0e-3, select_every: 10, select_episodes: 5},
       grid: {policy_lr: [1.0e-3, 3.0e-3, 1.0e-2], entropy_coef: [0.0, 0.003]}}
    - {name: paad, steps: 300000, params: {value_lr: 3.0e-3, select_every: 10, select_episodes: 5},
       grid: {policy_lr: [3.0e-3, 1.0e-2]}}
selection:
  by: [random, critic, mad, rs]
  learned_on: median

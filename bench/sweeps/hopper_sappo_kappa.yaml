# Figure 4 of the paper: SA-PPO on Hopper-v5 over kappa (the SA regulariser weight), 3 agents per
# kappa, each kappa's median agent attacked by the learned attack.
#   python -m samdp.deep.sweep bench/sweeps/hopper_sappo_kappa.yaml --workers 2
#   python paper_figs/kappa_sweep.py runs/sweeps/hopper_sappo_kappa runs/sweeps/hopper_ppo_vs_atla \
#       --reference atla-ppo-lstm-sa
name: hopper_sappo_kappa
kind: deep
train:
  envs: [Hopper-v5]
  methods: [sa-ppo]
  seeds: [0, 1, 2]
  steps: 2000000
  grid: {kappa: [0.003, 0.01, 0.03, 0.1, 0.3, 1.0]}
  eval_episodes: 50
attacks:
  episodes: 50
  eps: {Hopper-v5: 0.075}
  suite:
    - random
    - critic
    - mad
    - {name: rs, split: false, grid: {sarsa_eps: [0.02, 0.1, 0.3], reg: [0.1, 1.0]}}
  learned:
    - {name: optimal, steps: 1000000, grid: {lr_scale: [0.3, 1.0]}}  # x 10x the victim's rates: ~1e-3, 3e-3

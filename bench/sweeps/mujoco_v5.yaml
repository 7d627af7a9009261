# The four-environment MuJoCo benchmark at the paper's eps (Hopper-v5 0.075, Walker2d-v5 0.05,
# HalfCheetah-v5 0.15, Ant-v5 0.15; the deep kind's default radii): PPO, ATLA-PPO (LSTM) + SA Reg
# and WocaR-PPO, 3 seeds each; SA-PPO, ATLA-PPO and PPO-LSTM one seed each; 2M agent steps each
# (Ant-v5 3M, bench/sweeps/ant_v5.yaml); under random/critic/MAD/Snooping/RS (6 RS settings
# sharing one data collection), then each method's median agent under the learned attacks (the
# memory-aware variants on LSTM agents only).
# The attacks are those of base/suite_v5.yaml (this spec's base), best of 2 to 4 adversary seeds.
#
# This file is the protocol of every environment's spec (hopper_v5, walker2d_v5, halfcheetah_v5,
# ant_v5 extend it, each with its environment); run as it is it sweeps all four in one folder.
extends: base/suite_v5.yaml
name: mujoco_v5
kind: deep
train:
  envs: [Hopper-v5, Walker2d-v5, HalfCheetah-v5, Ant-v5]
  methods: [ppo, atla-ppo-lstm-sa, wocar-ppo, sa-ppo, atla-ppo, ppo-lstm]
  seeds: {ppo: [0, 1, 2], atla-ppo-lstm-sa: [0, 1, 2], wocar-ppo: [0, 1, 2], default: [0]}
  steps: 2000000
  eval_episodes: 50

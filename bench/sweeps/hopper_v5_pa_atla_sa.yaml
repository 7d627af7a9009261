# Hopper-v5 PA-ATLA-PPO + SA Reg (pa-atla-ppo-sa): the authors' PA-ATLA-PPO configuration
# (samdp/deep/configs/hopper_pa-atla-ppo-sa.json: the SA-PPO step with an SGLD regulariser, the
# director's rates and clip of their config, which the released agent's saved optimizers
# confirm), 3 training seeds under the protocol of hopper_v5_pa_atla.yaml (the suite on every
# agent, the learned attacks on the median one), against its pa-atla-ppo agents (no regulariser,
# ATLA-PPO's adversary settings for the director) and the released agent.
# Cost: PA-ATLA-PPO is 4.2-4.3x PPO's CPU time per agent step (bench/RESULTS.md, "PA-ATLA-PPO
# against PPO's CPU time per agent step"), the SA regulariser on top; a training trial resumes
# from its checkpoint across runs of the sweep.
#   nohup python -m samdp.deep.sweep bench/sweeps/hopper_v5_pa_atla_sa.yaml --workers 1 \
#       --out bench/campaign/live/hopper_v5_pa_atla_sa --resume &
extends: hopper_v5_pa_atla.yaml
name: hopper_v5_pa_atla_sa
train:
  methods: [pa-atla-ppo-sa]

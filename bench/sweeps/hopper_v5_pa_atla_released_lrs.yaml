# Hopper-v5 PA-ATLA-PPO with the learning rates the authors' released PA-ATLA-PPO Hopper agent was
# trained with (its saved optimizers, bench/released_training_settings.py): director 0.01 / 0.001
# and agent value 3e-4, where the preset has 1e-3 / 1e-4 and 2.5e-4; the rest the preset's. The
# protocol of hopper_v5_pa_atla.yaml (3 seeds, 2M agent steps, the cheap suite on each, the
# learned attacks on the median one), so that the two sweeps compare the rates alone. About
# 67 min of one core per agent.
#   nohup python -m samdp.deep.sweep bench/sweeps/hopper_v5_pa_atla_released_lrs.yaml \
#       --workers 1 --out bench/campaign/live/hopper_v5_pa_atla_released_lrs --resume &
extends: hopper_v5_pa_atla.yaml
name: hopper_v5_pa_atla_released_lrs
train:
  per_method: {pa-atla-ppo: {adv_policy_lr: 0.01, adv_value_lr: 0.001, value_lr: 0.0003}}

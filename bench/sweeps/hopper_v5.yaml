# Hopper-v5 at the paper's eps (0.075), the four-environment benchmark's Hopper part: PPO, ATLA-PPO
# (LSTM) + SA Reg and WocaR-PPO, 3 seeds each; SA-PPO, ATLA-PPO and PPO-LSTM one seed each; 2M
# agent steps each (the paper trains ATLA for 5M); under random/critic/MAD/Snooping/RS (6 RS
# settings sharing one data collection), then each method's median agent under the learned
# attacks (the memory-aware variants on LSTM agents only), best of 2 to 4 adversary training seeds
# (the protocol of bench/sweeps/mujoco_v5.yaml, this spec's base).
# The PPO and ATLA-PPO (LSTM) + SA Reg training and suite trials are those of
# bench/sweeps/hopper_ppo_vs_atla_2m.yaml (same parameters, same trial ids): copying that sweep's
# trials/ into this one's folder reuses them.
#   nohup python -m samdp.deep.sweep bench/sweeps/hopper_v5.yaml --only wocar-ppo --workers 2 &
# (--only METHOD takes one method through training, attacks, selection and the learned
# attacks before the next; bench/campaign/ holds the finished runs to adopt)
#   python paper_figs/tables.py runs/sweeps/hopper_v5
extends: mujoco_v5.yaml
name: hopper_v5
train:
  envs: [Hopper-v5]
attacks:
  eps: {Hopper-v5: 0.075}

# Hopper-v5 at the paper's eps (0.075), the four-environment benchmark's Hopper part: PPO, ATLA-PPO
# (LSTM) + SA Reg and WocaR-PPO, 3 seeds each; SA-PPO, ATLA-PPO and PPO-LSTM one seed each; 2M
# agent steps each (the paper trains ATLA for 5M); under random/critic/MAD/Snooping/RS (6 RS
# settings sharing one data collection), then each method's median agent under the learned
# attacks (the memory-aware variants on LSTM agents only), best of 2 to 4 adversary training seeds
# (the protocol of bench/sweeps/mujoco_v5.yaml, this spec's base).
# The PPO and ATLA-PPO (LSTM) + SA Reg training and suite trials are those of
# bench/sweeps/hopper_ppo_vs_atla_2m.yaml (same parameters, same trial ids): copying that sweep's
# trials/ into this one's folder reuses them. Where only its published results and the shipped
# median agents are left (ppo seed 1, atla-ppo-lstm-sa seed 0), adopt the records of all 3 seeds
# (the other seeds' as records without agent files, --records-only: they still rank in the
# selection) and the two median agents, then run only the learned attacks on those (12 trials,
# then the more_seeds extras the results call for; a trial needing an absent agent fails
# before it starts, naming the --run that supplies it):
#   python -m samdp.deep.sweep.adopt bench/sweeps/hopper_v5.yaml --records-only \
#       --from-results paper_figs/hopper_ppo_vs_atla_2m \
#       --run ppo:1=samdp/deep/pretrained/hopper-ppo \
#       --run atla-ppo-lstm-sa:0=samdp/deep/pretrained/hopper-atla-ppo-lstm-sa \
#       --out runs/sweeps/hopper_v5
#   python -m samdp.deep.sweep bench/sweeps/hopper_v5.yaml --only ppo --only atla-ppo-lstm-sa \
#       --out runs/sweeps/hopper_v5 --resume --dry-run    # 0 train, 0 suite, 12 learned to run
#   nohup python -m samdp.deep.sweep bench/sweeps/hopper_v5.yaml --only ppo \
#       --only atla-ppo-lstm-sa --out runs/sweeps/hopper_v5 --resume --workers 2 &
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

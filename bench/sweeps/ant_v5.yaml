# Ant-v5 at the paper's eps (0.15): PPO, ATLA-PPO (LSTM) + SA Reg and WocaR-PPO, 3 seeds
# each; SA-PPO, ATLA-PPO and PPO-LSTM one seed each; 3M agent steps each (the paper trains Ant
# for 10M: a stated smaller budget that fits a 2-core box); under
# random/critic/MAD/Snooping/RS (6 RS settings sharing one data collection), then each method's
# median agent under the learned attacks (the memory-aware variants on LSTM agents only), best
# of 2 to 4 adversary training seeds (the protocol of bench/sweeps/mujoco_v5.yaml, this spec's
# base).
# Long: start the trainings early with `python -m samdp.deep.train` (resumable with --resume) and
# adopt them when they finish, e.g.
#   python -m samdp.deep.sweep.adopt bench/sweeps/ant_v5.yaml --run ppo:0=runs/ant-ppo-s0
#   nohup python -m samdp.deep.sweep bench/sweeps/ant_v5.yaml --only ppo --workers 2 &
# (--only METHOD takes one method through training, attacks, selection and the learned
# attacks before the next; bench/campaign/ holds the finished runs to adopt)
#   python paper_figs/tables.py runs/sweeps/ant_v5
extends: mujoco_v5.yaml
name: ant_v5
train:
  envs: [Ant-v5]
  steps: 3000000
attacks:
  eps: {Ant-v5: 0.15}

# HalfCheetah-v5 at the paper's eps (0.15): PPO, ATLA-PPO (LSTM) + SA Reg and WocaR-PPO, 3 seeds
# each; SA-PPO, ATLA-PPO and PPO-LSTM one seed each; 2M agent steps each; under
# random/critic/MAD/Snooping/RS (6 RS settings sharing one data collection), then each method's
# median agent under the learned attacks (the memory-aware variants on LSTM agents only), best
# of 2 to 4 adversary training seeds (the protocol of bench/sweeps/mujoco_v5.yaml, this spec's
# base).
# Long: start the trainings early with `python -m samdp.deep.train` (resumable with --resume) and
# adopt them when they finish, e.g.
#   python -m samdp.deep.sweep.adopt bench/sweeps/halfcheetah_v5.yaml --run ppo:0=runs/halfcheetah-ppo-s0
#   nohup python -m samdp.deep.sweep bench/sweeps/halfcheetah_v5.yaml --only ppo --workers 2 &
# (--only METHOD takes one method through training, attacks, selection and the learned
# attacks before the next; bench/campaign/ holds the finished runs to adopt)
#   python paper_figs/tables.py runs/sweeps/halfcheetah_v5
extends: mujoco_v5.yaml
name: halfcheetah_v5
train:
  envs: [HalfCheetah-v5]
attacks:
  eps: {HalfCheetah-v5: 0.15}

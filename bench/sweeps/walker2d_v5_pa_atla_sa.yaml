# Walker2d-v5 PA-ATLA-PPO + SA Reg (pa-atla-ppo-sa): the authors' PA-ATLA-PPO configuration
# (samdp/deep/configs/walker2d_pa-atla-ppo-sa.json: the SA-PPO step with the convex regulariser),
# the released PA-ATLA-PPO Walker2d agent's method, 3 training seeds under the protocol of
# bench/sweeps/walker2d_v5.yaml (its base): the suite on every agent, then the median agent under
# the learned attacks. Steps: 2M agent steps, the budget of every other -v5 method, so that its
# row of the head-to-head tables compares with theirs (the authors trained 5M).
# Cost: PA-ATLA-PPO is 4.2-4.3x PPO's CPU time per agent step (bench/RESULTS.md, "PA-ATLA-PPO
# against PPO's CPU time per agent step"), the SA regulariser on top; a training trial resumes
# from its checkpoint across runs of the sweep.
#   nohup python -m samdp.deep.sweep bench/sweeps/walker2d_v5_pa_atla_sa.yaml --workers 1 \
#       --out bench/campaign/live/walker2d_v5_pa_atla_sa --resume &
extends: walker2d_v5.yaml
name: walker2d_v5_pa_atla_sa
train:
  methods: [pa-atla-ppo-sa]
  seeds: [0, 1, 2]
  steps: 2000000

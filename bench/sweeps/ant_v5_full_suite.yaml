# The published ant_v5 agents of the robust methods, every one under the full suite: the
# learned attacks run on all training seeds (learned_on: all), where the -v5 protocol runs them
# on the median agent only, so that the agents are ranked by their worst case over the full
# suite, as the ATLA authors ranked 21, and the median picked by it (as hopper_v5_seeds.yaml
# does for SA-PPO). Trainings, suites and the median agent's learned attacks are adopted from
# the published results (the lane items of bench/campaign/lanes.py name them, and the training
# runs in bench/campaign/, brought back by bench/campaign/restore_runs.py); only the other
# seeds' learned attacks run.
#   nohup python -m samdp.deep.sweep bench/sweeps/ant_v5_full_suite.yaml --only METHOD \
#       --workers 1 --out bench/campaign/live/ant_v5_full_suite-METHOD --resume &
extends: ant_v5.yaml
name: ant_v5_full_suite
selection:
  learned_on: all

# The fair-chance stage of the authors' released agents (not a sweep by itself:
# published_agents_fair.yaml and published_agents_more_fair.yaml put it on the agents of
# published_agents.yaml and published_agents_more.yaml): where an agent's worst case under our
# suite stays above the one its authors published, the learned attacks get a wider grid of
# adversary settings before we conclude, as the authors took the strongest of 100-200 adversaries
# (the ATLA paper's appendix: learning rates 0.3x to 3x the base, annealing on/off, entropy 0 or
# 0.003, PPO clip; samdp.deep.attacks.optimal.ADVERSARY_GRID holds that 72-point grid). One rule
# for every agent (bench/published_agents.py, fair_chance_setups): the agents whose standard sweep
# has finished every planned trial and whose worst case is above the published one (never a
# v2model/ entry, which has no published number of its own); it picks among the sweeps' agents
# with --only.
#
# No suite: the standard sweep measured it; the agents' "training" trials only measure their
# natural return again (50 episodes). The learned stage is each learned attack of
# base/suite_v5.yaml (same steps, snapshot selection and 50 episodes) on a small part of the
# authors' grid, five adversaries per attack, none of them one the standard sweep trained:
#   - lr_scale 0.3 and 3.0 (policy rate 0.3x and 3x our base, value rate 1x) x train_seed 1, 2;
#   - clip_eps 0.4 with entropy_coef 0.003 (the other end of the authors' clip and entropy
#     ranges) at the base rates, train_seed 1.
# With the standard sweep's 2 to 4 seeds at the base setting, an attack is then the best of 7
# to 9 adversaries. An attack's fair-chance result is its best grid point; the head-to-head
# takes the lower of it and the standard one (paper_figs/head_to_head.py).
#
# Cost, one core, from the medians (and ranges) of these attacks' finished trials: an MLP agent
# runs 10 trials (optimal and PA-AD, the memory-aware ones equal them there), 5 x (7 + 4) min,
# about 1 CPU hour (0.3 to 3.3); an LSTM agent runs 20 (also optimal-memory and PA-AD-memory),
# 5 x (12 + 6 + 2 + 10) min, about 2.5 CPU hours (1.2 to 5.2).
attacks:
  suite: []
  learned:
    - {name: optimal, steps: 1000000, params: {select_every: 10, select_episodes: 5},
       grid: {lr_scale: [0.3, 3.0], train_seed: [1, 2]}}
    - {name: optimal, steps: 1000000, params: {select_every: 10, select_episodes: 5,
       clip_eps: 0.4, entropy_coef: 3.0e-3, train_seed: 1}}
    - {name: paad, steps: 300000, params: {select_every: 10, select_episodes: 5},
       grid: {lr_scale: [0.3, 3.0], train_seed: [1, 2]}}
    - {name: paad, steps: 300000, params: {select_every: 10, select_episodes: 5,
       clip_eps: 0.4, entropy_coef: 3.0e-3, train_seed: 1}}
    - {name: optimal-memory, steps: 200000, params: {select_every: 4, select_episodes: 5},
       grid: {lr_scale: [0.3, 3.0], train_seed: [1, 2]}}
    - {name: optimal-memory, steps: 200000, params: {select_every: 4, select_episodes: 5,
       clip_eps: 0.4, entropy_coef: 3.0e-3, train_seed: 1}}
    - {name: paad-memory, steps: 200000, params: {select_every: 4, select_episodes: 5},
       grid: {lr_scale: [0.3, 3.0], train_seed: [1, 2]}}
    - {name: paad-memory, steps: 200000, params: {select_every: 4, select_episodes: 5,
       clip_eps: 0.4, entropy_coef: 3.0e-3, train_seed: 1}}

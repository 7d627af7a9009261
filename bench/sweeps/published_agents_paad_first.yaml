# The sweep of the authors' released agents (../shared/released-agents/, published_agents.yaml) with only its PA-AD attacks in the learned
# stage: PA-AD, the strongest attack of our suite on most agents, reaches all 20 agents before the
# 1M-step "optimal" attacks start. Same sweep name and trial ids, same folder: run it first, then
# `python bench/published_agents.py` runs the rest (the finished PA-AD trials are reused).
#   nohup python -m samdp.deep.sweep bench/sweeps/published_agents_paad_first.yaml --workers 1 \
#       --out bench/campaign/live/published_agents --resume &
extends: published_agents.yaml
name: published_agents
attacks:
  learned:
    - {name: paad, steps: 300000, params: {select_every: 10, select_episodes: 5},
       grid: {train_seed: [1, 2]}, more_seeds: {train_seed: [3, 4], gap: 0.1}}
    - {name: paad-memory, steps: 200000, params: {select_every: 4, select_episodes: 5},
       grid: {train_seed: [1, 2]}, more_seeds: {train_seed: [3, 4], gap: 0.1}}

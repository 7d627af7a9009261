# The fair-chance stage (base/fair_chance.yaml: the learned attacks on a wider grid of adversary
# settings, no suite) on the released agents of published_agents.yaml that its rule picks.
#   nohup python bench/published_agents.py --fair-chance &
extends: [published_agents.yaml, base/fair_chance.yaml]
name: published_agents_fair

"""The bridge between the exact tabular theory and the deep half: a tabular SA-MDP as a Gymnasium
environment and learned-vs-exact checks (:mod:`.samdp_env`), deep ATLA against tabular ATLA
(:mod:`.deep_vs_tabular_atla`), tabular controllers as victims of the learned memory-aware attack
(:mod:`.controller_victims`)."""

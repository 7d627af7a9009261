"""Environments: vectorised Gymnasium continuous control (:mod:`.vector`), what an id names
(:mod:`.ids`), the full state of an environment for bit-identical resumes (:mod:`.state`) and
which environment an agent is scored on (:mod:`.agent_env`)."""

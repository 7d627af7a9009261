"""Agents, ours and others: the trained :class:`~.agent.Agent` and its ``agent.pt`` files
(:mod:`.agent`), outside policies as attack victims (Stable-Baselines3 models, torch modules,
callables: :mod:`.outside`), the authors' released ``.model`` files (:mod:`.published`, read
without running pickled code by :mod:`.safe_unpickle`)."""

"""What a trainer's agent acted on (``test_atla.py``, ``test_pa_atla.py``,
``test_atla_pattanaik.py``): the raw observations its vector environment handed it at every
step, recorded by wrapping the rollout's env step."""

from __future__ import annotations

import numpy as np


def record_env_obs(tr, monkeypatch) -> tuple[list[np.ndarray], dict[tuple[int, int], np.ndarray]]:
    """Record the raw observation ``(N, D)`` trainer ``tr``'s agent acts on at every step of its
    own vector env (``acted[t]``), and the true final observations of the episodes that end:
    ``finals[(t, n)]`` for env ``n`` ending at step ``t``."""
    import samdp.deep.engine.ppo as ppo

    acted, finals = [], {}
    cur = {"obs": tr._obs.copy()}
    orig = ppo.step_vec_env

    def step(env, a):
        out = orig(env, a)
        if env is tr.env:
            acted.append(cur["obs"].copy())
            cur["obs"] = out[0].copy()
            for n in np.flatnonzero(out[2] | out[3]):
                finals[(len(acted) - 1, int(n))] = out[4]["final_obs"][n].copy()
        return out

    monkeypatch.setattr(ppo, "step_vec_env", step)
    return acted, finals

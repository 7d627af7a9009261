"""Which environment an agent is scored on: the one its file records, unless asked otherwise.

An agent of this package records the environment it was trained on (``meta["env_id"]``). Two
MuJoCo environments can share observation and action shapes (Walker2d-v5 and HalfCheetah-v5
do), so an agent scored on another one runs without a complaint and gives a meaningless number:
:func:`scoring_env` refuses an ``env`` other than the recorded one unless ``allow_other_env`` is
set, and the results record both ids (``env_id``: where the episodes ran; ``agent_env_id``:
where the agent was trained). An outside policy records nothing: its ``env`` is required.
"""

from __future__ import annotations

from typing import Any

__all__ = ["recorded_env", "scoring_env"]


def recorded_env(victim: Any) -> str | None:
    """The environment the agent's own file records (our agents; through an ``AgentVictim``
    too), or None for an outside policy."""
    from samdp.deep.agents.agent import Agent
    from samdp.deep.agents.outside import AgentVictim

    base = victim.agent if isinstance(victim, AgentVictim) else victim
    if isinstance(base, Agent):
        return base.meta.get("env_id") or None
    return None


def scoring_env(victim: Any, env: str | None, allow_other_env: bool = False,
                label: str = "the agent") -> str:
    """The environment to score ``victim`` on: ``env`` if given (a registered Gymnasium id), else
    the recorded one.

    Raises
    ------
    ValueError
        ``env`` differs from the recorded environment and ``allow_other_env`` is False; or no
        environment is known (an outside policy without ``env``); or ``env`` is not registered.
    """
    from samdp.deep.envs.vector import check_env_id

    rec = recorded_env(victim)
    if env is None:
        env = rec or (getattr(victim, "meta", None) or {}).get("env_id")
        if not env:
            raise ValueError(f"{label} names no environment; pass --env ID")
        return env
    check_env_id(env)
    if rec and env != rec and not allow_other_env:
        raise ValueError(f"{label} was trained on {rec}, not on --env {env}: its score there means "
                         f"nothing (the two may share observation shapes); drop --env, or add "
                         f"--allow-other-env to score it on {env} anyway (the result then records "
                         f"both environments)")
    return env

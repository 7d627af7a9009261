"""Median-robustness selection of the paper's protocol: rank a setup's agents, take the median."""

from __future__ import annotations

from dataclasses import dataclass

from samdp.deep.sweep.plan import Trial

__all__ = ["AgentScore", "score_agents", "rank_scores", "score_entry", "select_median"]


@dataclass(frozen=True)
class AgentScore:
    """An agent's robustness for selection.

    Attributes
    ----------
    agent : str
        Training trial id.
    seed : int
    robustness : float
        Worst (lowest) mean return over the selection attacks, each at its strongest setting.
    worst_attack : str
        The attack that achieved ``robustness``.
    """

    agent: str
    seed: int
    robustness: float
    worst_attack: str


def score_agents(agents: list[Trial], attack_results: dict[str, list[tuple[Trial, float]]],
                 by: tuple[str, ...]) -> list[AgentScore]:
    """Robustness of each agent that has at least one result among the attacks ``by``.

    Parameters
    ----------
    agents : list of Trial
        Training trials of one setup.
    attack_results : dict agent id -> list of (attack trial, mean return)
    by : tuple of str
        Selection attacks (paper: random, critic, MAD, RS).
    """
    scores = []
    for ag in agents:
        best = [(mean, tr.params["attack"]) for tr, mean in attack_results.get(ag.id, [])
                if tr.params["attack"] in by]
        if best:
            mean, name = min(best)
            scores.append(AgentScore(ag.id, int(ag.params["seed"]), float(mean), name))
    return scores


def rank_scores(scores: list[AgentScore]) -> list[AgentScore]:
    """``scores`` from the least robust up, ties ordered by seed, then id (never by the order
    in which agents finished)."""
    return sorted(scores, key=lambda s: (s.robustness, s.seed, s.agent))


def score_entry(s: AgentScore) -> dict:
    """An agent's score as the summaries and ``selection.json`` record it."""
    return {"id": s.agent, "seed": s.seed, "robustness": s.robustness,
            "worst_attack": s.worst_attack}


def select_median(scores: list[AgentScore]) -> AgentScore:
    """The agent of median robustness (paper: 21 agents per setup, report the median one).

    Agents are sorted by (robustness, seed, id) and the one at index ``(n - 1) // 2`` is returned:
    the exact median for odd ``n``, the lower of the two middle agents for even ``n`` (ties broken
    by seed, so the choice never depends on completion order).
    """
    if not scores:
        raise ValueError("no agents to select from (no finished selection attacks)")
    ranked = rank_scores(scores)
    return ranked[(len(ranked) - 1) // 2]

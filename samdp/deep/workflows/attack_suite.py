"""Every attack on one agent (the paper's Table 1 row for one agent), and that row as a table.

The natural episodes run once; then each attack of the registry (or of a given list) runs under
the same protocol and initial states (:func:`samdp.deep.workflows.attack_run.run_attack`). The "worst"
attack is the one with the lowest mean; with ``grid=True`` each attack that has a scan trains
every setting of it and keeps the strongest.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from samdp.checks import check_progress, check_values
from samdp.deep.attacks import attack_names, default_eps, get_attack, parse_attacks
from samdp.deep.workflows.attack_run import AttackResult, check_attack, evaluate_attack, run_attack
from samdp.deep.workflows.episodes import EVAL_SEED
from samdp.deep.workflows.table import Table, cell, to_latex, to_markdown
from samdp.outputs import claim_dir

__all__ = ["SuiteResult", "run_attack_suite", "suite_table", "format_markdown", "format_latex"]


def _quiet(msg: str) -> None:
    pass


@dataclass(frozen=True)
class SuiteResult:
    """Natural run, every attack, and the name of the worst (lowest-mean) attack."""

    natural: AttackResult
    attacks: dict
    worst: str

    def __repr__(self) -> str:
        cols = ", ".join(f"{k} {v.mean:.0f}" for k, v in self.attacks.items())
        return (f"SuiteResult({self.natural.env_id}: natural {self.natural.mean:.0f}; {cols}; "
                f"worst {self.worst})")

    def to_json(self) -> dict[str, Any]:
        return {"natural": self.natural.to_json(),
                "attacks": {k: v.to_json() for k, v in self.attacks.items()},
                "worst": self.worst}


def run_attack_suite(agent: Any, attacks: str | Sequence[str] = "all", episodes: int = 50,
                     eps: float | None = None, seed: int = EVAL_SEED, steps: int | None = None,
                     grid: bool = False, out_dir: str | Path | None = None,
                     batch: int | None = None, log: Callable[[str], None] = _quiet,
                     progress: bool | Callable[[dict], None] = False,
                     overrides: Mapping[str, Mapping[str, Any]] | None = None,
                     resume: bool = False, overwrite: bool = False) -> SuiteResult:
    """Natural episodes plus every attack in ``attacks``.

    Parameters
    ----------
    agent : samdp.deep.agents.agent.Agent
    attacks : "all" or names
        Registered attacks (:func:`samdp.deep.attacks.parse_attacks`).
    episodes, seed : int
        Protocol (episode ``k`` starts from ``reset(seed=seed + k)`` in every column).
    eps : float, optional
        Default: the environment's (:data:`samdp.deep.attacks.DEFAULT_EPS`).
    steps : int, optional
        Training budget of the trained attacks (see :func:`samdp.deep.workflows.attack_run.build_attack`).
    grid : bool
        Scan the attacks that have a scan (rs: 30 settings; optimal/paad: 72), keep the strongest.
    out_dir : path, optional
        Trained attack pieces go to ``out_dir/<attack>/``, with each trained attack's
        ``attack.json`` (every attack's under ``resume``).
    batch : int, optional
        Lockstep episodes under an attack.
    progress : bool or callable
        While an RL-trained attack trains: a progress bar (True), each training record passed
        to the callable, or nothing (False).
    overrides : mapping, optional
        ``{attack name: {settings field: value}}`` for attacks of ``attacks`` (win over
        ``steps``).
    resume : bool
        Load the attacks (grid points) already finished under ``out_dir`` with the same request
        instead of running them again (:func:`samdp.deep.workflows.attack_run.run_attack`).
    overwrite : bool
        Set a non-empty ``out_dir`` aside (renamed ``NAME.replaced-<time>``) instead of refusing
        it (:mod:`samdp.outputs`; with ``resume`` what is there is continued).
    """
    check_values({"episodes": episodes, "eps": eps, "seed": seed, "steps": steps,
                  "batch": batch})
    check_progress(progress)
    names = parse_attacks(attacks)
    overrides = {k: dict(v) for k, v in (overrides or {}).items()}
    extra = sorted(set(overrides) - set(names))
    if extra:
        raise ValueError(f"settings given for {extra}, which are not among the attacks run "
                         f"({', '.join(names)})")
    for n in names:  # every request is checked before any episode runs
        check_attack(n, overrides.get(n), steps=steps, grid=grid and bool(get_attack(n).grid))
    eps = default_eps(agent.meta.get("env_id", "")) if eps is None else float(eps)
    if out_dir is not None:
        claim_dir(out_dir, overwrite=overwrite, resume=resume,
                  what="folder of the trained attacks")
    log(f"natural: {episodes} episodes")
    natural = evaluate_attack(agent, None, episodes, seed)
    log(natural.summary())
    res: dict[str, AttackResult] = {}
    for n in names:
        entry = get_attack(n)
        sub = Path(out_dir) / n if out_dir is not None and (entry.trained or resume) else None
        r = run_attack(agent, n, eps=eps, episodes=episodes, seed=seed, steps=steps,
                       grid=grid and bool(entry.grid), overrides=overrides.get(n),
                       natural=False, out_dir=sub, batch=batch,
                       log=log, progress=progress, resume=resume)
        res[n] = replace(r, natural_mean=natural.mean)
        log(res[n].summary())
    worst = min(res, key=lambda k: res[k].mean) if res else "natural"
    return SuiteResult(replace(natural, natural_mean=natural.mean), res, worst)


def suite_table(suite: SuiteResult, label: str = "agent") -> Table:
    """One row: env, eps, the agent's label, natural and each attack (registry column order),
    the worst attack in bold."""
    cols = [n for n in attack_names() if n in suite.attacks]
    cols += sorted(set(suite.attacks) - set(cols))
    eps = next(iter(suite.attacks.values())).eps if suite.attacks else 0.0
    head = ("Env.", "eps", "Agent", "Natural",
            *[get_attack(c).label if c in attack_names() else c for c in cols])
    row = [cell(suite.natural.env_id), cell(f"{eps:g}"), cell(label),
           cell(value=(suite.natural.mean, suite.natural.std))]
    row += [cell(value=(suite.attacks[c].mean, suite.attacks[c].std), bold=c == suite.worst)
            for c in cols]
    return Table(head, (tuple(row),))


def format_markdown(suite: SuiteResult, label: str = "agent") -> str:
    """:func:`suite_table` as markdown."""
    return to_markdown(suite_table(suite, label))


def format_latex(suite: SuiteResult, label: str = "agent") -> str:
    """:func:`suite_table` as LaTeX (the paper's Table 1 layout)."""
    return to_latex(suite_table(suite, label))

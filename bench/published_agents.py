"""The authors' released agents under our attacks, beside our own agents of the same methods.

    nohup python bench/published_agents.py &           # first priority: 20 agents (hours)
    nohup python bench/published_agents.py --more &    # the other 12, Walker2d on the -v2 model
    nohup python bench/published_agents.py --fair-chance &  # a wider adversary grid, where needed
    python bench/published_agents.py --status          # trials done per stage
    python bench/published_agents.py --publish         # results into paper_figs/published_agents/

Four parts, each resumable (a finished piece is never run again):

1. The sweep ``bench/sweeps/published_agents.yaml`` (``--more``: ``published_agents_more.yaml``):
   every released agent (``../shared/released-agents/``, loaded by
   :func:`samdp.deep.agents.published.load_published`) under the attack protocol of our -v5 benchmark
   (``bench/sweeps/base/suite_v5.yaml``), into ``bench/campaign/live/<sweep>/``.
2. The authors' own learned adversary against each ATLA agent (``attack-*.model`` beside it),
   applied as it is (``optimal`` with ``adversary_file``, no training), on the sweep's 50
   episodes and radius, one JSON per agent in ``bench/campaign/live/<sweep>/authors_adversary/``.
3. ``--publish``: the sweeps' results, the authors' adversaries (``authors_adversary.json``) and
   the head-to-head tables (``paper_figs/head_to_head.py``) into ``paper_figs/published_agents/``.
4. ``--fair-chance``: where a released agent's worst case stays above the one its authors
   published, its learned attacks get a wider grid of adversary settings before we conclude (the
   authors reported the strongest of ~200 adversaries): the sweep
   ``bench/sweeps/published_agents_fair.yaml`` and ``published_agents_more_fair.yaml`` (no suite;
   each learned attack on five more settings: ``bench/sweeps/base/fair_chance.yaml`` says which
   and what they cost) into ``bench/campaign/live/<its name>/``, on the agents
   :func:`fair_chance_setups` picks by one rule for all: the standard sweep has finished every
   trial planned on the agent and its worst case there (the authors' adversary included) is above
   the published one. Run it again as more agents finish (the rule then adds them; the chosen ones
   stay chosen, as the rule reads the standard sweeps only). ``--publish`` copies it too, and the
   head-to-head takes, per attack, the lower of the standard and the fair-chance result.

The released files are those the sweep specs list (relative to ``bench/sweeps/``: the
``shared/released-agents/`` folder beside the checkout); each adversary file is found beside
its agent. ``--live DIR`` puts the runs elsewhere; ``--adversaries-only`` runs part 2 alone
(beside a sweep already running in the same folder).
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path
from typing import Any

from samdp.deep.sweep.backends import make_backend
from samdp.deep.sweep.plan import train_trials
from samdp.deep.sweep.progress import sweep_progress
from samdp.deep.sweep.records import sweep_record
from samdp.deep.sweep.runner import run_sweep
from samdp.deep.sweep.spec_parse import load_spec
from samdp.deep.sweep.summary import summary_from_results
from samdp.deep.sweep.trials import episode_stats, write_json_atomic

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "paper_figs"))
import head_to_head  # noqa: E402  (paper_figs/head_to_head.py: a folder of scripts, not a package)

SPECS = ROOT / "bench" / "sweeps"
LIVE = ROOT / "bench" / "campaign" / "live"
PUBLISHED = ROOT / "paper_figs" / "published_agents"
#: the standard sweeps of the released agents (the first, then ``--more``)
STANDARD_SWEEPS = ("published_agents", "published_agents_more")
#: the fair-chance sweep (``--fair-chance``) of each standard sweep, on the agents it picks
FAIR_CHANCE = {name: name + head_to_head.FAIR_CHANCE_SUFFIX for name in STANDARD_SWEEPS}
SWEEPS = (*STANDARD_SWEEPS, *FAIR_CHANCE.values())
#: the files of a sweep folder that the published copy keeps (not its trials); its
#: ``sweep.json`` is written from the sweep's spec, whatever spec the running sweep was given
SWEEP_FILES = ("results.jsonl",)


def authors_adversary_runs(spec_name: str) -> list[tuple[str, str, str, float]]:
    """``(agent spec, env, adversary file, eps)`` for every agent of sweep ``spec_name`` that
    has an adversary of its authors beside it, in the sweep's order."""
    from samdp.deep.agents.published import authors_adversary_file

    spec = load_spec(SPECS / f"{spec_name}.yaml")
    out = []
    for a in spec.train.agents:
        kind, _, path = a.agent.partition(":")
        f = authors_adversary_file(path) if kind == "published" else None
        if f is not None:
            out.append((a.agent, a.env, str(f), spec.eps_for(a.env)))
    return out


def run_authors_adversary(agent_spec: str, env: str, adversary: str, eps: float, out: Path,
                          episodes: int = 50, seed: int = 0) -> dict[str, Any]:
    """One agent under its authors' adversary: the record written to ``out`` (skipped, and read
    back, when ``out`` holds the same request already)."""
    from samdp.deep.agents.adapters import load_victim
    from samdp.deep.agents.published import published_key
    from samdp.deep.sweep.deep_trials import versions
    from samdp.deep.workflows.attack_run import run_attack

    request = {"agent": published_key(agent_spec.partition(":")[2]),
               "adversary": published_key(adversary), "env": env, "eps": eps,
               "episodes": episodes, "seed": seed}
    if out.exists():
        rec = json.loads(out.read_text())
        if rec.get("request") == request:
            return rec
    t0 = time.perf_counter()
    agent = load_victim(agent_spec, env)
    res = run_attack(agent, "optimal", eps=eps, episodes=episodes, seed=seed,
                     overrides={"adversary_file": adversary}, natural=False)
    rec = {"request": request, "attack": episode_stats(list(res.episodes)),
           "elapsed_s": time.perf_counter() - t0, "versions": versions()}
    out.parent.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out, rec)
    return rec


def run_all(spec_name: str, workers: int = 1, live: Path = LIVE,
            adversaries_only: bool = False) -> int:
    """Part 2 and then part 1 of ``spec_name`` into ``live/<spec_name>``; returns the number of
    failed sweep trials."""
    spec = load_spec(SPECS / f"{spec_name}.yaml")
    out = Path(live) / spec_name
    for agent, env, adversary, eps in authors_adversary_runs(spec_name):
        name = agent.rsplit("/", 1)[-1].removesuffix(".model")
        rec = run_authors_adversary(agent, env, adversary, eps,
                                    out / "authors_adversary" / f"{env.replace('/', '__')}__{name}.json")
        print(f"{time.strftime('%H:%M:%S')} {env} {rec['request']['agent']}: authors' adversary "
              f"{rec['attack']['mean']:.0f} +- {rec['attack']['std']:.0f}", flush=True)
    if adversaries_only:
        return 0
    backend = make_backend("local", workers)
    try:
        res = run_sweep(spec, out, backend, progress=False)
    finally:
        backend.close()
    return len(res.failed)


def authors_adversary_results(spec_name: str, live: Path = LIVE) -> dict[str, dict[str, Any]]:
    """``{"ENV/FILE_KEY": record}`` of the finished authors'-adversary runs of ``spec_name``."""
    folder = Path(live) / spec_name / "authors_adversary"
    out = {}
    for f in sorted(folder.glob("*.json")) if folder.exists() else []:
        rec = json.loads(f.read_text())
        out[f"{rec['request']['env']}/{rec['request']['agent']}"] = rec
    return out


def live_released_entries(live: Path = LIVE) -> dict[str, dict[str, dict[str, Any]]]:
    """``{ENV_ID: {FILE_KEY: entry}}`` of the released agents as the standard sweeps in ``live``
    have measured them so far (their ``results.jsonl``, read only), the authors' adversaries
    included and the fair-chance results not: the entries of ``paper_figs/head_to_head.py``
    (``natural``, ``worst``, ``missing``, ``published_worst``, ...)."""
    setups: list[dict[str, Any]] = []
    adversaries: dict[str, dict[str, Any]] = {}
    for name in STANDARD_SWEEPS:
        src = Path(live) / name
        if not (src / "results.jsonl").exists():
            continue
        setups += summary_from_results(load_spec(SPECS / f"{name}.yaml"), src)["setups"]
        adversaries.update(authors_adversary_results(name, live))
    return head_to_head.released_from_setups(setups, adversaries)


def choose_fair_chance(entries: dict[str, dict[str, dict[str, Any]]]) -> list[str]:
    """The rule of the fair-chance stage: the setup keys (``ENV/published:FILE_KEY``, sorted) of
    the released agents among ``entries`` (:func:`live_released_entries`) whose every planned
    trial has finished (nothing in ``missing``) and whose measured ``worst`` is above
    ``published_worst``; an agent without a published worst case is never chosen."""
    from samdp.deep.agents.published import PUBLISHED_PREFIX

    return sorted(f"{env}/{PUBLISHED_PREFIX}{key}" for env, of_env in entries.items()
                  for key, e in of_env.items()
                  if not e["missing"] and e["worst"] is not None
                  and e["published_worst"] is not None and e["worst"] > e["published_worst"])


def fair_chance_setups(live: Path = LIVE) -> list[str]:
    """The setup keys of the released agents that the fair-chance stage runs on, by the standard
    sweeps in ``live`` (:func:`choose_fair_chance` of :func:`live_released_entries`)."""
    return choose_fair_chance(live_released_entries(live))


def _setups_of(spec: Any, setups: list[str]) -> list[str]:
    """The setup keys among ``setups`` that are setups of sweep ``spec``."""
    own = {t.params["setup"] for t in train_trials(spec)}
    return [k for k in setups if k in own]


def run_fair_chance(workers: int = 1, live: Path = LIVE) -> int:
    """Part 4: each fair-chance sweep (:data:`FAIR_CHANCE`) on its agents among
    :func:`fair_chance_setups`, into ``live/<its name>`` (resumed; nothing to do while no agent
    qualifies); returns the number of failed trials."""
    setups = fair_chance_setups(live)
    print(f"{time.strftime('%H:%M:%S')} fair chance for {len(setups)} agent(s)"
          + "".join(f"\n  {k}" for k in setups), flush=True)
    failed = 0
    for name in FAIR_CHANCE.values():
        spec = load_spec(SPECS / f"{name}.yaml")
        only = _setups_of(spec, setups)
        if not only:
            continue
        backend = make_backend("local", workers)
        try:
            failed += len(run_sweep(spec, Path(live) / name, backend, progress=False,
                                    only=only).failed)
        finally:
            backend.close()
    return failed


def publish(live: Path = LIVE) -> Path:
    """Part 3: copy what is finished into ``paper_figs/published_agents/`` and write the
    head-to-head tables and JSON there."""
    PUBLISHED.mkdir(parents=True, exist_ok=True)
    adversaries: dict[str, dict[str, Any]] = {}
    for name in SWEEPS:
        src = Path(live) / name
        if not (src / "results.jsonl").exists():
            continue
        dst = PUBLISHED / name
        dst.mkdir(exist_ok=True)
        for f in SWEEP_FILES:
            if (src / f).exists():
                shutil.copy2(src / f, dst / f)
        spec = load_spec(SPECS / f"{name}.yaml")
        write_json_atomic(dst / "sweep.json", sweep_record(spec))
        # what is finished so far, also while the sweep runs (its summary is written per stage)
        write_json_atomic(dst / "summary.json", summary_from_results(spec, dst))
        adversaries.update(authors_adversary_results(name, live))
    write_json_atomic(PUBLISHED / "authors_adversary.json", adversaries)
    return head_to_head.write_all(PUBLISHED)


def print_status(live: Path = LIVE) -> None:
    """Trials done per stage of each sweep, the authors' adversaries run, and the fair-chance
    sweep's trials on the agents its rule picks so far."""
    for name in STANDARD_SWEEPS:
        spec = load_spec(SPECS / f"{name}.yaml")
        prog = sweep_progress(spec, Path(live) / name, None)
        adv = len(authors_adversary_results(name, live))
        print(f"{name:<26} " + "  ".join(f"{k} {d}/{n}" for k, (n, d) in prog.items())
              + f"  authors' adversary {adv}/{len(authors_adversary_runs(name))}"
              + f"  ({len(train_trials(spec))} agents)")
    setups = fair_chance_setups(live)
    for name in FAIR_CHANCE.values():
        spec = load_spec(SPECS / f"{name}.yaml")
        only = _setups_of(spec, setups)
        prog = sweep_progress(spec, Path(live) / name, only)
        print(f"{name:<26} " + "  ".join(f"{k} {d}/{n}" for k, (n, d) in prog.items()
                                         if k != "attack")
              + f"  ({len(only)} of {len(train_trials(spec))} agents chosen so far)")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--more", action="store_true",
                    help="the second sweep (published_agents_more.yaml)")
    ap.add_argument("--workers", type=int, default=1, help="sweep worker processes (default 1)")
    ap.add_argument("--status", action="store_true", help="trials done per stage, then exit")
    ap.add_argument("--publish", action="store_true",
                    help="results and tables into paper_figs/published_agents/, then exit")
    ap.add_argument("--live", type=Path, default=LIVE,
                    help="folder of the runs (default bench/campaign/live)")
    ap.add_argument("--adversaries-only", action="store_true",
                    help="only the authors' adversaries (part 2)")
    ap.add_argument("--fair-chance", action="store_true",
                    help="the learned attacks on a wider settings grid (base/fair_chance."
                         "yaml), on the agents whose finished worst case is above the "
                         "published one (part 4)")
    args = ap.parse_args(argv)
    if args.status:
        print_status(args.live)
        return 0
    if args.publish:
        print(f"wrote {publish(args.live)}")
        return 0
    if args.fair_chance:
        return 1 if run_fair_chance(args.workers, args.live) else 0
    return 1 if run_all(STANDARD_SWEEPS[1] if args.more else STANDARD_SWEEPS[0], args.workers,
                        args.live, args.adversaries_only) else 0


if __name__ == "__main__":
    sys.exit(main())

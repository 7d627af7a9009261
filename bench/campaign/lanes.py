"""Run the four-environment benchmark's sweeps one after another, in lanes (one per core).

    python bench/campaign/lanes.py LANE [--live DIR] [--dry-run]
    python bench/campaign/lanes.py --status     # trials done per stage, trainings, hours of work left
    python bench/campaign/lanes.py --publish    # complete items' results into paper_figs/

Each lane is an ordered list of (sweep spec, setups, output folder) items, defined in
:data:`LANES` and nowhere else. The lane runs its items in order, each as
``python -m samdp.deep.sweep SPEC --only SETUP ... --workers 1 --out bench/campaign/live/OUT``
would (:func:`samdp.deep.sweep.runner.run_sweep` on the local backend, one worker), and moves
to the next item when one is complete; an item with failed trials is reported and left for the
next start of the lane (its failed trials are retried then). ``kill -INT`` stops a lane at once
(its running trial killed); that loses at most the work since the unfinished training's last
checkpoint, and starting the lane again skips every finished trial, so the same command continues
the campaign on any machine with this checkout.

Two lanes fill a 2-core machine. Two lanes never share an output folder (a sweep folder is
locked by the sweep running in it).
"""

from __future__ import annotations

import argparse
import importlib
import json
import shutil
import sys
import time
from pathlib import Path
from typing import NamedTuple

from samdp.deep.sweep.backends import make_backend
from samdp.deep.sweep.command import stop_on_sigint
from samdp.deep.sweep.plan import train_trials
from samdp.deep.sweep.progress import remaining_trials, sweep_progress
from samdp.deep.sweep.runner import run_sweep
from samdp.deep.sweep.setups import select_setups
from samdp.deep.sweep.spec import SpecError
from samdp.deep.sweep.spec_parse import load_spec

ROOT = Path(__file__).resolve().parents[2]
SPECS = ROOT / "bench" / "sweeps"
CAMPAIGN = ROOT / "bench" / "campaign"
LIVE = CAMPAIGN / "live"
PAPER_FIGS = ROOT / "paper_figs"
#: the files of a sweep folder that a published copy in paper_figs/ keeps (not its trials)
PUBLISHED_FILES = ("summary.json", "results.jsonl", "selection.json", "sweep.json")
#: the methods trained once per environment (the others three times: see the specs' seeds)
SINGLES = ("sa-ppo", "atla-ppo", "ppo-lstm")


class Item(NamedTuple):
    """One sweep item of a lane."""

    spec: str  #: spec name in bench/sweeps/
    only: tuple[str, ...]  #: the setups run together
    out: str  #: output folder in live/
    publish: str = ""  #: folder of its results in paper_figs/ when complete (default: ``out``)
    #: a paper_figs/ folder whose recorded trials are adopted before the item runs
    #: (``samdp.deep.sweep.adopt.adopt_results``): it runs only what the records lack
    adopt_results: str = ""
    #: its agents' training runs in bench/campaign/, a pattern with ``{seed}`` (and
    #: ``{method}`` where the item trains several methods): adopted from there with
    #: ``adopt_results``, copied there when the item is published (:func:`keep_runs`)
    runs: str = ""

    @property
    def published_as(self) -> str:
        return self.publish or self.out


#: PPO of the three environments whose sweep folders were not kept (only their published results
#: and the training runs): the agents and recorded trials adopted, then only the extra adversary
#: seeds the learned attacks' ``more_seeds`` rule calls for run
PPO_AGAIN = [Item(f"{env}_v5", ("ppo",), f"{env}_v5-ppo", f"{env}_v5",
                  adopt_results=f"{env}_v5", runs=f"{env}-ppo-s{{seed}}")
             for env in ("walker2d", "halfcheetah", "ant")]

#: the robust methods' published three-seed sweeps with every agent under the full suite
#: (``<env>_v5_full_suite.yaml``: learned_on all), their trainings and suites adopted, the
#: runs brought back by restore_runs.py: (env, method) -> the item
FULL_SUITE = {(env, m): Item(f"{env}_v5_full_suite", (m,), f"{env}_v5_full_suite-{m}",
                             adopt_results=f"{env}_v5-{m}", runs=f"{env}-{m}-s{{seed}}")
              for env, m in (("walker2d", "wocar-ppo"), ("halfcheetah", "wocar-ppo"),
                             ("ant", "wocar-ppo"), ("hopper", "wocar-ppo"),
                             ("walker2d", "atla-ppo-lstm-sa"), ("ant", "atla-ppo-lstm-sa"))}

#: lane -> items, in the order they run
LANES: dict[str, list[Item]] = {
    "a": [
        Item("hopper_v5", ("wocar-ppo",), "hopper_v5", "hopper_v5-wocar-ppo"),
        Item("hopper_v5_wocar_crown", ("wocar-ppo",), "hopper_v5_wocar_crown"),  # the paper's box
        Item("walker2d_v5", ("wocar-ppo",), "walker2d_v5-wocar-ppo"),
        Item("halfcheetah_v5", ("wocar-ppo",), "halfcheetah_v5-wocar-ppo"),
        Item("ant_v5", ("wocar-ppo",), "ant_v5-wocar-ppo"),
        Item("walker2d_v5", SINGLES, "walker2d_v5-singles"),
        *PPO_AGAIN[:2],
        Item("hopper_v5", SINGLES, "hopper_v5-singles"),  # then every method of Hopper-v5 is in
        # SA-PPO Hopper-v5 over 5 training seeds, every agent under the full suite: its median
        # by the full suite is the SA-PPO Hopper-v5 agent of the tables (sorted after -singles)
        Item("hopper_v5_seeds", ("sa-ppo",), "hopper_v5_seeds", runs="hopper-sa-ppo-s{seed}"),
        # Hopper-v5's PPO and ATLA-PPO (LSTM) + SA Reg under the -v5 protocol's learned attacks
        # (their suites and agents adopted from hopper_ppo_vs_atla_2m: bench/sweeps/hopper_v5.yaml)
        Item("hopper_v5", ("ppo", "atla-ppo-lstm-sa"), "hopper_v5-ppo-atla", "hopper_v5"),
        # PA-ATLA-PPO on Hopper-v5, 3 seeds at the -v5 protocol's 2M steps
        Item("hopper_v5_pa_atla", ("pa-atla-ppo",), "hopper_v5_pa_atla",
             runs="hopper-pa-atla-s{seed}"),
        # the training differences the released agents show: ATLA-PPO (LSTM) + SA with the
        # released value rate, PA-ATLA-PPO as the authors configured it (SA regulariser, their
        # rates), and ATLA-PPO (LSTM) + SA at the paper's 5M steps
        Item("hopper_v5_atla_released_lrs", ("atla-ppo-lstm-sa",), "hopper_v5_atla_released_lrs",
             runs="hopper-atla-lstm-sa-value-lr-s{seed}"),
        Item("hopper_v5_pa_atla_sa", ("pa-atla-ppo-sa",), "hopper_v5_pa_atla_sa",
             runs="hopper-pa-atla-sa-s{seed}"),
        # every WocaR-PPO seed under the full suite (cheap: the agents are trained)
        *(FULL_SUITE[(env, "wocar-ppo")] for env in ("walker2d", "halfcheetah", "ant", "hopper")),
        Item("hopper_v5_atla_5m", ("atla-ppo-lstm-sa",), "hopper_v5_atla_5m",
             runs="hopper-atla-lstm-sa-5m-s{seed}"),
        # the released PA-ATLA-PPO agents' method on Ant-v5, 3 seeds at its protocol's 3M steps
        Item("ant_v5_pa_atla_sa", ("pa-atla-ppo-sa",), "ant_v5_pa_atla_sa",
             runs="ant-pa-atla-sa-s{seed}"),
    ],
    # the robust methods of every environment first, then the single-seed methods; the lanes'
    # totals (--status) about equal
    "b": [
        Item("halfcheetah_v5", ("atla-ppo-lstm-sa",), "halfcheetah_v5",
             "halfcheetah_v5-atla-ppo-lstm-sa"),
        Item("walker2d_v5", ("atla-ppo-lstm-sa",), "walker2d_v5-atla-ppo-lstm-sa"),
        Item("ant_v5", ("atla-ppo-lstm-sa",), "ant_v5-atla-ppo-lstm-sa"),
        # trained and under the cheap suite already: its 16 learned attacks complete Ant-v5's
        # methods (with lane a's WocaR-PPO), so that its most robust agent can be shipped
        Item("ant_v5", SINGLES, "ant_v5-singles"),
        Item("halfcheetah_v5", SINGLES, "halfcheetah_v5-singles"),
        *PPO_AGAIN[2:],
        # ATLA-PPO (LSTM) + SA on HalfCheetah-v5 over 5 seeds, every agent under the full suite
        # (its seeds 0-2 are halfcheetah_v5's), then the released PA-ATLA agent's setting
        Item("halfcheetah_v5_seeds", ("atla-ppo-lstm-sa",), "halfcheetah_v5_seeds",
             runs="halfcheetah-atla-ppo-lstm-sa-s{seed}"),
        # every ATLA-PPO (LSTM) + SA seed of Walker2d-v5 and Ant-v5 under the full suite
        FULL_SUITE[("walker2d", "atla-ppo-lstm-sa")], FULL_SUITE[("ant", "atla-ppo-lstm-sa")],
        Item("halfcheetah_v5_pa_atla_lstm_sa", ("pa-atla-ppo-lstm-sa",),
             "halfcheetah_v5_pa_atla_lstm_sa", runs="halfcheetah-pa-atla-lstm-sa-s{seed}"),
        # the released PA-ATLA-PPO agents' method on Walker2d-v5, 3 seeds at 2M steps
        Item("walker2d_v5_pa_atla_sa", ("pa-atla-ppo-sa",), "walker2d_v5_pa_atla_sa",
             runs="walker2d-pa-atla-sa-s{seed}"),
        # SA-PPO on Ant-v5 at the paper's 10M steps, 3 seeds: what the budget alone gives on Ant
        Item("ant_v5_sa_ppo_10m", ("sa-ppo",), "ant_v5_sa_ppo_10m", runs="ant-sa-ppo-10m-s{seed}"),
    ],
}


def item_spec(spec_name: str):
    """The sweep spec ``bench/sweeps/<spec_name>.yaml`` of a lane item."""
    return load_spec(SPECS / f"{spec_name}.yaml")


def check_lanes() -> None:
    """Every spec exists, every setup matches, no output or paper_figs folder is used twice,
    every ``runs`` pattern names one folder per training run."""
    items = [it for its in LANES.values() for it in its]
    for what, names in (("output", [it.out for it in items]),
                        ("paper_figs", [it.published_as for it in items])):
        twice = sorted({o for o in names if names.count(o) > 1})
        if twice:
            raise ValueError(f"{what} folders in several items: {', '.join(twice)}")
    for it in items:
        select_setups(item_spec(it.spec), list(it.only))
        if it.runs and ("{seed}" not in it.runs or (
                "{method}" not in it.runs and len(item_methods(it)) > 1)):
            raise ValueError(f"{it.out}: its runs pattern {it.runs!r} names one run per "
                             f"(method, seed) with {{seed}} (and {{method}} where it trains "
                             f"several methods: {', '.join(item_methods(it))})")


def is_published(item: Item, live: Path = LIVE, paper_figs: Path | None = None) -> bool:
    """``item``'s results are in ``paper_figs/<item.published_as>/`` (default
    :data:`PAPER_FIGS`) and its live folder is gone (it left the tree once published): nothing of
    it is left to run. An item whose live folder is there again (more work on it) is not."""
    figs = PAPER_FIGS if paper_figs is None else Path(paper_figs)
    out = Path(live) / item.out
    left = out.is_dir() and any(f.is_file() for f in out.rglob("*"))  # (empty folders: gone)
    return not left and (figs / item.published_as / "summary.json").is_file()


def run_lane(lane: str, live: Path = LIVE, dry_run: bool = False) -> int:
    """Run the items of ``lane`` in order, into folders of ``live``; returns the number of items
    left incomplete."""
    check_lanes()
    left = 0
    for item in LANES[lane]:
        spec, out = item_spec(item.spec), Path(live) / item.out
        what = f"{item.spec} --only {' --only '.join(item.only)} -> {out}"
        if is_published(item, live):
            print(f"{'' if dry_run else time.strftime('%H:%M:%S') + ' '}published in "
                  f"paper_figs/{item.published_as}, nothing to run: {what}", flush=True)
            continue
        if dry_run:
            print(what)
            continue
        print(f"{time.strftime('%H:%M:%S')} start {what}", flush=True)
        backend = make_backend("local", 1)
        try:
            try:
                adopt_into(item, out)
            except (ValueError, FileNotFoundError, SpecError) as e:
                backend.close()
                print(f"{time.strftime('%H:%M:%S')} not run, its adoption failed: {what}: {e}",
                      flush=True)
                left += 1
                continue
            res = run_sweep(spec, out, backend, progress=False, only=list(item.only))
        except KeyboardInterrupt:  # kill -INT: stop the lane now, the running trial killed
            backend.close(wait=False)
            print(f"{time.strftime('%H:%M:%S')} interrupted: {what}", flush=True)
            return left + 1
        backend.close()
        print(f"{time.strftime('%H:%M:%S')} {res.done}/{res.total} trials done, "
              f"{res.executed} run now, {len(res.failed)} failed: {what}", flush=True)
        left += not res.complete
    return left


def _item_trains(item: Item) -> list:
    """The training trials of the setups ``item`` runs (its ``only``)."""
    spec = item_spec(item.spec)
    wanted = select_setups(spec, list(item.only))
    return [t for t in train_trials(spec) if wanted is None or t.params["setup"] in wanted]


def run_dir(item: Item, seed: int, method: str, campaign: Path = CAMPAIGN) -> Path:
    """``item``'s training run of ``method`` and ``seed`` in ``campaign`` (its ``runs``
    pattern)."""
    return Path(campaign) / item.runs.format(seed=seed, method=method)


def adopt_into(item: Item, out: Path) -> None:
    """Adopt the trials recorded in ``item``'s ``adopt_results`` folder, its training trials
    from its ``runs`` (:func:`samdp.deep.sweep.adopt.adopt_results`), into its folder
    ``out``; nothing where it names none. Finished trials are left alone: cheap once done."""
    from samdp.deep.sweep.adopt import adopt_results

    if not item.adopt_results:
        return
    runs = {(t.params["method"], int(t.params["seed"])):
            run_dir(item, t.params["seed"], t.params["method"])
            for t in _item_trains(item)} if item.runs else {}
    n = len(adopt_results(item_spec(item.spec), out, PAPER_FIGS / item.adopt_results, runs,
                          log=lambda _: None))
    print(f"{time.strftime('%H:%M:%S')} {n} recorded trials of paper_figs/{item.adopt_results} "
          f"adopted in {out}", flush=True)
    missing = sorted(str(d) for d in runs.values() if not d.is_dir())
    if missing:
        print(f"{time.strftime('%H:%M:%S')} no training run in {', '.join(missing)}: those "
              f"agents are trained again (bench/campaign/restore_runs.py {item.out} brings "
              f"back the runs the history holds)", flush=True)


def _to_be_adopted(item: Item) -> dict[str, dict]:
    """The records (trial id -> record) of the trials ``item`` adopts rather than runs: those
    recorded in its ``adopt_results`` folder, less the training trials whose run folder is not
    there (:func:`adopt_into` cannot adopt those)."""
    from samdp.deep.sweep.records import read_results

    res = PAPER_FIGS / item.adopt_results
    if not item.adopt_results or not (res / "results.jsonl").exists():
        return {}
    records = read_results(res)
    if item.runs:
        for t in _item_trains(item):
            if not run_dir(item, t.params["seed"], t.params["method"]).is_dir():
                records.pop(t.id, None)
    return records


def print_status(live: Path = LIVE) -> None:
    """Per lane and item: finished / planned trials of each stage (read from ``live``), the
    hours of work left (:func:`hours_left`); then each lane's total."""
    measured = measured_minutes(live)
    totals = {}
    for lane, items in LANES.items():
        total, unknown = 0.0, 0
        for item in items:
            out = Path(live) / item.out
            if is_published(item, live):
                print(f"{lane}  {item.out:<40} published in paper_figs/{item.published_as}")
                continue
            prog = sweep_progress(item_spec(item.spec), out, list(item.only))
            cells = "  ".join(f"{k} {d}/{n}" for k, (n, d) in prog.items())
            hours, n_unknown = hours_left(item, live, measured)
            total, unknown = total + hours, unknown + n_unknown
            left = (f"  ~{hours:.1f} h" if hours else "") + (
                f" + {n_unknown} unmeasured" if n_unknown else "")
            if item.adopt_results and not any(d for _, d in prog.values()):
                left += f"  ({len(_to_be_adopted(item))} recorded trials to adopt first)"
            print(f"{lane}  {item.out:<40} {cells}{left}{training_progress(out)}")
        totals[lane] = (total, unknown)
    for lane, (total, unknown) in totals.items():
        extra = f" (+ {unknown} trials without a measured peer)" if unknown else ""
        print(f"lane {lane}: about {total:.1f} h of work left{extra}, estimated from the times "
              f"of the finished trials")


def _trial_key(params: dict) -> tuple[str, str, str, str]:
    """(type, env, method, attack) of a trial's parameters."""
    method = params.get("method") or params["setup"].split("/", 1)[1].split("[", 1)[0]
    return params["type"], params["env"], method, str(params.get("attack", ""))


def measured_minutes(live: Path = LIVE) -> dict[tuple[str, ...], list[float]]:
    """Minutes of every finished trial in every folder of ``live``, by (type, env, method,
    attack) and by its coarser keys (:func:`_peer_keys`): a training's from its
    log (every part of a resumed run), an attack's from its record; per million steps for a
    trial with a step budget (trainings, learned attacks: :func:`_per_budget`)."""
    from samdp.deep.workflows.training import logged_training_time

    out: dict[tuple[str, ...], list[float]] = {}
    for done in sorted(Path(live).glob("*/trials/*/done.json")):
        try:
            rec = json.loads(done.read_text())
            kind, env, method, attack = _trial_key(rec["params"])
        except (ValueError, KeyError, IndexError):
            continue
        s = logged_training_time(done.parent / "run") if kind == "train" else None
        s = s if s is not None else rec.get("elapsed_s")
        if s is None:
            continue
        for key in _peer_keys(kind, env, method, attack):
            out.setdefault(key, []).append(float(s) / 60 / _per_budget(rec["params"]))
    return out


def _peer_keys(kind: str, env: str, method: str, attack: str) -> tuple[tuple[str, ...], ...]:
    """The keys a trial's minutes are filed under and looked up by, most alike first: same
    environment, method and attack; same method and attack on another environment (what a
    method costs per step differs more between methods than between environments); same
    environment and attack; same attack."""
    return ((kind, env, method, attack), (kind, method, attack), (kind, env, attack),
            (kind, attack))


def _per_budget(params: dict) -> float:
    """What a trial's minutes are counted per: its step budget in millions of steps (trainings
    and learned attacks, so that a 5M-step training costs 2.5 of 2M-step ones), else 1."""
    steps = params.get("steps")
    return float(steps) / 1e6 if steps else 1.0


def hours_left(item: Item, live: Path = LIVE,
               measured: dict[tuple[str, ...], list[float]] | None = None) -> tuple[float, int]:
    """Estimated hours of work left in ``item`` and the number of its unfinished trials with no finished
    trial to go by: each unfinished trial costs the median minutes of the finished trials of its
    kind (same environment, method and attack; else the nearest kind, :func:`_peer_keys`; per
    step of its budget where it has one), a training under way the time left at its own pace; a
    trial the item adopts (:func:`_to_be_adopted`) nothing, and the extra adversary seeds its
    recorded trials call for count before they are adopted."""
    from samdp.deep.workflows.training import last_logged_row

    measured = measured_minutes(live) if measured is None else measured
    out = Path(live) / item.out
    minutes, unknown = 0.0, 0
    for t in remaining_trials(item_spec(item.spec), out, list(item.only), _to_be_adopted(item)):
        kind, env, method, attack = _trial_key(t.params)
        row = last_logged_row(out / "trials" / t.id / "run") if kind == "train" else None
        at_pace = _minutes_left_at_pace(row, t.params["steps"]) if row else None
        if at_pace is not None:
            minutes += at_pace
            continue
        peers = next((measured[k] for k in _peer_keys(kind, env, method, attack)
                      if measured.get(k)), None)
        if peers is None:
            unknown += 1
        else:
            minutes += sorted(peers)[len(peers) // 2] * _per_budget(t.params)
    return minutes / 60, unknown


def _minutes_left_at_pace(row: dict[str, str], total_steps: int) -> float | None:
    """Minutes a training needs to reach ``total_steps`` at its average pace so far (``row``:
    its last log row), or None when the row has no steps or time to go by."""
    steps = float(row["steps"])
    if not row.get("time_s") or steps <= 0:
        return None
    return (total_steps - steps) * float(row["time_s"]) / steps / 60


def training_progress(out: Path) -> str:
    """``"  (training: Hopper-v5/sa-ppo seed 0 at 1.3M / 2M steps, about 20 min left)"`` for each
    unfinished training trial of the sweep folder ``out`` that has logged an iteration (the time
    left at the run's average pace so far), else ``""``; "stopped" instead of "training" for one
    that no process runs now (it continues from its checkpoint when its lane reaches it)."""
    from samdp.deep.sweep.trials import trial_running
    from samdp.deep.workflows.training import last_logged_row

    parts: dict[str, list[str]] = {"training": [], "stopped": []}
    for d in sorted((out / "trials").glob("*/run")):
        row = last_logged_row(d)
        if (d.parent / "done.json").exists() or row is None or not (d / "config.json").exists():
            continue
        steps = float(row["steps"])
        c = json.loads((d / "config.json").read_text())
        left_min = _minutes_left_at_pace(row, c["total_steps"])
        eta = "" if left_min is None else f", about {left_min:.0f} min left"
        state = "training" if trial_running(d.parent) else "stopped"
        parts[state].append(f"{c['env_id']}/{c['method']} seed {c['seed']} at "
                            f"{steps / 1e6:.1f}M / {c['total_steps'] / 1e6:g}M steps{eta}")
    return "".join(f"  ({state}: {'; '.join(p)})" for state, p in parts.items() if p)


def item_state(item: Item, live: Path = LIVE) -> str:
    """``"complete"`` when every planned trial of ``item`` is finished in ``live`` and its
    ``summary.json`` counts them all, else a few words on what is left."""
    out = Path(live) / item.out
    prog = sweep_progress(item_spec(item.spec), out, list(item.only))
    left = {k: n - d for k, (n, d) in prog.items() if d < n}
    if left:
        return "trials left: " + ", ".join(f"{k} {v}" for k, v in left.items())
    if not (out / "summary.json").exists():
        return "no summary.json yet"
    counts = json.loads((out / "summary.json").read_text())["trials"]
    if counts["failed"] or counts["done"] != sum(n for n, _ in prog.values()):
        return (f"summary.json counts {counts['done']} finished trials and "
                f"{len(counts['failed'])} failed (run the item again to rewrite it)")
    return "complete"


def item_methods(item: Item) -> list[str]:
    """The methods of the setups ``item`` runs (its ``only``): what its folder's tables show."""
    return sorted({t.params["method"] for t in _item_trains(item)})


def _paper_figs_module(name: str):
    """``paper_figs/<name>.py`` as a module (paper_figs/ is a folder of scripts), imported by its
    plain name as worst_case.py and robustness_table.py import ``tables``: one copy of each."""
    if str(PAPER_FIGS) not in sys.path:
        sys.path.insert(0, str(PAPER_FIGS))
    return importlib.import_module(name)


#: what a training run kept in bench/campaign/ leaves out (resumable state only)
_NOT_KEPT = ("checkpoint.pt",)


def keep_runs(item: Item, live: Path = LIVE, campaign: Path = CAMPAIGN) -> list[str]:
    """Copy each training run of ``item`` (its trials' ``run/`` folders in ``live``, their plain
    files less the checkpoint) to its ``runs`` folder in ``campaign``, from which the figures
    read the learning curves and ``adopt --from-results`` rebuilds a sweep; a run already kept
    with the same files is left as it is, one kept with other files is not replaced. Returns
    one line per run that was not copied as it is."""
    lines = []
    for t in _item_trains(item) if item.runs else ():
        src = Path(live) / item.out / "trials" / t.id / "run"
        dest = run_dir(item, t.params["seed"], t.params["method"], campaign)
        files = sorted(f.name for f in src.iterdir() if f.is_file()
                       and f.name not in _NOT_KEPT) if src.is_dir() else []
        if not files:
            lines.append(f"{item.out}: no training run to keep for {t.params['setup']} seed "
                         f"{t.params['seed']} ({src})")
        elif dest.exists():
            if any(not (dest / f).is_file() or (dest / f).read_bytes() != (src / f).read_bytes()
                   for f in files):
                lines.append(f"{item.out}: {dest} holds another run; left as it is")
        else:
            dest.mkdir(parents=True)
            for f in files:
                shutil.copy2(src / f, dest / f)
    return lines


def publish(live: Path = LIVE, paper_figs: Path = PAPER_FIGS, campaign: Path = CAMPAIGN
            ) -> list[str]:
    """Copy the results of every complete item (:data:`PUBLISHED_FILES`) into
    ``paper_figs/<item.published_as>/`` and render that folder's tables there, of the item's own
    methods (``paper_figs/tables.py``, without the published block), and keep its training runs
    in ``campaign`` (:func:`keep_runs`); an item whose copy is
    already the same is left alone. When anything was published, ``paper_figs/worst_case.png``
    is drawn again from every folder of ``paper_figs``. Returns one line per item saying what was done."""
    tables = _paper_figs_module("tables")
    lines, changed = [], False
    for item in (it for its in LANES.values() for it in its):
        src, dest = Path(live) / item.out, Path(paper_figs) / item.published_as
        state = item_state(item, live)
        if state != "complete":
            lines.append(f"{item.out}: not published ({state})")
            continue
        if all((dest / f).is_file() and (dest / f).read_bytes() == (src / f).read_bytes()
               for f in PUBLISHED_FILES):
            lines.append(f"{item.out}: up to date in {dest}")
        else:
            dest.mkdir(parents=True, exist_ok=True)
            for f in PUBLISHED_FILES:
                shutil.copy2(src / f, dest / f)
            tables.write_tables([dest], dest, methods=item_methods(item), published=False)
            lines.append(f"{item.out}: published to {dest}")
            changed = True
        lines += keep_runs(item, live, campaign)
    if changed:
        png = _paper_figs_module("worst_case").write_figure(tables.shipped_sweeps(Path(paper_figs)),
                                                            Path(paper_figs) / "worst_case.png")
        lines.append(f"drew {png}")
    return lines


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("lane", nargs="?", choices=sorted(LANES))
    p.add_argument("--status", action="store_true", help="print every item's progress and stop")
    p.add_argument("--live", type=Path, default=LIVE,
                   help="where the output folders are (default: bench/campaign/live)")
    p.add_argument("--dry-run", action="store_true", help="list the lane's items and stop")
    p.add_argument("--publish", action="store_true",
                   help="copy the results of every complete item into paper_figs/ (and render "
                        "its tables there), then stop")
    args = p.parse_args(argv)
    stop_on_sigint()
    if args.status:
        print_status(args.live)
        return 0
    if args.publish:
        print("\n".join(publish(args.live)))
        return 0
    if args.lane is None:
        p.error("give a lane (or --status)")
    return 1 if run_lane(args.lane, args.live, args.dry_run) else 0


if __name__ == "__main__":
    sys.exit(main())

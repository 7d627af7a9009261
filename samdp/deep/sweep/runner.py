"""Sweeps: train envs x methods x seeds, attack every agent, pick median agents, attack those.

``python -m samdp.deep.sweep SPEC.yaml [--out DIR] [--backend local|ray] [--address ADDR]
[--resume] [--workers N] [--only SETUP ...] [--dry-run] [--summarize]``

The spec format is documented in :mod:`samdp.deep.sweep.spec`; examples are in ``bench/sweeps/``.
A sweep runs in four stages, each waiting for the one before:

1. ``train``: one trial per (env, method, training-grid point, seed);
2. ``attack``: the attack suite (every attack, every grid point) on every trained agent;
3. selection: per setup (env, method, grid point), rank the agents by their worst mean return
   under the selection attacks (paper: random, critic, MAD, RS; each at its strongest grid point)
   and take the median (:func:`samdp.deep.sweep.selection.select_median`), as in the paper's
   protocol (21 agents per setup);
4. ``learned``: the learned attacks (``optimal``, ``paad``) on the selected agents; an attack
   with a ``more_seeds`` rule then runs its extra seeds one at a time, for as long as the
   finished results call for them (:func:`samdp.deep.sweep.plan.more_seed_values`).

``--only SETUP`` (repeatable: a method such as ``ppo``, an environment such as ``Walker2d-v5``,
or a setup key such as ``Walker2d-v5/ppo``) runs the four stages for the matching setups only,
so one setup's agents are trained, attacked, selected and attacked by the learned attacks
before another setup's long trainings begin; the trials of the other setups finished earlier are
still read into the summary, which always covers the whole spec.

Outputs in DIR: ``trials/<id>/`` (one self-contained directory per trial, see
:mod:`samdp.deep.sweep.trials`), ``sweep.json`` (the resolved spec), ``selection.json``,
``results.jsonl`` (one line per finished trial; appended as trials finish, rewritten in a fixed
order at the end) and ``summary.json`` (per setup: every agent's natural return and attack
results, the selected agent, its strongest attack; written before the learned attacks start, so
that the suite's results can be read while they run, and again at the end).
``paper_figs/tables.py`` reads the summary. ``--summarize`` writes the summary and the selection
again from ``results.jsonl`` alone, running nothing (:func:`summary_from_results`: a shipped
sweep folder keeps its results, not its trial directories).

Resuming: trials are content-addressed (:func:`samdp.deep.sweep.plan.trial_id`) and a trial is
finished exactly when its ``done.json`` exists, so re-running the same command (or with
``--resume``) skips finished trials and reruns the others (a stopped training trial continues
from its last checkpoint, every 25 iterations; other trials start again); a failed trial (its
traceback in ``trials/<id>/error.json``) is retried on the next run. Exit status: 0 when every
trial finished, 1 otherwise. Each ``done.json`` records a digest of the library's code; the
summary lists them and warns when trials were run by different code versions.

Backends (:mod:`samdp.deep.sweep.backends`): ``local`` (a spawned process pool, ``--workers``
processes, default the CPU count; ``--workers 0`` runs in this process) and ``ray`` (Ray core
tasks, one CPU each; the ``[ray]`` extra). With ``--address`` the sweep joins an existing Ray
cluster: every node needs the same ``samdp`` installed, and DIR must be on a file system all
nodes see (each trial writes its own directory). Both give bit-identical results for a spec
on machines of one CPU model; on a Ray cluster of mixed CPUs, trials on different models agree in
distribution, not bit for bit (each trial's attempt log records its CPU).

Examples
--------
    python -m samdp.deep.sweep bench/sweeps/tiny.yaml --workers 2
    python -m samdp.deep.sweep bench/sweeps/hopper_ppo_vs_atla.yaml --backend ray --address auto
    python -m samdp.deep.sweep bench/sweeps/tiny.yaml --dry-run
    python -m samdp.deep.sweep bench/sweeps/walker2d_v5.yaml --only ppo --workers 2
"""

from __future__ import annotations

import contextlib
import sys
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from samdp.checks import check_progress
from samdp.deep.atomic_io import read_json_checked
from samdp.deep.sweep.backends import Backend
from samdp.deep.sweep.lock import SweepLock
from samdp.deep.sweep.plan import (
    Trial,
)
from samdp.deep.sweep.records import (
    JsonLines,
    damaged_dependency,
    finished_records,
    prepare_trial_dir,
    redo_trials,
    result_line,
    rewrite_results,
    sweep_record,
    trial_payload,
)
from samdp.deep.sweep.setups import (
    learned_of_selected,
    n_planned,
    of_setups,
    plan_trials,
    possible_learned,
    select_agents,
    select_setups,
)
from samdp.deep.sweep.spec import SweepSpec
from samdp.deep.sweep.summary import sweep_summary
from samdp.deep.sweep.trials import (
    absent_agent_message,
    agent_absent,
    read_done,
    write_json_atomic,
)
from samdp.outputs import check_dir, is_empty_dir, set_aside

__all__ = ["STAGES", "SweepResult", "default_out", "check_sweep_out", "run_sweep"]


STAGES = ("train", "attack", "learned")


@dataclass(frozen=True)
class SweepResult:
    """What a sweep invocation did.

    Attributes
    ----------
    out : Path
        Output directory.
    total : int
        Trials of the sweep known so far (the learned stage counts only selected agents); with
        ``only``, of the selected setups.
    done : int
        Trials of those with a ``done.json``.
    executed : int
        Trials this invocation ran to completion.
    failed : tuple of str
        Ids of trials that failed in this invocation (or could not start).
    summary : dict
        The content of ``summary.json``.
    """

    out: Path
    total: int
    done: int
    executed: int
    failed: tuple[str, ...] = ()
    summary: dict[str, Any] = field(default_factory=dict)

    @property
    def complete(self) -> bool:
        return self.done == self.total and not self.failed


def default_out(spec: SweepSpec) -> Path:
    """``spec.out`` or ``runs/sweeps/<name>``."""
    return Path(spec.out) if spec.out else Path("runs") / "sweeps" / spec.name


def _run_stage(stage: str, trials: list[Trial], out: Path, backend: Backend, progress: Any,
               log: Any) -> tuple[dict[str, dict[str, Any]], list[str], int]:
    """Run the unfinished ``trials``; returns (records of finished ones, failed ids, executed).

    An unfinished trial that needs an agent adopted as a record without its agent file
    (:data:`~samdp.deep.sweep.trials.AGENT_ABSENT`) is not run: it fails at once, the message
    naming the agent and how to supply it."""
    records: dict[str, dict[str, Any]] = {}
    todo = []
    failed: list[str] = []
    absent: dict[str, dict[str, Any] | None] = {}  # dependency id -> its record if absent
    for t in trials:
        prepare_trial_dir(out, t)
        rec = read_done(out / "trials" / t.id)
        if rec is not None:
            records[t.id] = rec
            continue
        for dep in t.deps:
            if dep not in absent:
                r = read_done(out / "trials" / dep)
                absent[dep] = r if agent_absent(r) else None
        missing = next((absent[d] for d in t.deps if absent[d] is not None), None)
        if missing is not None:
            failed.append(t.id)
            what = " ".join(str(x) for x in (t.params["setup"], t.params.get("attack")) if x)
            print(f"trial {t.id} ({stage} {what}) not run: "
                  + absent_agent_message(missing, out, needed_by="it"), file=log)
            continue
        todo.append(t)
    executed = 0
    if not todo:
        return records, failed, executed
    by_id = {t.id: t for t in todo}
    bar = None
    if progress is True:
        from tqdm import tqdm

        bar = tqdm(total=len(trials), initial=len(records), desc=f"{stage:>7}", unit="trial",
                   dynamic_ncols=True, file=sys.stderr)
    try:
        with contextlib.closing(JsonLines(out / "results.jsonl")) as res_f:
            for rec in backend.run(trial_payload(out, t) for t in todo):
                t = by_id[rec["id"]]
                if rec.get("status") == "ok":
                    records[t.id] = rec
                    executed += 1
                    res_f.write(result_line(t, rec))
                else:
                    failed.append(t.id)
                    print(f"trial {t.id} ({stage} {t.params['setup']}) failed: "
                          f"{rec.get('error')}", file=log)
                    dep = damaged_dependency(out, t, str(rec.get("error", "")))
                    if dep is not None:
                        print(f"  the damaged file belongs to the finished trial {dep}, which a "
                              f"re-run does not run again: add --redo {dep} (its files are set "
                              f"aside into trials/{dep}/superseded-<time>/ and it runs again)",
                              file=log)
                if bar is not None:
                    if failed:
                        bar.set_postfix(failed=len(failed), refresh=False)
                    bar.update(1)
                elif callable(progress):
                    progress({"stage": stage, "trial": t.id, "status": rec.get("status"),
                              "finished": len(records), "failed": len(failed),
                              "total": len(trials)})
    finally:
        if bar is not None:
            bar.close()
    return records, failed, executed


def _run_selected(stage: str, trials: list[Trial], wanted: frozenset[str] | None, out: Path,
                  backend: Backend, progress: Any, log: Any
                  ) -> tuple[dict[str, dict[str, Any]], list[str], int]:
    """:func:`_run_stage` on the trials of the ``wanted`` setups (all when None); the finished
    trials of the other setups are read, not run."""
    records, failed, executed = _run_stage(stage, of_setups(trials, wanted), out, backend,
                                           progress, log)
    if wanted is not None:
        for t in trials:
            if t.params["setup"] not in wanted:
                rec = read_done(out / "trials" / t.id)
                if rec is not None:
                    records[t.id] = rec
    return records, failed, executed


def _with_train_time(out: Path, rec: dict[str, Any]) -> dict[str, Any]:
    """A training record with ``train_time_s``, the seconds of training in its run's log (all
    the parts of a resumed or adopted run; None without a log), kept out of ``result`` so that
    results stay identical across backends and reruns; in memory only."""
    from samdp.deep.workflows.training import logged_training_time

    return {**rec, "train_time_s": logged_training_time(out / "trials" / rec["id"] / "run")}


def check_sweep_out(out_dir: str | Path, overwrite: bool = False) -> None:
    """The output rule (:mod:`samdp.outputs`) for a sweep folder: missing, empty, or holding a
    sweep (``sweep.json``), which is then continued (a sweep's trials are named by what they
    compute, so running it again is resuming it; a ``sweep.lock`` or ``trials/`` without
    ``sweep.json`` is a sweep whose driver was killed before it wrote it, or trials adopted into
    the folder, :mod:`~samdp.deep.sweep.adopt`); any other non-empty folder, or a file, is
    refused unless ``overwrite``. Nothing is changed.

    Raises
    ------
    samdp.outputs.OutputExistsError
        ``out_dir`` is a file, or a non-empty folder holding no sweep, and ``overwrite`` is False.
    """
    out = Path(out_dir)
    if out.is_dir() and any((out / n).exists() for n in ("sweep.json", "sweep.lock", "trials")):
        return
    check_dir(out, overwrite=overwrite, resume_option=None, what="sweep's output folder")


def run_sweep(spec: SweepSpec, out_dir: str | Path, backend: Backend,
              progress: bool | Callable[[dict], None] = True,
              log: Any = None, only: Sequence[str] | None = None,
              overwrite: bool = False, redo: Sequence[str] = ()) -> SweepResult:
    """Run (or resume) ``spec`` into ``out_dir`` on ``backend``; see the module docstring.

    Parameters
    ----------
    spec : SweepSpec
        From :func:`samdp.deep.sweep.spec_parse.load_spec`.
    out_dir : path
        Output directory (created).
    backend : Backend
        From :func:`samdp.deep.sweep.backends.make_backend`; not closed here.
    progress : bool or callable
        True: a progress bar per stage on stderr; a callable: it receives a record per trial
        that ends (``stage``, ``trial``, ``status``, ``finished``, ``failed``, ``total``);
        False: silent.
    log : file, optional
        Where failures are reported (default stderr).
    only : sequence of str, optional
        Run the matching setups only (:func:`select_setups`); the summary covers every setup.
    overwrite : bool
        Set ``out_dir`` aside (renamed ``OUT.replaced-<time>``, nothing deleted) and start afresh;
        without it a non-empty ``out_dir`` that holds no sweep is refused
        (:func:`check_sweep_out`), and one that holds a sweep is continued.
    redo : sequence of str
        Ids of finished trials to run again (:func:`redo_trials`: their files are set aside
        first; for a trial whose file was damaged after it finished).
    """
    check_progress(progress)
    out = Path(out_dir)
    log = log or sys.stderr
    wanted = select_setups(spec, only)
    check_sweep_out(out, overwrite)
    if overwrite and out.exists() and not is_empty_dir(out):
        set_aside(out)
    out.mkdir(parents=True, exist_ok=True)
    with SweepLock(out):
        if redo:
            redo_trials(out, redo, log)
        sweep_file = out / "sweep.json"
        resolved = sweep_record(spec)
        if sweep_file.exists() and read_json_checked(
                sweep_file, what="sweep record",
                remedy="Delete it (it is written again from the spec) and re-run the sweep"
                ) != resolved:
            kept = [str(set_aside(out / n).name) for n in ("sweep.json", "summary.json",
                                                           "selection.json") if (out / n).exists()]
            warnings.warn(f"{out} holds a sweep of a different spec; finished trials that the new "
                          f"spec shares are reused, the others are run (the old spec's records "
                          f"kept as {', '.join(kept)})", stacklevel=2)
        write_json_atomic(sweep_file, resolved)

        trains, attacks = plan_trials(spec)
        failed: list[str] = []
        executed = 0
        train_recs, f, n = _run_selected("train", trains, wanted, out, backend, progress, log)
        train_recs = {k: _with_train_time(out, r) for k, r in train_recs.items()}
        failed += f
        executed += n
        ready = [t for t in trains if t.id in train_recs]
        attack_now = [a for a in attacks if a.params["agent"] in train_recs]
        attack_recs, f, n = _run_selected("attack", attack_now, wanted, out, backend, progress,
                                          log)
        failed += f
        executed += n
        selection = select_agents(spec, trains, train_recs, attack_now, attack_recs)
        write_json_atomic(out / "selection.json", selection)
        learned: list[Trial] = []
        learned_recs = finished_records(out, possible_learned(spec, ready))  # from earlier runs
        while True:  # again while a more_seeds rule calls for more trials
            before = {t.id for t in learned}
            learned = learned_of_selected(spec, ready, selection,
                                      {**train_recs, **attack_recs, **learned_recs})
            if not learned or {t.id for t in learned} <= before:
                break
            # the results so far in the summary while the (long) learned attacks run
            write_json_atomic(out / "summary.json", sweep_summary(
                spec, trains, attacks, learned, {**train_recs, **attack_recs,
                                                 **finished_records(out, learned)}, selection, failed))
            recs, f, n = _run_selected("learned", learned, wanted, out, backend, progress, log)
            learned_recs.update(recs)
            failed += f
            executed += n
            if f:
                break
        learned_recs = {t.id: learned_recs[t.id] for t in learned if t.id in learned_recs}
        all_trials = trains + attacks + learned
        records = {**train_recs, **attack_recs, **learned_recs}
        summary = sweep_summary(spec, trains, attacks, learned, records, selection, failed)
        total = n_planned(spec, of_setups(trains, wanted), of_setups(attacks, wanted),
                           of_setups(learned, wanted))
        done = sum(1 for t in of_setups(all_trials, wanted) if t.id in records)
        codes = summary["code_versions"]
        if len(codes) > 1:
            warnings.warn(f"{out}: trials were run by {len(codes)} different versions of the "
                          f"samdp code ({', '.join(codes)}; 'code' in each done.json): results "
                          f"may not be comparable", stacklevel=2)
        mixed = [st["setup"] for st in summary["setups"] if st["mixed_versions"]]
        if mixed:
            warnings.warn(f"{out}: the results of {', '.join(mixed)} were measured under "
                          f"different package versions ('mixed_versions' in summary.json): "
                          f"run python -m samdp.deep.sweep.remeasure {out}, then this sweep "
                          f"again", stacklevel=2)
        retrain = [st["setup"] for st in summary["setups"] if st.get("mixed_configs")]
        if retrain:
            warnings.warn(f"{out}: the agents of {', '.join(retrain)} were trained under "
                          f"different configs ('mixed_configs' in summary.json, e.g. a preset "
                          f"changed between their trainings): their results do not measure one "
                          f"method; train them again under one", stacklevel=2)
        write_json_atomic(out / "summary.json", summary)
        rewrite_results(out, all_trials, records)
    return SweepResult(out=out, total=total, done=done, executed=executed,
                       failed=tuple(failed), summary=summary)

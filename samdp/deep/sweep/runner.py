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

import argparse
import contextlib
import json
import os
import signal
import sys
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from samdp.checks import check_value, did_you_mean
from samdp.cli import report_errors
from samdp.deep.atomic_io import DamagedFileError, read_json_checked, write_text_atomic
from samdp.deep.cli_args import plain_text
from samdp.deep.sweep.backends import BACKENDS, Backend, make_backend
from samdp.deep.sweep.kinds import KIND_MODULES
from samdp.deep.sweep.plan import (
    SWEEP_FORMAT,
    Trial,
    attack_trials,
    learned_trials,
    setup_key,
    skipped_attacks,
    train_trials,
)
from samdp.deep.sweep.selection import score_agents, select_median
from samdp.deep.sweep.spec import SpecError, SweepSpec, load_spec
from samdp.deep.sweep.trials import read_done, write_json_atomic
from samdp.outputs import check_dir, is_empty_dir, set_aside

__all__ = ["SweepResult", "SweepLock", "SweepBusyError", "run_sweep", "select_setups", "summarize",
           "summary_from_results", "read_results", "sweep_progress", "stop_on_sigint", "main",
           "build_parser", "default_out"]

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


# ---------------------------------------------------------------------------------------------
# driver


class SweepBusyError(RuntimeError):
    """Another live driver holds the lock of the sweep directory."""


class SweepLock:
    """``OUT/sweep.lock`` with the driver's pid: two drivers on one directory would race.

    A context manager; entering raises :class:`SweepBusyError` (a ``RuntimeError``) while
    another live process holds the lock (a lock left by a killed process is taken over).
    Everything that writes trial records into
    a sweep directory (the sweep, :mod:`~samdp.deep.sweep.remeasure`,
    :func:`~samdp.deep.sweep.adopt.adopt_sweep`) holds it.
    """

    def __init__(self, out: Path) -> None:
        self.path = out / "sweep.lock"

    def __enter__(self) -> SweepLock:
        for _ in range(2):
            try:  # O_EXCL: of two drivers starting at once, exactly one creates the lock
                fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
            except FileExistsError:
                try:
                    pid = int(self.path.read_text().strip() or 0)
                except (ValueError, FileNotFoundError):
                    pid = 0
                if pid and pid != os.getpid() and _alive(pid):
                    raise SweepBusyError(f"another sweep (pid {pid}) is running in "
                                       f"{self.path.parent}; wait for it or remove {self.path} "
                                       f"if it is gone") from None
                self.path.unlink(missing_ok=True)  # left by a killed driver
                continue
            os.write(fd, f"{os.getpid()}\n".encode())
            os.close(fd)
            return self
        raise RuntimeError(f"could not take the lock {self.path}")

    def __exit__(self, *exc: Any) -> None:
        self.path.unlink(missing_ok=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _payload(out: Path, t: Trial) -> dict[str, Any]:
    return {"id": t.id, "dir": str((out / "trials" / t.id).resolve()), "params": t.params,
            "deps": {dep: str((out / "trials" / dep).resolve()) for dep in t.deps},
            "kind_module": KIND_MODULES.get(t.params["kind"], None)}


def prepare_trial_dir(out: Path, t: Trial) -> None:
    d = out / "trials" / t.id
    d.mkdir(parents=True, exist_ok=True)
    spec = {"id": t.id, "stage": t.stage, "deps": list(t.deps), "params": t.params}
    p = d / "spec.json"
    if p.exists():
        try:
            old = read_json_checked(p, what="trial spec", remedy="")
        except DamagedFileError as e:  # written atomically: damaged from outside; rewrite it
            print(f"warning: {str(e).rstrip('. ')}; written again", file=sys.stderr)
            write_json_atomic(p, spec)
            return
        if not isinstance(old, dict):
            old = {}
        if old.get("params") != t.params:  # a hash collision or a hand-edited directory
            raise RuntimeError(f"{p} holds other parameters than trial {t.id}; remove {d}")
        return
    write_json_atomic(p, spec)


class _JsonLines:
    """Append-safe JSON lines: one ``write`` per line; a line a kill cut short is ended first
    (``results.jsonl`` is rewritten whole, atomically, at the end of every sweep)."""

    def __init__(self, path: Path) -> None:
        self.fd = os.open(path, os.O_RDWR | os.O_APPEND | os.O_CREAT, 0o644)
        size = os.fstat(self.fd).st_size
        if size and os.pread(self.fd, 1, size - 1) != b"\n":
            os.write(self.fd, b"\n")

    def write(self, obj: dict[str, Any]) -> None:
        os.write(self.fd, (json.dumps(obj, sort_keys=True) + "\n").encode())

    def close(self) -> None:
        os.close(self.fd)


def _result_line(t: Trial, rec: dict[str, Any]) -> dict[str, Any]:
    return {"id": t.id, "stage": t.stage, "setup": t.params["setup"], "params": t.params,
            "result": rec["result"], "elapsed_s": rec.get("elapsed_s")}


def damaged_dependency(out: Path, t: Trial, error: str) -> str | None:
    """The id of the trial among ``t``'s dependencies whose damaged file (a
    :class:`~samdp.deep.atomic_io.DamagedFileError` named in ``error``) made ``t`` fail, or
    None. Such a dependency is finished, so running the sweep again fails the same way until it
    is run again (``--redo``)."""
    if "DamagedFileError" not in error:
        return None
    for dep in t.deps:
        d = out / "trials" / dep
        if any(f"{x}/" in error for x in {str(d), str(d.resolve())}):
            return dep
    return None


def redo_trials(out: Path, ids: Sequence[str], log: Any = None) -> list[Path]:
    """Set the finished trials ``ids`` of the sweep in ``out`` aside
    (:func:`~samdp.deep.sweep.trials.set_trial_aside`), so that the sweep runs them again;
    returns the folders their files went to.

    Raises
    ------
    SpecError
        An id names no trial folder under ``out/trials/``; checked for every id before anything
        is moved.
    """
    from samdp.deep.sweep.trials import set_trial_aside

    unknown = [i for i in ids if not (out / "trials" / i).is_dir()]
    if unknown:
        raise SpecError(f"--redo {', '.join(unknown)}: no such trial in {out / 'trials'} (the "
                        "trial ids are its folder names, as the failure messages name them)")
    moved = []
    for i in ids:
        moved.append(set_trial_aside(out / "trials" / i))
        print(f"trial {i}: its files set aside into {moved[-1]}; it runs again", file=log)
    return moved


def _run_stage(stage: str, trials: list[Trial], out: Path, backend: Backend, progress: bool,
               log: Any) -> tuple[dict[str, dict[str, Any]], list[str], int]:
    """Run the unfinished ``trials``; returns (records of finished ones, failed ids, executed)."""
    records: dict[str, dict[str, Any]] = {}
    todo = []
    for t in trials:
        prepare_trial_dir(out, t)
        rec = read_done(out / "trials" / t.id)
        if rec is not None:
            records[t.id] = rec
        else:
            todo.append(t)
    failed: list[str] = []
    executed = 0
    if not todo:
        return records, failed, executed
    by_id = {t.id: t for t in todo}
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(trials), initial=len(records), desc=f"{stage:>7}", unit="trial",
                   dynamic_ncols=True, file=sys.stderr)
    try:
        with contextlib.closing(_JsonLines(out / "results.jsonl")) as res_f:
            for rec in backend.run(_payload(out, t) for t in todo):
                t = by_id[rec["id"]]
                if rec.get("status") == "ok":
                    records[t.id] = rec
                    executed += 1
                    res_f.write(_result_line(t, rec))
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
    finally:
        if bar is not None:
            bar.close()
    return records, failed, executed


def _run_selected(stage: str, trials: list[Trial], wanted: frozenset[str] | None, out: Path,
                  backend: Backend, progress: bool, log: Any
                  ) -> tuple[dict[str, dict[str, Any]], list[str], int]:
    """:func:`_run_stage` on the trials of the ``wanted`` setups (all when None); the finished
    trials of the other setups are read, not run."""
    records, failed, executed = _run_stage(stage, _of_setups(trials, wanted), out, backend,
                                           progress, log)
    if wanted is not None:
        for t in trials:
            if t.params["setup"] not in wanted:
                rec = read_done(out / "trials" / t.id)
                if rec is not None:
                    records[t.id] = rec
    return records, failed, executed


def _of_setups(trials: list[Trial], wanted: frozenset[str] | None) -> list[Trial]:
    """The trials of the ``wanted`` setups (all when None)."""
    return trials if wanted is None else [t for t in trials if t.params["setup"] in wanted]


def _with_train_time(out: Path, rec: dict[str, Any]) -> dict[str, Any]:
    """A training record with ``train_time_s``, the seconds of training in its run's log (all
    the parts of a resumed or adopted run; None without a log), kept out of ``result`` so that
    results stay identical across backends and reruns; in memory only."""
    from samdp.deep.runs.training import logged_training_time

    return {**rec, "train_time_s": logged_training_time(out / "trials" / rec["id"] / "run")}


def select_setups(spec: SweepSpec, only: Sequence[str] | None) -> frozenset[str] | None:
    """The setup keys matched by ``only`` (methods, environments or setup keys; see the module
    docstring), or None for every setup.

    Raises
    ------
    SpecError
        When an entry matches no setup of ``spec`` (with the closest names).
    """
    if only is None:
        return None
    setups = {key: agents[0].params for key, agents in _group(train_trials(spec)).items()}
    wanted: set[str] = set()
    for name in only:
        hit = {k for k, p in setups.items() if name in (k, p["method"], p["env"])}
        if not hit:
            names = sorted({*setups, *(p["method"] for p in setups.values()),
                            *(p["env"] for p in setups.values())})
            raise SpecError(f"--only {name!r} matches no setup of sweep {spec.name!r} (setups: "
                            f"{', '.join(setups)}){did_you_mean(name, names)}")
        wanted |= hit
    return frozenset(wanted)


def _n_planned(spec: SweepSpec, trains: list[Trial], attacks: list[Trial],
               learned: list[Trial]) -> int:
    """Trials of ``trains``, their suite ``attacks`` and their learned attacks (with the
    ``more_seeds`` values among ``learned``, the learned trials called for so far)."""
    return len(trains) + len(attacks) + _n_learned(spec, trains) + sum(
        1 for t in learned if _is_extra(spec, t))


def _is_extra(spec: SweepSpec, t: Trial) -> bool:
    """Whether learned trial ``t`` runs a value of its attack's ``more_seeds`` rule."""
    rule = next((a.more_seeds for a in spec.learned if a.name == t.params["attack"]), None)
    return rule is not None and t.params["params"].get(rule.key) in rule.values


def _n_learned(spec: SweepSpec, trains: list[Trial]) -> int:
    """Learned-attack trials the sweep will run: per setup's selected agent (or every agent);
    the attacks skipped on an agent depend on its setup only. The values of a ``more_seeds``
    rule are not counted: whether they run depends on results."""
    on = trains if spec.learned_on == "all" else [g[0] for g in _group(trains).values()]
    return sum(len(attack_trials(spec, t, spec.learned, "learned")) for t in on)


def _plan(spec: SweepSpec) -> tuple[list[Trial], list[Trial]]:
    trains = train_trials(spec)
    attacks = [a for t in trains for a in attack_trials(spec, t, spec.suite, "attack")]
    return trains, attacks


def _means(records: dict[str, dict[str, Any]], trials: list[Trial]
           ) -> dict[str, list[tuple[Trial, float]]]:
    out: dict[str, list[tuple[Trial, float]]] = {}
    for t in trials:
        rec = records.get(t.id)
        if rec is not None:
            out.setdefault(t.params["agent"], []).append((t, rec["result"]["attack"]["mean"]))
    return out


def _select(spec: SweepSpec, trains: list[Trial], train_recs: dict[str, Any],
            attack_tr: list[Trial], attack_recs: dict[str, Any]) -> dict[str, Any]:
    """Per setup: the median-robustness agent among the finished ones (``selection.json``)."""
    means = _means(attack_recs, attack_tr)
    by = tuple(n for n in spec.select_by if n in {a.name for a in spec.suite})
    expected: dict[str, int] = {}  # selection-attack trials planned per agent
    for t in attack_tr:
        if t.params["attack"] in by:
            expected[t.params["agent"]] = expected.get(t.params["agent"], 0) + 1
    selection: dict[str, Any] = {}
    for key, agents in _group(trains).items():
        ok = [a for a in agents if a.id in train_recs]
        # an agent is ranked only once every selection attack setting on it has finished
        complete = [a for a in ok if sum(1 for t, _ in means.get(a.id, [])
                                         if t.params["attack"] in by) == expected.get(a.id, 0)]
        scores = score_agents(complete, means, by)
        entry: dict[str, Any] = {"agents": len(agents), "ranked": len(scores),
                                 "by": list(by), "selected": None}
        if scores:
            sel = select_median(scores)
            ranked = sorted(scores, key=lambda s: (s.robustness, s.seed, s.agent))
            entry["selected"] = {"id": sel.agent, "seed": sel.seed, "robustness": sel.robustness,
                                 "worst_attack": sel.worst_attack,
                                 "rank": ranked.index(sel)}
            entry["ranking"] = [{"id": s.agent, "seed": s.seed, "robustness": s.robustness,
                                 "worst_attack": s.worst_attack} for s in ranked]
        selection[key] = entry
    return selection


def _group(trains: list[Trial]) -> dict[str, list[Trial]]:
    groups: dict[str, list[Trial]] = {}
    for t in trains:
        groups.setdefault(setup_key(t.params), []).append(t)
    return groups


def check_sweep_out(out: str | Path, overwrite: bool = False) -> None:
    """The output rule (:mod:`samdp.outputs`) for a sweep folder: missing, empty, or holding a
    sweep (``sweep.json``), which is then continued (a sweep's trials are named by what they
    compute, so running it again is resuming it; a ``sweep.lock`` or ``trials/`` without
    ``sweep.json`` is a sweep whose driver was killed before it wrote it, or trials adopted into
    the folder, :mod:`~samdp.deep.sweep.adopt`); any other non-empty folder, or a file, is
    refused unless ``overwrite``. Nothing is changed.

    Raises
    ------
    samdp.outputs.OutputExistsError
        ``out`` is a file, or a non-empty folder holding no sweep, and ``overwrite`` is False.
    """
    out = Path(out)
    if out.is_dir() and any((out / n).exists() for n in ("sweep.json", "sweep.lock", "trials")):
        return
    check_dir(out, overwrite=overwrite, resume_option=None, what="sweep's output folder")


def run_sweep(spec: SweepSpec, out: str | Path, backend: Backend, progress: bool = True,
              log: Any = None, only: Sequence[str] | None = None,
              overwrite: bool = False, redo: Sequence[str] = ()) -> SweepResult:
    """Run (or resume) ``spec`` into ``out`` on ``backend``; see the module docstring.

    Parameters
    ----------
    spec : SweepSpec
        From :func:`samdp.deep.sweep.spec.load_spec`.
    out : path
        Output directory (created).
    backend : Backend
        From :func:`samdp.deep.sweep.backends.make_backend`; not closed here.
    progress : bool
        tqdm bars on stderr.
    log : file, optional
        Where failures are reported (default stderr).
    only : sequence of str, optional
        Run the matching setups only (:func:`select_setups`); the summary covers every setup.
    overwrite : bool
        Set ``out`` aside (renamed ``OUT.replaced-<time>``, nothing deleted) and start afresh;
        without it a non-empty ``out`` that holds no sweep is refused
        (:func:`check_sweep_out`), and one that holds a sweep is continued.
    redo : sequence of str
        Ids of finished trials to run again (:func:`redo_trials`: their files are set aside
        first; for a trial whose file was damaged after it finished).
    """
    log = log or sys.stderr
    wanted = select_setups(spec, only)
    out = Path(out)
    check_sweep_out(out, overwrite)
    if overwrite and out.exists() and not is_empty_dir(out):
        set_aside(out)
    out.mkdir(parents=True, exist_ok=True)
    with SweepLock(out):
        if redo:
            redo_trials(out, redo, log)
        sweep_file = out / "sweep.json"
        resolved = json.loads(json.dumps({"format": SWEEP_FORMAT, "spec": spec.to_dict()}))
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

        trains, attacks = _plan(spec)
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
        selection = _select(spec, trains, train_recs, attack_now, attack_recs)
        write_json_atomic(out / "selection.json", selection)
        learned: list[Trial] = []
        learned_recs = _finished(out, _possible_learned(spec, ready))  # from earlier runs
        while True:  # again while a more_seeds rule calls for more trials
            before = {t.id for t in learned}
            learned = _learned_trials(spec, ready, selection,
                                      {**train_recs, **attack_recs, **learned_recs})
            if not learned or {t.id for t in learned} <= before:
                break
            # the results so far in the summary while the (long) learned attacks run
            write_json_atomic(out / "summary.json", _summary(
                spec, trains, attacks, learned, {**train_recs, **attack_recs,
                                                 **_finished(out, learned)}, selection, failed))
            recs, f, n = _run_selected("learned", learned, wanted, out, backend, progress, log)
            learned_recs.update(recs)
            failed += f
            executed += n
            if f:
                break
        learned_recs = {t.id: learned_recs[t.id] for t in learned if t.id in learned_recs}
        all_trials = trains + attacks + learned
        records = {**train_recs, **attack_recs, **learned_recs}
        summary = _summary(spec, trains, attacks, learned, records, selection, failed)
        total = _n_planned(spec, _of_setups(trains, wanted), _of_setups(attacks, wanted),
                           _of_setups(learned, wanted))
        done = sum(1 for t in _of_setups(all_trials, wanted) if t.id in records)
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
        write_json_atomic(out / "summary.json", summary)
        _rewrite_results(out, all_trials, records)
    return SweepResult(out=out, total=total, done=done, executed=executed,
                       failed=tuple(failed), summary=summary)


def _learned_trials(spec: SweepSpec, ready: list[Trial], selection: dict[str, Any],
                    records: dict[str, dict[str, Any]]) -> list[Trial]:
    """The learned-attack trials on the trained agents ``ready``: on every one, or on each
    setup's selected agent (``selection``), with the extra values of the ``more_seeds`` rules
    that the finished ``records`` call for (:func:`samdp.deep.sweep.plan.learned_trials`)."""
    if not spec.learned:
        return []
    chosen = ready if spec.learned_on == "all" else [
        t for t in ready if (selection[setup_key(t.params)]["selected"] or {}).get("id") == t.id]
    return [a for t in chosen for a in learned_trials(spec, t, records)]


def _possible_learned(spec: SweepSpec, agents: list[Trial]) -> list[Trial]:
    """Every learned-attack trial the spec could run on ``agents`` (all ``more_seeds`` values)."""
    return [a for t in agents for a in learned_trials(spec, t, None, every_extra=True)]


def read_results(out: str | Path) -> dict[str, dict[str, Any]]:
    """The finished trials recorded in ``out/results.jsonl``, by trial id: each a record
    ``{"id", "status": "ok", "params", "result", "elapsed_s"}`` as a trial's ``done.json``
    holds it (``elapsed_s``: the trial's wall-clock seconds, None where not recorded).

    Raises
    ------
    FileNotFoundError
        Without ``results.jsonl``.
    ValueError
        On a line that is not a JSON object with ``id``, ``params`` and ``result``.
    """
    path = Path(out) / "results.jsonl"
    records = {}
    for n, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip():
            continue
        try:
            x = json.loads(line)
            rec = {"id": x["id"], "status": "ok", "params": x["params"], "result": x["result"],
                   "elapsed_s": x.get("elapsed_s")}
        except (json.JSONDecodeError, KeyError, TypeError) as e:
            raise ValueError(f"{path}:{n}: not a trial result ({e})") from e
        records[rec["id"]] = rec
    return records


def summary_from_results(spec: SweepSpec, out: str | Path) -> dict[str, Any]:
    """The summary of the sweep of ``spec`` in ``out`` rebuilt from its ``results.jsonl`` alone
    (a shipped sweep folder keeps its results, not its trial directories), with the selection
    computed again: what :func:`run_sweep` would write, by the current code. Two things are not
    in the results and are kept from the folder's earlier ``summary.json`` where it has them:
    each agent's ``train_time_s`` (read from training logs) and ``code_versions``.

    Raises
    ------
    FileNotFoundError
        Without ``results.jsonl``.
    SpecError
        When a result is not a trial of ``spec`` (the folder holds another sweep).
    """
    out = Path(out)
    records = read_results(out)
    old: dict[str, Any] = {}
    if (out / "summary.json").exists():
        old = read_json_checked(out / "summary.json", what="sweep summary", remedy="")
    times = {a["id"]: a.get("train_time_s") for st in old.get("setups", []) for a in
             st.get("agents", [])}
    trains, attacks = _plan(spec)
    train_recs = {t.id: {**records[t.id], "train_time_s": times.get(t.id)} for t in trains
                  if t.id in records}
    attack_now = [a for a in attacks if a.params["agent"] in train_recs]
    attack_recs = {a.id: records[a.id] for a in attack_now if a.id in records}
    selection = _select(spec, trains, train_recs, attack_now, attack_recs)
    learned = _learned_trials(spec, [t for t in trains if t.id in train_recs], selection,
                              records)
    used = {**train_recs, **attack_recs, **{a.id: records[a.id] for a in learned
                                            if a.id in records}}
    possible = {t.id for t in trains + attacks + _possible_learned(spec, trains)}
    stray = sorted(set(records) - possible)
    if stray:
        raise SpecError(f"{out}/results.jsonl holds {len(stray)} result(s) that are not trials "
                        f"of sweep {spec.name!r} (e.g. {stray[0]}): the folder holds another "
                        f"sweep, or the spec changed")
    summary = _summary(spec, trains, attacks, learned, used, selection, [])
    summary["code_versions"] = old.get("code_versions", [])
    return summary


def _finished(out: Path, trials: list[Trial]) -> dict[str, dict[str, Any]]:
    """The ``done.json`` records of the finished ones of ``trials``."""
    return {t.id: r for t in trials if (r := read_done(out / "trials" / t.id)) is not None}


def _summary(spec: SweepSpec, trains: list[Trial], attacks: list[Trial], learned: list[Trial],
             records: dict[str, dict[str, Any]], selection: dict[str, Any],
             failed: list[str]) -> dict[str, Any]:
    """:func:`summarize` with the sweep's trial counts and the code digests of its records."""
    summary = summarize(spec, trains, attacks + learned, records, selection)
    whole = _n_planned(spec, trains, attacks, learned)
    summary["trials"] = {"total": whole, "done": len(records),
                         "failed": sorted(set(failed)), "missing": whole - len(records)}
    summary["code_versions"] = sorted({str(r.get("code")) for r in records.values()})
    return summary


def _rewrite_results(out: Path, trials: list[Trial], records: dict[str, Any]) -> None:
    """One line per finished trial, in plan order (identical for every backend and every run)."""
    write_text_atomic(out / "results.jsonl",
                      "".join(json.dumps(_result_line(t, records[t.id]), sort_keys=True) + "\n"
                              for t in trials if t.id in records))


# ---------------------------------------------------------------------------------------------
# summary


def _stats(s: dict[str, Any]) -> dict[str, Any]:
    return {k: s[k] for k in ("mean", "std", "min", "max", "episodes")}


def summarize(spec: SweepSpec, trains: list[Trial], attacks: list[Trial],
              records: dict[str, dict[str, Any]], selection: dict[str, Any]) -> dict[str, Any]:
    """The ``summary.json`` content: per setup, agents, the selected agent, its attacks.

    An attack's entry on an agent is its strongest grid point (lowest mean return), with the
    point's parameters; ``best_attack`` is the strongest over all attacks (paper, Table 2).
    Run times: per agent, ``train_time_s`` (the seconds of training in its run's log, all the
    parts of a resumed or adopted run) and ``train_elapsed_s`` (its trial's last attempt, with
    the natural evaluation; for an adopted run only the evaluation) and, per attack,
    ``elapsed_s`` summed over its trials (grid points). ``missing`` lists what is not there
    yet, in words; ``skipped`` the learned attacks not run on the setup's agents, and why
    (:func:`samdp.deep.sweep.plan.skipped_attacks`); ``mixed_versions`` the distinct versions
    of the kind's ``RESULT_PACKAGES`` that the setup's results were measured under, when there
    are several (else empty; :mod:`samdp.deep.sweep.remeasure` puts them right).
    """
    from samdp.deep.sweep.kinds import load_kind
    from samdp.deep.sweep.trials import result_versions

    kind = load_kind(spec.kind)
    by_agent: dict[str, list[Trial]] = {}
    for a in attacks:
        by_agent.setdefault(a.params["agent"], []).append(a)
    setups = []
    for key, agents in _group(trains).items():
        p0 = agents[0].params
        missing: list[str] = []
        rows = []
        measured: list[dict[str, str]] = []  # the versions each of the setup's results records
        for ag in agents:
            rec = records.get(ag.id)
            if rec is None:
                missing.append(f"agent seed {ag.params['seed']} not trained ({ag.id})")
                continue
            att: dict[str, Any] = {}
            n_missing = 0
            for a in by_agent.get(ag.id, []):
                r = records.get(a.id)
                if r is None:
                    n_missing += 1
                    continue
                s = r["result"]["attack"]
                name = a.params["attack"]
                measured.append(result_versions(kind, r["result"].get("versions")))
                cur = att.get(name)
                if cur is None or s["mean"] < cur["mean"]:
                    att[name] = {**_stats(s), "params": a.params["params"], "id": a.id,
                                 "settings": (cur or {}).get("settings", 0),
                                 "elapsed_s": (cur or {}).get("elapsed_s", 0.0)}
                att[name]["settings"] = att[name].get("settings", 0) + 1
                att[name]["elapsed_s"] = att[name]["elapsed_s"] + (r.get("elapsed_s") or 0.0)
            if n_missing:
                missing.append(f"agent seed {ag.params['seed']}: {n_missing} attack trial(s) "
                               f"not finished")
            measured.append(result_versions(kind, rec["result"].get("versions")))
            rows.append({"id": ag.id, "seed": ag.params["seed"],
                         "natural": _stats(rec["result"]["natural"]), "attacks": att,
                         "train_time_s": rec.get("train_time_s"),
                         "train_elapsed_s": rec.get("elapsed_s"),
                         "obs_dim": rec["result"].get("obs_dim"),
                         "versions": rec["result"].get("versions")})
        sel = selection.get(key, {}).get("selected")
        chosen = next((r for r in rows if sel and r["id"] == sel["id"]), None)
        if chosen is None and rows and (spec.suite or spec.learned):
            missing.append("no agent selected yet (selection attacks unfinished)")
        skipped = skipped_attacks(spec, agents[0], spec.learned) if agents else {}
        for a in spec.learned:
            if chosen is not None and a.name not in chosen["attacks"] and a.name not in skipped:
                missing.append(f"learned attack {a.name} not finished on the selected agent")
        if chosen is None and rows and not (spec.suite or spec.learned):
            chosen = sorted(rows, key=lambda r: (r["natural"]["mean"], r["seed"]))[
                (len(rows) - 1) // 2]  # no attacks: the median by natural return
        best = None
        if chosen is not None and chosen["attacks"]:
            name = min(chosen["attacks"], key=lambda n: (chosen["attacks"][n]["mean"], n))
            best = {"attack": name, **{k: chosen["attacks"][name][k] for k in ("mean", "std")}}
        setups.append({
            "setup": key, "env": p0["env"], "method": p0["method"],
            "grid_point": p0["grid_point"], "eps": spec.eps_for(p0["env"])
            if (spec.suite or spec.learned) else None,
            "agents": rows, "n_agents": len(agents),
            "selected": None if chosen is None else {"id": chosen["id"], "seed": chosen["seed"]},
            "selection": selection.get(key),
            "natural": None if chosen is None else chosen["natural"],
            "attacks": {} if chosen is None else chosen["attacks"],
            "best_attack": best, "obs_dim": next((r["obs_dim"] for r in rows), None),
            "versions": next((r["versions"] for r in rows if r["versions"]), None),
            "mixed_versions": _distinct(v for v in measured if v is not None),
            "skipped": skipped, "missing": missing})
    return {"format": SWEEP_FORMAT, "name": spec.name, "kind": spec.kind,
            "attack_order": list(dict.fromkeys(a.name for a in (*spec.suite, *spec.learned))),
            "setups": setups}


def _distinct(versions: Any) -> list[dict[str, str]]:
    """The distinct version dicts of ``versions`` when there are several, else ``[]``."""
    out: list[dict[str, str]] = []
    for v in versions:
        if v not in out:
            out.append(v)
    return out if len(out) > 1 else []


def format_table(summary: dict[str, Any]) -> str:
    """Plain-text table of a summary (:func:`samdp.deep.runs.table.to_text`): one row per setup (its
    selected agent), the natural return, each attack, and the strongest attack."""
    from samdp.deep.runs.table import Table, cell, to_text

    def stat(a: dict[str, Any] | None) -> dict[str, Any]:
        return cell("-") if a is None else cell(value=(a["mean"], a["std"]))

    names = summary.get("attack_order", [])
    head = ("setup", "agents", "seed", "natural", *names, "best attack")
    rows = []
    for s in summary["setups"]:
        b = s["best_attack"]
        rows.append((cell(s["setup"]), cell(f"{len(s['agents'])}/{s['n_agents']}"),
                     cell("-" if s["selected"] is None else str(s["selected"]["seed"])),
                     stat(s["natural"]), *[stat(s["attacks"].get(n)) for n in names],
                     cell("-" if b is None else f"{b['mean']:.0f} ({b['attack']})")))
    return to_text(Table(head, tuple(rows)))


# ---------------------------------------------------------------------------------------------
# CLI


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m samdp.deep.sweep", description=plain_text(__doc__),
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("spec", help="sweep spec (YAML), see bench/sweeps/")
    p.add_argument("--out", help="output directory (default: the spec's out, else "
                                 "runs/sweeps/<name>)")
    p.add_argument("--backend", choices=BACKENDS, default="local",
                   help="local process pool (default) or Ray")
    p.add_argument("--address", help="Ray cluster address (default: start a local Ray)")
    p.add_argument("--workers", type=int, default=None,
                   help="parallel trials (default: CPU count; 0 = in this process, local only)")
    p.add_argument("--resume", action="store_true",
                   help="continue the sweep in the output directory (it must exist); finished "
                        "trials are always skipped, with or without this flag")
    p.add_argument("--overwrite", action="store_true",
                   help="set the output directory aside (renamed OUT.replaced-<time>, nothing "
                        "deleted) and start afresh; without it a non-empty directory that holds "
                        "no sweep is refused")
    p.add_argument("--only", action="append", metavar="SETUP",
                   help="run only the setups of this method, environment or setup key "
                        "(ENV/METHOD); repeatable; the summary still covers every setup")
    p.add_argument("--redo", action="append", metavar="TRIAL", default=[],
                   help="run this finished trial again (its files are set aside into "
                        "trials/TRIAL/superseded-<time>/ first): for a trial whose file was "
                        "damaged after it finished; repeatable")
    p.add_argument("--dry-run", action="store_true", help="print the plan and exit")
    p.add_argument("--summarize", action="store_true",
                   help="rewrite summary.json and selection.json from results.jsonl, running "
                        "nothing (a shipped sweep folder without its trial directories)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    return p


def _has_done(out: Path, t: Trial) -> bool:
    """Whether trial ``t`` of the sweep in ``out`` has finished (its ``done.json`` is there)."""
    return (out / "trials" / t.id / "done.json").exists()


def sweep_progress(spec: SweepSpec, out: str | Path, only: Sequence[str] | None = None
                   ) -> dict[str, tuple[int, int]]:
    """``{stage: (planned, finished)}`` of the sweep in ``out`` (of the setups matched by
    ``only``, :func:`select_setups`), read from the trial directories without running
    anything. ``learned`` counts the trials planned on the selected agents and the learned-attack
    trials finished on any agent."""
    out, wanted = Path(out), select_setups(spec, only)
    trains, attacks = (_of_setups(x, wanted) for x in _plan(spec))

    def n_done(trials: list[Trial]) -> int:
        return sum(1 for t in trials if _has_done(out, t))

    return {"train": (len(trains), n_done(trains)), "attack": (len(attacks), n_done(attacks)),
            "learned": (_n_learned(spec, trains) + len(_called_extras(spec, out, trains)),
                        n_done(_possible_learned(spec, trains)))}


def _called_extras(spec: SweepSpec, out: Path, agents: list[Trial],
                   recorded: Mapping[str, dict[str, Any]] | None = None) -> list[Trial]:
    """The trials of the ``more_seeds`` values that the finished trials in ``out`` (and those
    in ``recorded``, by id) call for on ``agents`` (finished or not), read without running
    anything."""
    extras = []
    for t in agents:
        of_t = [t, *learned_trials(spec, t, None, every_extra=True)]
        recs = {**{x.id: recorded[x.id] for x in of_t if x.id in (recorded or {})},
                **_finished(out, of_t)}
        extras += [a for a in learned_trials(spec, t, recs) if _is_extra(spec, a)]
    return extras


def remaining_trials(spec: SweepSpec, out: str | Path, only: Sequence[str] | None = None,
                     recorded: Mapping[str, dict[str, Any]] | None = None) -> list[Trial]:
    """The trials of the sweep in ``out`` (setups matched by ``only``) that have no
    ``done.json`` yet, read without running anything: training, suite and learned-attack trials
    (for estimating the work left). ``recorded`` (trial id -> record, as :func:`read_results`
    returns them): trials finished elsewhere that count as finished here, e.g. the records a
    sweep is about to adopt (:mod:`samdp.deep.sweep.adopt`).

    The learned attacks run on the agent a setup's selection picks, known only once its suite
    is done: they are returned as stand-ins planned on the setup's first agent (same
    environment, method, attacks and parameters; another trial id where another agent is
    picked), less as many of each attack and parameters as are finished on any of its agents;
    the values of a ``more_seeds`` rule once the finished trials call for them.
    """
    out, wanted = Path(out), select_setups(spec, only)
    trains, attacks = (_of_setups(x, wanted) for x in _plan(spec))
    recorded = recorded or {}

    def done(t: Trial) -> bool:
        return t.id in recorded or _has_done(out, t)

    def what(a: Trial) -> str:  # a learned trial less its agent
        return json.dumps([a.params["attack"], a.params.get("params")], sort_keys=True)

    left = [t for t in (*trains, *attacks) if not done(t)]
    on = trains if spec.learned_on == "all" else [g[0] for g in _group(trains).values()]
    for agent in on:
        finished = [what(a) for t in trains if t.params["setup"] == agent.params["setup"]
                    for a in attack_trials(spec, t, spec.learned, "learned") if done(a)]
        for a in attack_trials(spec, agent, spec.learned, "learned"):
            key = what(a)
            if key in finished:
                finished.remove(key)
            else:
                left.append(a)
    left += [a for a in _called_extras(spec, out, trains, recorded) if not done(a)]
    return left


def stop_on_sigint() -> None:
    """Make SIGINT raise KeyboardInterrupt even where it was ignored at start (a job started in
    the background by a non-interactive shell inherits SIGINT ignored): ``kill -INT`` then stops a
    sweep at once, its running trials killed, instead of not at all."""
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


def _dry_run(spec: SweepSpec, out: Path, wanted: frozenset[str] | None = None) -> int:
    trains, _ = (_of_setups(x, wanted) for x in _plan(spec))
    print(f"sweep {spec.name!r} ({spec.kind}) -> {out}"
          + ("" if wanted is None else f" (only {', '.join(sorted(wanted))})"))
    prog = sweep_progress(spec, out, None if wanted is None else sorted(wanted))
    for stage in ("train", "attack"):
        n, done = prog[stage]
        print(f"  {stage:>7}: {n} trials, {done} finished, {n - done} to run")
    n_l = prog["learned"][0]
    if spec.learned:
        on = "the median agent of each setup" if spec.learned_on == "median" else "every agent"
        print(f"  learned: {n_l} trials ({', '.join(a.name for a in spec.learned)} on {on}), "
              f"{prog['learned'][1]} finished, run after selection")
        for a in (a for a in spec.learned if a.more_seeds is not None):
            r = a.more_seeds
            print(f"    {a.name}: then {r.key} {', '.join(map(str, r.values))}, one at a time, "
                  f"while its two lowest returns so far differ by more than {r.gap:g} x the "
                  f"natural return")
    else:
        print("  learned: none (no attacks.learned)")
    for key, agents in _group(trains).items():
        print(f"    {key}: seeds {[a.params['seed'] for a in agents]}, "
              f"overrides {agents[0].params['overrides']}")
    return 0


def main(argv: list[str] | None = None) -> int:
    stop_on_sigint()
    parser = build_parser()
    args = parser.parse_args(argv)
    return report_errors(parser.prog, lambda: _main(parser, args), also=(SweepBusyError,))


def _main(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    spec = load_spec(args.spec)
    out = Path(args.out) if args.out else default_out(spec)
    if args.resume and not (out / "sweep.json").exists():
        raise SpecError(f"--resume: {out} holds no sweep (no sweep.json); run without "
                        f"--resume to start it")
    if args.resume and args.overwrite:
        raise SpecError("--resume continues the sweep in the output directory and --overwrite "
                        "sets it aside: give one of them")
    if args.address and args.backend != "ray":
        raise SpecError("--address needs --backend ray")
    check_value("--workers", args.workers)
    workers = (os.cpu_count() or 1) if args.workers is None else args.workers
    if workers == 0 and args.backend == "ray":
        raise SpecError("--workers must be >= 1 with --backend ray, got 0")
    wanted = select_setups(spec, args.only)
    if args.dry_run:
        return _dry_run(spec, out, wanted)
    if args.summarize:
        if not (out / "results.jsonl").is_file():
            raise SpecError(f"--summarize: {out} holds no sweep results (no results.jsonl); run "
                            "the sweep there first, or give its --out")
        try:
            summary = summary_from_results(spec, out)
        except (FileNotFoundError, SpecError, DamagedFileError) as e:
            parser.exit(1, f"{parser.prog}: error: {e}\n")
        write_json_atomic(out / "selection.json", {st["setup"]: st["selection"]
                                                   for st in summary["setups"]})
        write_json_atomic(out / "summary.json", summary)
        print(format_table(summary))
        return 0
    check_sweep_out(out, args.overwrite)
    try:
        backend = make_backend(args.backend, workers, args.address)
    except ImportError as e:
        raise SpecError(str(e)) from None
    interrupted = False
    try:
        res = run_sweep(spec, out, backend, progress=not args.no_progress, only=args.only,
                        overwrite=args.overwrite, redo=args.redo)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        backend.close(wait=not interrupted)
    if interrupted:
        print(f"{parser.prog}: interrupted; finished trials are kept and a stopped training "
              f"continues from its last checkpoint: run the same command again to go on",
              file=sys.stderr)
        return 130
    print(format_table(res.summary))
    print(f"\n{res.done}/{res.total} trials finished ({res.executed} run now) in {res.out}; "
          f"summary in {res.out / 'summary.json'}")
    if not res.complete:
        print(f"{len(res.failed)} failed, {res.total - res.done} not finished: re-run the same "
              f"command to retry them (tracebacks in {res.out}/trials/<id>/error.json; a "
              f"failure caused by a damaged file of a finished trial needs --redo TRIAL, as "
              f"said with it)", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Adopt finished training runs into a sweep as its training trials.

``python -m samdp.deep.sweep.adopt SPEC.yaml --run METHOD:SEED=RUN_DIR [--run ...] [--out DIR]
[--env ENV_ID]``

A training run made by ``python -m samdp.deep.train`` with the same environment, method, seed,
budget and overrides as a sweep's training trial computes the same agent as that trial would
(training is a deterministic function of its resolved config, bit for bit on one CPU model).
Adopting it lets the sweep's later stages (attack suite, median selection, learned attacks) run
on agents trained beforehand, without training them again:

    python -m samdp.deep.sweep.adopt bench/sweeps/hopper_ppo_vs_atla_2m.yaml \\
        --run ppo:0=runs/hopper-ppo --run atla-ppo-lstm-sa:0=runs/hopper-atla-lstm-sa
    python -m samdp.deep.sweep bench/sweeps/hopper_ppo_vs_atla_2m.yaml

The run's ``config.json`` must equal the config the trial would resolve, except for the fields
in :data:`LOGGING_FIELDS` (they change what is logged, not what is computed); a field absent from
an older run's config counts as its default (the field did not exist when it was written). Any
other difference is an error naming the fields. The run must be complete (its ``agent.pt`` holds
``total_steps`` steps). Its files are copied into ``trials/<id>/run/`` (the trial directory stays
self-contained), the natural return is evaluated exactly as a sweep's training trial does, and
``done.json`` is written last, recording ``adopted_from``. A trial that is already finished is
left alone.

``python -m samdp.deep.sweep.adopt SPEC.yaml --from-sweep OLD_DIR [--out DIR] [--dry-run]``

adopts, instead, every finished trial of another sweep directory that computes what a trial of
SPEC computes (:func:`adopt_sweep`): a spec renamed, split, or with a setting made explicit (a
preset's value written as a training-grid point, say) keeps its finished work. A training trial
is adopted when its recorded ``run/config.json`` equals the config SPEC's trial resolves (the
rule above) and env, method, seed, budget and natural-return episodes agree; an attack trial
(suite or learned) when its agent was adopted and its parameters are a trial of SPEC on that
agent. The trial directory is copied whole under its new id, its records naming the new
parameters and ``adopted_from`` (the source directory and id); the source is only read.

``python -m samdp.deep.sweep.adopt SPEC.yaml --from-results DIR [--run METHOD:SEED=RUN_DIR ...]
[--records-only] [--out DIR] [--dry-run]``

adopts, instead, the trials recorded in another sweep's ``results.jsonl`` (a folder of published
results whose trial directories were not kept; :func:`adopt_results`). A recorded training trial
needs its agent: the sweep in ``--out`` has it finished already (trained, or adopted before), with
the recorded agent file and natural return, or ``--run`` names the finished run whose
``agent.pt`` is the recorded one (the same ``agent_digest``; its config checked as above). Its
record is kept as it is, natural return included: a return measured again on another CPU model
can differ in its last digits, and the recorded attacks were measured beside the recorded one.
An attack record is adopted when its agent was, and its parameters are a trial of SPEC on that
agent; only its ``done.json`` is written (the attack's own files, a learned adversary, are not in
the results). A sweep run afterwards runs only what the results lack (the extra adversary seeds a
``more_seeds`` rule calls for, say). Every adopted record names its origin in ``adopted_from``.

With ``--records-only`` a recorded training trial whose agent is neither finished in ``--out``
nor given by ``--run`` is adopted too, as a record without its agent file: its ``done.json``
keeps the recorded natural return and ``agent_digest``, says ``"agent": null,
"agent_absent": true`` in its result and ``"agent": "absent"`` in ``adopted_from``, and its
recorded attacks are adopted with it. The sweep's selection and summary then rank it from its
records (a setup whose seeds' agents were not all kept still picks its median agent by the
suite results of every seed), and nothing runs on it: a trial that needs the agent (an attack
not recorded, a learned attack when the median agent is the absent one, a ``more_seeds``
extra) fails before it starts, its message naming the trial, the seed and how to supply the
agent; ``remeasure`` refuses a sweep whose absent agents it would have to measure again, and
``--from-sweep`` skips such a trial (saying so). The agent is supplied later by
``adopt SPEC --out DIR --run METHOD:SEED=RUN_DIR`` (alone, or beside ``--from-results``): the
run's ``agent.pt`` must be the recorded one (``agent_digest``, config checked); its files are
copied in and the record, kept as it is, names its agent again. Only the median agents of a
sweep kept, the learned attacks of a newer protocol run on them without training again:

    python -m samdp.deep.sweep.adopt bench/sweeps/hopper_v5.yaml --records-only \\
        --from-results paper_figs/hopper_ppo_vs_atla_2m \\
        --run ppo:1=samdp/deep/pretrained/hopper-ppo \\
        --run atla-ppo-lstm-sa:0=samdp/deep/pretrained/hopper-atla-ppo-lstm-sa \\
        --out runs/sweeps/hopper_v5
    python -m samdp.deep.sweep bench/sweeps/hopper_v5.yaml --only ppo --only atla-ppo-lstm-sa \\
        --out runs/sweeps/hopper_v5 --resume

(``--records-only`` also writes the folder's ``sweep.json``, so that ``--resume`` continues it.)
"""

from __future__ import annotations

import contextlib
import json
import shutil
import sys
import time
from pathlib import Path
from typing import Any

from samdp.deep.atomic_io import DamagedFileError, read_json_checked
from samdp.deep.engine.threads import set_threads
from samdp.deep.sweep.deep_trials import train_result, trial_config
from samdp.deep.sweep.plan import Trial, attack_trials, learned_trials, train_trials, trial_id
from samdp.deep.sweep.spec import SpecError, SweepSpec
from samdp.deep.sweep.trials import (
    AGENT_ABSENT,
    LOCK,
    agent_absent,
    code_digest,
    read_done,
    write_json_atomic,
)

__all__ = ["adopt_run", "adopt_sweep", "adopt_results", "expected_config", "LOGGING_FIELDS",
           "RUN_FILES", "main"]

#: Config fields that do not change the trained agent (what is logged and how often it is saved).
LOGGING_FIELDS = ("tensorboard", "checkpoint_every")
#: Files of a run directory copied into the trial (the rest, e.g. checkpoints/ and tb/, are not).
RUN_FILES = ("agent.pt", "adversary.pt", "config.json", "log.csv", "atla_log.csv")


def _find_trial(spec: SweepSpec, env: str | None, method: str, seed: int) -> Trial:
    cands = [t for t in train_trials(spec) if t.params["method"] == method
             and int(t.params["seed"]) == seed and (env is None or t.params["env"] == env)]
    if not cands:
        raise SpecError(f"the sweep {spec.name!r} has no training trial for method {method!r}, "
                        f"seed {seed}" + (f", env {env!r}" if env else ""))
    if len(cands) > 1:
        raise SpecError(f"{len(cands)} training trials match method {method!r}, seed {seed} "
                        f"(several envs or training-grid points): pass --env, and adopt only "
                        f"sweeps without a training grid")
    return cands[0]


def expected_config(trial: Trial) -> tuple[dict[str, Any], dict[str, Any]]:
    """The fully resolved training config of ``trial``, as ``samdp.deep.train`` would write it,
    and the config class's defaults."""
    cfg = trial_config(trial.params)
    return (json.loads(json.dumps(cfg.to_dict())),
            json.loads(json.dumps(type(cfg)().to_dict())))


def _config_differences(run_dir: Path, trial: Trial) -> list[str]:
    """``"field: run X vs trial Y"`` for each config field (logging fields aside) in which the
    run in ``run_dir`` differs from what ``trial`` resolves to."""
    path = run_dir / "config.json"
    if not path.exists():
        raise ValueError(f"{run_dir} has no config.json: not a samdp.deep.train run directory")
    have = json.loads(path.read_text())
    want, defaults = expected_config(trial)
    # a field missing from an older run's config did not exist yet: it ran with the default
    have = {**{k: defaults[k] for k in want if k not in have and k in defaults}, **have}
    diff = sorted(k for k in set(have) | set(want)
                  if k not in LOGGING_FIELDS and have.get(k, "<absent>") != want.get(k, "<absent>"))
    return [f"{k}: run {have.get(k, '<absent>')!r} vs trial {want.get(k, '<absent>')!r}"
            for k in diff]


def _check_config(run_dir: Path, trial: Trial) -> None:
    diff = _config_differences(run_dir, trial)
    if diff:
        raise ValueError(f"{run_dir} was not trained with the trial's configuration "
                         f"({', '.join(diff)})")


def adopt_run(spec: SweepSpec, out: Path, method: str, seed: int, run_dir: Path,
              env: str | None = None, log: Any = print) -> dict[str, Any]:
    """Make the finished run in ``run_dir`` the sweep's training trial (method, seed).

    Returns the trial's ``done.json`` record (the existing one if the trial is finished).
    Raises ValueError if the run's config differs from the trial's or the run is incomplete,
    SpecError if no unique trial matches.
    """

    from samdp.deep.agents.agent import load_agent
    from samdp.deep.sweep.records import prepare_trial_dir

    trial = _find_trial(spec, env, method, seed)
    tdir = out / "trials" / trial.id
    done = read_done(tdir)
    run_dir = Path(run_dir)
    if done is not None and agent_absent(done):  # a record adopted without its agent
        _check_agent(run_dir, trial, done["result"].get("agent_digest"),
                     f"the agent {tdir} records")
        _copy_run(run_dir, tdir)
        record = {**done, "result": _with_agent(done["result"]), "adopted_from": {
            **(done.get("adopted_from") or {}), "run": str(run_dir.resolve())}}
        write_json_atomic(tdir / "done.json", record, fsync=True)
        log(f"{trial.id} ({trial.params['setup']} seed {seed}): its agent supplied from "
            f"{run_dir} (the recorded agent; its record kept)")
        return record
    if done is not None:
        log(f"{trial.id} ({trial.params['setup']} seed {seed}) is already finished: left alone")
        return done
    _check_config(run_dir, trial)
    agent = load_agent(run_dir / "agent.pt")
    steps = int(agent.meta.get("steps", 0))
    if steps < int(trial.params["steps"]):
        raise ValueError(f"{run_dir}/agent.pt holds {steps} steps, the trial needs "
                         f"{trial.params['steps']}: finish the run first (--resume)")
    out.mkdir(parents=True, exist_ok=True)
    prepare_trial_dir(out, trial)
    _copy_run(run_dir, tdir)
    set_threads(1)
    t0 = time.time()
    p = trial.params
    result = {**train_result(agent, p), "adopted_from": str(run_dir.resolve())}
    natural = result["natural"]
    record = {"id": trial.id, "status": "ok", "params": p, "result": result,
              "elapsed_s": round(time.time() - t0, 3), "attempt": 0, "code": code_digest()}
    write_json_atomic(tdir / "done.json", record, fsync=True)
    log(f"adopted {run_dir} as {trial.id} ({p['setup']} seed {seed}): natural "
        f"{natural['mean']:.0f} +- {natural['std']:.0f} over {natural['episodes']} episodes")
    return record


#: Training-trial parameters that must agree besides the resolved config (the natural-return
#: evaluation and the budget are the trial's, not the run's config).
_SAME_TRAINING = ("kind", "format", "env", "method", "seed", "steps", "eval_episodes", "eval_seed")


def adopt_sweep(spec: SweepSpec, out: Path, source: Path, dry_run: bool = False,
                log: Any = print) -> dict[str, str]:
    """Adopt the finished trials of the sweep directory ``source`` that compute what trials of
    ``spec`` compute, into the sweep directory ``out`` (module docstring, ``--from-sweep``).

    Parameters
    ----------
    spec : SweepSpec
        The sweep that adopts (its trials are planned from it: training, suite, learned).
    out : Path
        Its directory (created if absent). A trial already finished there is left alone.
    source : Path
        Another sweep directory (only read; both directories are locked meanwhile).
    dry_run : bool
        Report what would be adopted, write nothing.
    log : callable
        Receives one line per adopted trial and one per source training trial not adopted
        (with the reason).

    Returns
    -------
    dict
        ``{source trial id: new trial id}`` of the adopted trials (also those already there).

    Raises
    ------
    FileNotFoundError
        If ``source`` has no ``trials/`` directory.
    ValueError
        If ``source`` and ``out`` are the same directory.
    RuntimeError
        If a sweep is running in either directory.
    """
    from samdp.deep.sweep.lock import SweepLock

    out, source = Path(out), Path(source)
    if not (source / "trials").is_dir():
        raise FileNotFoundError(f"{source} is not a sweep directory (no trials/ in it)")
    if out.resolve() == source.resolve():
        raise ValueError(f"{out}: a sweep directory cannot adopt its own trials")
    if not dry_run:
        out.mkdir(parents=True, exist_ok=True)
    trains = train_trials(spec)
    mapping: dict[str, str] = {}
    with contextlib.ExitStack() as locks:
        locks.enter_context(SweepLock(source))
        if not dry_run:
            locks.enter_context(SweepLock(out))
        done = {d.name: r for d in sorted((source / "trials").iterdir())
                if d.is_dir() and (r := _finished(d)) is not None}
        for old_id, rec in done.items():
            p = rec["params"]
            if p.get("type") != "train":
                continue
            if agent_absent(rec):
                log(f"not adopted: {old_id} ({p['setup']} seed {p['seed']}) and the attacks on "
                    f"it: its agent file is absent (a record adopted without its agent): adopt "
                    f"its records with --from-results {source} --records-only")
                continue
            cands = [t for t in trains if all(t.params.get(k) == p.get(k) for k in _SAME_TRAINING)]
            try:
                why = {t.id: _config_differences(source / "trials" / old_id / "run", t)
                       for t in cands}
            except ValueError as e:  # no run/config.json: nothing to compare with
                log(f"not adopted: {old_id} ({p['setup']} seed {p['seed']}): {e}")
                continue
            same = [t for t in cands if not why[t.id]]
            if not same:
                reason = ("no training trial of the spec with its env, method, seed, budget and "
                          "evaluation" if not cands else
                          "its config differs (" + "; ".join(", ".join(v) for v in why.values())
                          + ")")
                log(f"not adopted: {old_id} ({p['setup']} seed {p['seed']}): {reason}")
                continue
            new = same[0]  # several only if grid points resolve alike: they are the same trial
            mapping[old_id] = new.id
            _adopt_trial(source, out, old_id, rec, new, dry_run, log)
        agents = {t.id: t for t in trains if t.id in mapping.values()}
        planned = {t.id: t for a in agents.values()
                   for t in (attack_trials(spec, a, spec.suite, "attack")
                             + learned_trials(spec, a, None, every_extra=True))}
        for old_id, rec in done.items():
            p = rec["params"]
            if p.get("type") != "attack" or p.get("agent") not in mapping:
                continue
            agent = agents[mapping[p["agent"]]]
            new = planned.get(trial_id({**p, "agent": agent.id, "setup": agent.params["setup"]}))
            if new is not None:
                mapping[old_id] = new.id
                _adopt_trial(source, out, old_id, rec, new, dry_run, log)
    return mapping


#: Fields of a training trial's result that tell its agent: the same agent file and natural return.
_SAME_AGENT = ("agent_digest", "natural")


def adopt_results(spec: SweepSpec, out: Path, source: Path,
                  runs: dict[tuple[str, int], Path] | None = None, dry_run: bool = False,
                  log: Any = print, records_only: bool = False) -> dict[str, str]:
    """Adopt the trials recorded in ``source``'s ``results.jsonl`` into the sweep directory
    ``out`` (module docstring, ``--from-results``).

    Parameters
    ----------
    spec : SweepSpec
        The sweep that adopts (its training, suite and learned trials are planned from it).
    out : Path
        Its directory (created if absent). A trial already finished there is left alone; a
        finished training trial must hold the recorded agent and natural return.
    source : Path
        A directory with ``results.jsonl`` (only read).
    runs : dict of (method, seed) -> Path, optional
        The finished run of each recorded training trial not finished in ``out`` (or finished
        there without its agent file, which the run then supplies): its ``agent.pt`` must be
        the recorded agent (``agent_digest``), its config the trial's.
    dry_run : bool
        Report what would be adopted, write nothing.
    log : callable
        Receives one line per record adopted (or already finished) and one per recorded
        training trial that is not (with the reason: its attacks are not adopted either).
    records_only : bool
        Adopt also the recorded training trials whose agent is neither finished in ``out`` nor
        given in ``runs``, as records without their agent files (``"agent": null,
        "agent_absent": true`` in the result; ``adopted_from["agent"] == "absent"``), with
        their recorded attacks: the sweep's selection ranks them, and a trial that needs such
        an agent fails before it starts, saying how to supply the agent (``--run``).

    Returns
    -------
    dict
        ``{trial id: trial id}`` of the adopted trials (also those already there); ids are
        content-addressed, so each maps to itself.

    Raises
    ------
    FileNotFoundError
        If ``source`` has no ``results.jsonl``.
    ValueError
        If an agent in ``out`` or in a run of ``runs`` is not the one recorded, a run's config
        is not the trial's, or on a malformed record.
    RuntimeError
        If a sweep is running in ``out``.
    """
    from samdp.deep.sweep.lock import SweepLock
    from samdp.deep.sweep.records import read_results, sweep_record

    out, source = Path(out), Path(source)
    records = read_results(source)
    origin = str((source / "results.jsonl").resolve())
    with contextlib.ExitStack() as locks:
        if not dry_run:
            out.mkdir(parents=True, exist_ok=True)
            locks.enter_context(SweepLock(out))
            if records_only and not (out / "sweep.json").exists():
                # the folder holds a sweep of spec now (its run continues it with --resume)
                write_json_atomic(out / "sweep.json", sweep_record(spec))
        agents = _recorded_agents(spec, out, records, runs or {}, origin, dry_run, log,
                                  records_only)
        adopted = {t.id: t.id for t in agents}
        planned = {t.id: t for a in agents
                   for t in (attack_trials(spec, a, spec.suite, "attack")
                             + learned_trials(spec, a, None, every_extra=True))}
        for rid, rec in records.items():
            new = planned.get(rid)
            if new is None or rec["params"] != new.params:
                continue
            adopted[rid] = rid
            what = f"{rid} ({new.stage} {new.params['setup']} {new.params['attack']})"
            _write_record(out, new, rec, origin, what, dry_run, log)
    return adopted


def _recorded_agents(spec: SweepSpec, out: Path, records: dict[str, Any],
                     runs: dict[tuple[str, int], Path], origin: str, dry_run: bool,
                     log: Any, records_only: bool = False) -> list[Trial]:
    """The training trials of ``spec`` recorded in ``records`` whose agents ``out`` holds
    (checked) or a run of ``runs`` gives (adopted with their records); with ``records_only``
    also those whose agent is in neither (adopted as records without their agent files)."""
    trains = {t.id: t for t in train_trials(spec)}
    agents = []
    for rid, rec in records.items():
        p = rec["params"]
        if p.get("type") != "train":
            continue
        t = trains.get(rid)
        what = f"{rid} ({p.get('setup')} seed {p.get('seed')})"
        run = runs.get((p.get("method"), int(p.get("seed", -1))))
        done = read_done(out / "trials" / rid) if t is not None else None
        if t is None or (done is None and run is None and not records_only):
            log(f"not adopted: {what} and the attacks on it: " + (
                "no training trial of the spec has its parameters" if t is None else
                f"its agent is neither finished in {out} nor given as a run (--records-only "
                f"adopts its records without the agent)"))
            continue
        if done is not None:
            differ = [k for k in _SAME_AGENT if done["result"].get(k) != rec["result"].get(k)]
            if differ:
                raise ValueError(f"{out}/trials/{rid} holds another agent or evaluation than "
                                 f"the one {origin} was measured on ({', '.join(differ)} differ)")
        if run is not None and (done is None or agent_absent(done)):
            run = Path(run)
            _check_agent(run, t, rec["result"].get("agent_digest"),
                         f"the agent {origin} records for {what}")
            supply = done is not None  # a record adopted earlier without its agent
            if not dry_run:
                _copy_run(run, out / "trials" / rid)
            _write_record(out, t, {**rec, "result": _with_agent(rec["result"])}, origin,
                          what + (f": its agent supplied from {run}" if supply else ""),
                          dry_run, log, replace=supply, run=str(run.resolve()))
        elif done is None:  # records_only
            _write_record(out, t, {**rec, "result": _without_agent(rec["result"])}, origin,
                          what + " without its agent file", dry_run, log, agent="absent")
        else:
            _write_record(out, t, rec, origin,
                          what + (" (its agent file absent)" if agent_absent(done) else ""),
                          dry_run, log)
        agents.append(t)
    return agents


def _without_agent(result: dict[str, Any]) -> dict[str, Any]:
    """A recorded training result adopted without its agent file: the record as it is (natural
    return, ``agent_digest``), the agent named absent (:data:`AGENT_ABSENT`)."""
    return {**result, "agent": None, AGENT_ABSENT: True}


def _with_agent(result: dict[str, Any]) -> dict[str, Any]:
    """A training result whose agent file is there (``run/agent.pt``): the absent-agent marks
    of :func:`_without_agent` (from a sweep that adopted it so) removed."""
    if not result.get(AGENT_ABSENT):
        return result
    return {**{k: v for k, v in result.items() if k != AGENT_ABSENT}, "agent": "run/agent.pt"}


def _check_agent(run: Path, trial: Trial, digest: str | None, what: str) -> None:
    """Raise ValueError unless the run in ``run`` was trained with ``trial``'s config and its
    ``agent.pt`` has ``digest`` (:func:`samdp.deep.agents.agent.agent_digest`)."""
    from samdp.deep.agents.agent import agent_digest, load_agent

    _check_config(run, trial)
    have = agent_digest(load_agent(run / "agent.pt"))
    if have != digest:
        raise ValueError(f"{run}/agent.pt is not {what} (agent_digest {have}, recorded "
                         f"{digest})")


def _to_write(dest: Path, what: str, dry_run: bool, log: Any) -> bool:
    """Whether an adopted record goes into the trial directory ``dest``: not when the trial is
    finished there or on a dry run (each logged)."""
    if read_done(dest) is not None:
        log(f"already finished: {what}")
        return False
    log(("would adopt: " if dry_run else "adopted: ") + what)
    return not dry_run


def _write_record(out: Path, trial: Trial, rec: dict[str, Any], origin: str, what: str,
                  dry_run: bool, log: Any, replace: bool = False, **more_origin: str) -> None:
    """Write ``rec`` as the ``done.json`` of ``trial`` in ``out`` (unless it is finished there;
    ``replace``: even so), its ``adopted_from`` naming the results file, the record's id and
    ``more_origin``."""
    from samdp.deep.sweep.records import prepare_trial_dir

    dest = out / "trials" / trial.id
    if replace:
        log(("would adopt: " if dry_run else "adopted: ") + what)
        if dry_run:
            return
    elif not _to_write(dest, what, dry_run, log):
        return
    if dest.exists() and trial.params.get("type") == "attack":  # an unfinished attempt
        shutil.rmtree(dest)
    prepare_trial_dir(out, trial)
    write_json_atomic(dest / "done.json", {**rec, "adopted_from": {
        "results": origin, "id": rec["id"], **more_origin}}, fsync=True)


def _copy_run(run_dir: Path, trial_dir: Path) -> None:
    """Copy the files of a finished run (:data:`RUN_FILES`) into ``trial_dir/run/``, replacing
    whatever an unfinished attempt left there."""
    dest = trial_dir / "run"
    if dest.exists():
        shutil.rmtree(dest)
    dest.mkdir(parents=True)
    for name in RUN_FILES:
        if (run_dir / name).exists():
            shutil.copy2(run_dir / name, dest / name)

def _finished(trial_dir: Path) -> dict[str, Any] | None:
    """The finished-trial record of ``trial_dir``, or None (also for a damaged record, which is
    left where it is: the source directory is not written)."""
    try:
        rec = read_json_checked(trial_dir / "done.json", what="trial record", remedy="")
    except (FileNotFoundError, DamagedFileError):
        return None
    ok = isinstance(rec, dict) and rec.get("status") == "ok" and "result" in rec
    return rec if ok else None


def _adopt_trial(source: Path, out: Path, old_id: str, rec: dict[str, Any], new: Trial,
                 dry_run: bool, log: Any) -> None:
    from samdp.deep.sweep.records import prepare_trial_dir

    what = f"{old_id} -> {new.id} ({new.stage} {new.params['setup']}" + (
        f" {new.params['attack']})" if new.params.get("type") == "attack" else
        f" seed {new.params['seed']})")
    dest = out / "trials" / new.id
    if not _to_write(dest, what, dry_run, log):
        return
    if dest.exists():  # an unfinished attempt of the new trial: the finished one replaces it
        shutil.rmtree(dest)
    shutil.copytree(source / "trials" / old_id, dest, symlinks=True)
    (dest / "spec.json").unlink(missing_ok=True)
    (dest / LOCK).unlink(missing_ok=True)
    prepare_trial_dir(out, new)
    record = {**rec, "id": new.id, "params": new.params,
              "adopted_from": {"sweep": str(source.resolve()), "id": old_id}}
    write_json_atomic(dest / "done.json", record, fsync=True)


if __name__ == "__main__":
    from samdp.deep.sweep.adopt_command import main

    sys.exit(main())

"""``python -m samdp.deep.sweep SPEC.yaml ...``: the command over
:func:`samdp.deep.sweep.runner.run_sweep` (its stages, outputs, resuming and backends are
documented in :mod:`samdp.deep.sweep.runner`)."""

from __future__ import annotations

import argparse
import os
import signal
import sys
from pathlib import Path

from samdp.checks import check_value
from samdp.cli import report_errors
from samdp.deep.atomic_io import DamagedFileError
from samdp.deep.cli_args import plain_text
from samdp.deep.sweep import runner
from samdp.deep.sweep.backends import BACKENDS, make_backend
from samdp.deep.sweep.lock import SweepBusyError
from samdp.deep.sweep.progress import sweep_progress
from samdp.deep.sweep.records import finished_records
from samdp.deep.sweep.runner import check_sweep_out, default_out, run_sweep
from samdp.deep.sweep.setups import (
    group_by_setup,
    of_setups,
    plan_trials,
    select_agents,
    select_setups,
)
from samdp.deep.sweep.spec import SpecError, SweepSpec
from samdp.deep.sweep.spec_parse import load_spec
from samdp.deep.sweep.summary import format_table, summary_from_results
from samdp.deep.sweep.trials import agent_absent, write_json_atomic

__all__ = ["build_parser", "stop_on_sigint", "main"]


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m samdp.deep.sweep",
                                description=plain_text(runner.__doc__),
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


def stop_on_sigint() -> None:
    """Make SIGINT raise KeyboardInterrupt even where it was ignored at start (a job started in
    the background by a non-interactive shell inherits SIGINT ignored): ``kill -INT`` then stops a
    sweep at once, its running trials killed, instead of not at all."""
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


def _dry_run(spec: SweepSpec, out: Path, wanted: frozenset[str] | None = None) -> int:
    trains, _ = (of_setups(x, wanted) for x in plan_trials(spec))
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
    for key, agents in group_by_setup(trains).items():
        print(f"    {key}: seeds {[a.params['seed'] for a in agents]}, "
              f"overrides {agents[0].params['overrides']}")
    _dry_run_absent(spec, out, wanted, trains)
    return 0


def _dry_run_absent(spec: SweepSpec, out: Path, wanted: frozenset[str] | None,
                    trains: list) -> None:
    """The dry run's lines on agents adopted as records without their agent files
    (``adopt --records-only``): which, the trials that need them (they fail, not run), and
    whether a setup's selected agent is one of them."""
    recs = finished_records(out, trains)
    absent = {t.id for t in trains if agent_absent(recs.get(t.id))}
    if not absent:
        return
    attacks = [a for a in of_setups(plan_trials(spec)[1], wanted) if a.params["agent"] in recs]
    attack_recs = finished_records(out, attacks)
    blocked = [a for a in attacks if a.params["agent"] in absent and a.id not in attack_recs]
    selection = select_agents(spec, trains, recs, attacks, attack_recs)
    print(f"  {len(absent)} agent(s) adopted as records without their agent files; "
          f"{len(blocked)} suite trial(s) need one of them and fail without running")
    for key, agents in group_by_setup(trains).items():
        gone = [a.params["seed"] for a in agents if a.id in absent]
        if not gone:
            continue
        sel = selection[key]["selected"]
        state = ("no agent selected yet" if sel is None else
                 f"selected (median) seed {sel['seed']}, " + (
                     "its agent absent: its learned trials fail until it is supplied (adopt "
                     "--run)" if sel["id"] in absent else "its agent there"))
        print(f"    {key}: seeds {gone} without agent files; {state}")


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

"""Benchmark: our POMDP solvers against SARSOP's bound-over-time curves on the shared files.

For every file in ``../shared/pomdp-files/`` (or ``$SAMDP_SHARED/pomdp-files``) and every method,
prints the lower / upper bound at the initial belief after the time limit, the CPU time to reach
``L - 0.01 |L|`` where L is SARSOP's 20 s lower bound (last row of
``reference/sarsop-bounds.csv``), SARSOP's own time to that target (first row of its log at or above
it), their ratio, and the exact value of the extracted finite-state controller.

Timing: CPU seconds (``time.process_time``), as SARSOP's log; BLAS is limited to one thread (the
solver's default, ``solve(..., blas_threads=1)``; the environment variables below as well), so
CPU time is single-core time. The clock starts before the solver compiles the model (the file is
read before). SARSOP logs in units of 0.01 s; a logged 0 is counted as 0.01 s in the ratio.
Before the first file, one short solve loads what a solve imports lazily, so the first file's
time is not the process's start-up.

Then the generated problems of ``samdp.pomdp.generators`` (Tag, noisy mazes at discount 0.99 and
0.999, RockSample(5, 7)) and a random model of 100 states, 10 actions and 31 observations (the
shape where start-up costs that grow with ``A * O`` and a filled fast-informed-bound system
show): bounds, controller values and ``t99``, the CPU time to 99% of the run's own final lower
bound (no SARSOP curve); then the end-to-end RockSample(7, 8) check: write its ``.pomdp`` file,
read it back, solve and evaluate the controller within 60 s in all, compared with the published
21.27 (HSVI2; SARSOP 21.47).

The upper-bound column ``gap/S`` is our gap over SARSOP's 20 s gap, where SARSOP's gap is below
10% of its value (else ``-``); ``L/S-L`` is our lower bound at the end over SARSOP's 20 s one
(where that is positive).

mini-hall2 is malformed on purpose (a transition row sums to 0): it is read with
``repair=True`` (zero rows become self-loops, with a warning) and reported as "repaired".

Usage::

    python bench/pomdp_solvers.py [--time-limit 20] [--methods hsvi,perseus,pbvi] [--files a,b]
        [--no-generated]
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import csv  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from samdp.pomdp import read_pomdp, write_pomdp  # noqa: E402
from samdp.pomdp.generators import noisy_maze, rocksample, tag  # noqa: E402
from samdp.pomdp.solvers import solve  # noqa: E402
from samdp.random_models import random_pomdp  # noqa: E402

SARSOP_TICK = 0.01  # resolution of SARSOP's log, seconds


def shared_dir() -> Path:
    env = os.environ.get("SAMDP_SHARED")
    return Path(env) if env else ROOT / ".." / "shared"


def sarsop_curves(path: Path) -> dict[str, np.ndarray]:
    rows: dict[str, list] = {}
    with open(path) as f:
        for r in csv.DictReader(f):
            rows.setdefault(r["file"], []).append(
                (float(r["seconds"]), float(r["lower_bound"]), float(r["upper_bound"]))
            )
    return {k: np.asarray(v) for k, v in rows.items()}


def time_to(hist: np.ndarray, target: float) -> float | None:
    hit = np.nonzero(hist[:, 1] >= target)[0]
    return float(hist[hit[0], 0]) if hit.size else None


def _f(x: float | None, width: int, prec: int, missing: str) -> str:
    return f"{x:{width}.{prec}f}" if x is not None else f"{missing:>{width}s}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--time-limit", type=float, default=20.0, help="seconds per solver run")
    ap.add_argument("--methods", default="hsvi,perseus,pbvi")
    ap.add_argument("--files", default="", help="comma-separated file names (default: all)")
    ap.add_argument("--fsc-nodes-max", type=int, default=200_000)
    ap.add_argument("--no-generated", action="store_true", help="only the shared files")
    args = ap.parse_args()

    shared = shared_dir()
    files = sorted((shared / "pomdp-files").iterdir(), key=lambda p: p.name.lower())
    if args.files:
        want = set(args.files.split(","))
        files = [f for f in files if f.name in want]
    curves = sarsop_curves(shared / "reference" / "sarsop-bounds.csv")
    methods = args.methods.split(",")
    warm = noisy_maze(4, gamma=0.9, seed=0)
    for m in methods:  # lazy imports and one-time set-up, outside the timed solves
        solve(warm, method=m, time_limit=0.05).fsc().value(warm)

    head = (
        f"{'file':18s} {'method':8s} {'lower':>10s} {'upper':>10s} {'S-lower':>9s} "
        f"{'S-upper':>9s} {'target':>9s} {'t_ours':>7s} {'t_SARSOP':>8s} {'ratio':>6s} "
        f"{'fsc_val':>10s} {'nodes':>6s} {'fsc_ok':>6s} {'gap/S':>6s} {'L/S-L':>7s}"
    )
    print(f"# time limit {args.time_limit} s per run, CPU seconds, 1 BLAS thread")
    print(head)
    print("-" * len(head))
    summary = []
    for f in files:
        note = ""
        with warnings.catch_warnings(record=True) as w:
            warnings.simplefilter("always")
            try:
                pomdp = read_pomdp(f)
            except ValueError:
                pomdp = read_pomdp(f, repair=True)
                note = " (repaired: " + "; ".join(str(x.message)[:60] for x in w[:1]) + ")"
        cur = curves.get(f.name)
        if cur is not None:
            L = cur[-1, 1]
            target = L - 0.01 * abs(L)
            hit = np.nonzero(cur[:, 1] >= target)[0]
            t_s = max(cur[hit[0], 0], SARSOP_TICK)
            s_lo, s_up = f"{cur[-1, 1]:9.4f}", f"{cur[-1, 2]:9.4f}"
        else:
            target, t_s, s_lo, s_up = None, None, "   failed", "   failed"
        s_gap = cur[-1, 2] - cur[-1, 1] if cur is not None else None
        gap_ok = s_gap is not None and s_gap < 0.1 * abs(cur[-1, 1])
        for m in methods:
            res = solve(
                pomdp, method=m, time_limit=args.time_limit, target_gap=1e-3,
                timer=time.process_time, blas_threads=1,
            )
            t_o = time_to(res.history, target) if target is not None else None
            ratio = (t_o / t_s) if (t_o is not None and t_s) else None
            try:
                ctrl = res.fsc()
                nodes = ctrl.n_nodes
                fv = ctrl.value(pomdp) if nodes <= args.fsc_nodes_max else float("nan")
            except ValueError as e:  # pragma: no cover - reported, not hidden
                nodes, fv = 0, float("nan")
                print(f"  fsc failed: {e}")
            ok = fv >= res.lower_bound - 0.01 * abs(res.lower_bound)
            gr = res.gap / max(s_gap, 1e-12) if gap_ok else None
            lr = res.lower_bound / cur[-1, 1] if cur is not None and cur[-1, 1] > 0 else None
            summary.append((f.name, m, ratio, ok))
            print(
                f"{f.name:18s} {m:8s} {res.lower_bound:10.4f} {res.upper_bound:10.4f} {s_lo} "
                f"{s_up} {_f(target, 9, 4, 'n/a')} {_f(t_o, 7, 2, '-')} "
                f"{_f(t_s, 8, 2, 'n/a')} {_f(ratio, 6, 2, '-')} "
                f"{fv:10.4f} {nodes:6d} {'yes' if ok else 'NO':>6s} {_f(gr, 6, 2, '-')} "
                f"{_f(lr, 7, 4, '-')}{note}",
                flush=True,
            )
            note = ""
    print()
    for m in methods:
        rs = [r for (_, mm, r, _) in summary if mm == m and r is not None]
        n_t = sum(1 for (fn, mm, _, _) in summary if mm == m and fn in curves)
        miss = sum(1 for (fn, mm, r, _) in summary if mm == m and fn in curves and r is None)
        print(
            f"{m:8s}: files with a SARSOP target {n_t}; reached {len(rs)}; ratio <= 1 on "
            f"{sum(r <= 1 for r in rs)}, <= 2 on {sum(r <= 2 for r in rs)}; not reached {miss}; "
            f"FSC ok on {sum(ok for (_, mm, _, ok) in summary if mm == m)}"
        )

    if not args.no_generated:
        generated(args.time_limit, methods)


GENERATED = {
    "tag": lambda: tag(),
    "maze(12, 0.99)": lambda: noisy_maze(12, gamma=0.99, seed=0),
    "maze(16, 0.999)": lambda: noisy_maze(16, gamma=0.999, seed=0),
    "rocksample(5, 7)": lambda: rocksample(5, 7),
    "random(100, 10, 31)": lambda: random_pomdp(100, 10, 31, gamma=0.95, sparsity=0.9,
                                                observation_power=4, seed=0),
}
RS78_PUBLISHED = 21.27  # HSVI2's value for RockSample(7, 8) (Smith & Simmons 2005; SARSOP 21.47)


def generated(time_limit: float, methods: list[str]) -> None:
    """The generated problems, then the 60 s end-to-end RockSample(7, 8) check."""
    import tempfile

    print()
    print(
        f"{'problem':20s} {'method':8s} {'S':>6s} {'lower':>10s} {'upper':>10s} {'fsc_val':>10s} "
        f"{'t99':>7s}"
    )
    for name, make in GENERATED.items():
        p = make()
        for m in methods:
            res = solve(p, method=m, time_limit=time_limit, timer=time.process_time)
            fv = res.fsc().value(p)
            L = res.history[-1, 1]
            t99 = time_to(res.history, L - 0.01 * abs(L))
            print(
                f"{name:20s} {m:8s} {p.n_states:6d} {res.lower_bound:10.4f} "
                f"{res.upper_bound:10.4f} {fv:10.4f} {_f(t99, 7, 2, '-')}",
                flush=True,
            )
    budget = 60.0
    with tempfile.TemporaryDirectory() as d:
        f = Path(d) / "rocksample_7_8.pomdp"
        write_pomdp(rocksample(7, 8), f)
        t0 = time.process_time()
        p = read_pomdp(f)
        t_read = time.process_time() - t0
        reserve = 10.0  # controller extraction and exact evaluation
        res = solve(p, time_limit=budget - t_read - reserve, timer=time.process_time)
        t_solve = time.process_time() - t0 - t_read
        fv = res.fsc().value(p)
        total = time.process_time() - t0
    print(
        f"RockSample(7, 8) end to end: read {t_read:.1f} s, solve {t_solve:.1f} s, total with the "
        f"controller's evaluation {total:.1f} s (budget {budget:.0f} s); lower {res.lower_bound:.3f}, "
        f"upper {res.upper_bound:.3f}, controller {fv:.3f}; published {RS78_PUBLISHED} "
        f"({100 * (res.lower_bound / RS78_PUBLISHED - 1):+.1f}%)"
    )


if __name__ == "__main__":
    main()

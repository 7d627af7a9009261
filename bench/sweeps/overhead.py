"""Sweep infrastructure overhead and backend agreement: the same spec on every backend.

    python bench/sweeps/overhead.py                 # tests/deep/specs/toy.yaml (384 toy trials)
    python bench/sweeps/overhead.py --spec bench/sweeps/tiny.yaml   # 4 real trials

Runs the spec inline (``--workers 0``), on the local process pool and on a local Ray (if
installed), each into a fresh temporary directory, then a second time (everything skipped: the
resume cost). Prints wall times and whether every backend produced identical results.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from samdp.deep.sweep.backends import make_backend
from samdp.deep.sweep.kinds import register_kind
from samdp.deep.sweep.records import read_results
from samdp.deep.sweep.runner import run_sweep
from samdp.deep.sweep.spec_parse import load_spec

REPO = Path(__file__).resolve().parents[2]
TESTS = REPO / "tests" / "deep"
register_kind("toy", TESTS / "sweep_toy.py")  # the toy kind of the test suite


def results(out: Path) -> list:
    """(trial id, result) of every line of the sweep's results.jsonl, in file order."""
    return [(i, r["result"]) for i, r in read_results(out).items()]


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--spec", default=str(TESTS / "specs" / "toy.yaml"))
    p.add_argument("--workers", type=int, default=2)
    args = p.parse_args()
    spec = load_spec(args.spec)
    runs = [("inline", "local", 0), ("local", "local", args.workers)]
    try:
        import ray  # noqa: F401

        runs.append(("ray", "ray", args.workers))
    except ImportError:
        print("ray not installed: skipping the Ray backend")
    base = Path(tempfile.mkdtemp(prefix="sweep_overhead_"))
    got = {}
    for label, backend_name, workers in runs:
        out = base / label
        b = make_backend(backend_name, workers)
        t0 = time.perf_counter()
        res = run_sweep(spec, out, b, progress=False)
        t1 = time.perf_counter()
        again = run_sweep(spec, out, b, progress=False)
        t2 = time.perf_counter()
        b.close()
        assert res.complete and again.executed == 0
        got[label] = results(out)
        print(f"{label:>6} (workers={workers}): {res.total} trials in {t1 - t0:6.2f} s "
              f"({1000 * (t1 - t0) / res.total:7.1f} ms/trial); re-run (all skipped) "
              f"{t2 - t1:5.2f} s")
    ref = got["inline"]
    for label, r in got.items():
        print(f"{label:>6}: results identical to inline: {r == ref}")
    print(f"outputs in {base}")


if __name__ == "__main__":
    main()

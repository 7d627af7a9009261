"""Record the POMDP solvers' answers on fixed cases: ``python tests/pomdp/record_frozen.py``.

Writes ``tests/pomdp/frozen_solves.json``: for each case (a problem, a method and its settings)
the lower and upper bounds, the iteration count, the counted work, the message and the exact
value of the extracted controller, as ``float.hex`` strings (every bit), plus sha256 digests of
the alpha vectors, their actions and the bound history (times left out). The settings stop every
solve by its gap, its iteration cap or its own rule, never by the clock, so the answers do not
depend on machine load (``samdp.pomdp.solvers``'s determinism note); they may depend on the
floating-point libraries, hence the platform fingerprint beside them
(:func:`platform_fingerprint`): ``test_solvers_frozen.py`` compares only on the same one.

Run it once before a refactoring that must not change behaviour, commit the JSON, and let the
test hold the refactored code to it.
"""

from __future__ import annotations

import hashlib
import json
import platform
import sys
import warnings
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
FROZEN = HERE / "frozen_solves.json"
for _p in (HERE.parents[1], HERE.parent, HERE):  # the repository, tests/, tests/pomdp/
    if str(_p) not in sys.path:
        sys.path.insert(0, str(_p))

#: Large enough that no case below is stopped by the clock.
TIME_LIMIT = 1e5


def platform_fingerprint() -> dict:
    """What the floating-point results may depend on: numpy, scipy, the machine, AVX-512."""
    import scipy

    try:
        flags = Path("/proc/cpuinfo").read_text().split()
        avx512f = "avx512f" in flags
    except OSError:
        avx512f = None
    return {"numpy": np.__version__, "scipy": scipy.__version__,
            "machine": platform.machine(), "avx512f": avx512f}


def shared_file(name: str):
    """A file of the shared pomdp-files folder, or None when the folder is absent."""
    from test_fileformat import SHARED

    from samdp.pomdp import PomdpFormatWarning, read_pomdp

    if SHARED is None or not (SHARED / name).is_file():
        return None
    with warnings.catch_warnings():  # 1d.pomdp's rows sum to 1 within the format's tolerance
        warnings.simplefilter("ignore", PomdpFormatWarning)
        return read_pomdp(SHARED / name)


def problems() -> dict:
    """name -> zero-argument builder (None when the problem's file is absent)."""
    from tiger_model import tiger

    from samdp import random_models
    from samdp.pomdp.generators import noisy_maze, rocksample
    from samdp.pomdp.lemma2 import agent_pomdp

    def lemma2():
        rng = np.random.default_rng(7)
        sa = random_models.random_samdp(5, 3, seed=rng, gamma=0.9)
        nu = random_models.random_adversary(sa, seed=rng)
        return agent_pomdp(sa, nu)

    return {
        "tiger": tiger,
        "random_s6": lambda: random_models.random_pomdp(6, 3, 3, gamma=0.9, sparsity=0.3,
                                                        observation_power=3, seed=11),
        "maze4": lambda: noisy_maze(4, seed=1),
        "rocksample3_2": lambda: rocksample(3, 2),
        "lemma2_s5": lemma2,
        "file_1d": lambda: shared_file("1d.pomdp"),
        "file_4x3": lambda: shared_file("4x3.95.POMDP"),
        "file_cheese": lambda: shared_file("cheese.95.POMDP"),
    }


#: (case name, problem, solve keyword arguments): every method on every problem, plus a
#: finite horizon and two settings that take other paths (a batch size, HSVI options).
def cases() -> list[tuple[str, str, dict]]:
    out = []
    small = {"hsvi": dict(max_iter=40, target_gap=1e-4),
             "pbvi": dict(max_iter=30, n_beliefs=200, target_gap=1e-4),
             "perseus": dict(max_iter=15, n_beliefs=300, seed=3, target_gap=1e-4)}
    for prob in problems():
        for method, kw in small.items():
            out.append((f"{prob}/{method}", prob, dict(method=method, **kw)))
    out.append(("tiger/horizon4", "tiger", dict(horizon=4)))
    out.append(("maze4/horizon3", "maze4", dict(horizon=3, n_beliefs=100, seed=2)))
    out.append(("random_s6/perseus_batch8", "random_s6",
                dict(method="perseus", max_iter=10, n_beliefs=150, batch=8, seed=5)))
    out.append(("maze4/hsvi_options", "maze4",
                dict(method="hsvi", max_iter=25, hsvi=dict(zeta=0.3, sweep_every=2,
                                                           burst_rounds=2))))
    return out


def run_case(problem, kw: dict) -> dict:
    """Solve ``problem`` with ``kw`` and return the recorded fields."""
    from samdp.pomdp.solvers import solve

    kw = dict(kw)
    hsvi = kw.pop("hsvi", None)
    if hsvi is not None:
        from samdp.pomdp.hsvi import HSVIOptions

        kw["options"] = HSVIOptions(**hsvi)
    res = solve(problem, time_limit=TIME_LIMIT, **kw)

    def digest(a) -> str:
        a = np.ascontiguousarray(np.asarray(a))
        return hashlib.sha256(str(a.dtype).encode() + str(a.shape).encode() + a.tobytes()).hexdigest()

    rec = {
        "lower": float(res.lower_bound).hex(),
        "upper": float(res.upper_bound).hex(),
        "converged": bool(res.converged),
        "iterations": int(res.iterations),
        "work": None if res.work is None else float(res.work).hex(),
        "message": res.message,
        "alpha_vectors": digest(res.alpha_vectors),
        "actions": digest(res.actions),
        "history_bounds": digest(res.history[:, 1:]),
        "beliefs": digest(res.beliefs),
    }
    if res.horizon is None:
        from threadpoolctl import threadpool_limits

        # one BLAS thread, as inside the solve: the controller's exact value's last bits
        # otherwise depend on the threads the process happens to have (a test may set them)
        with threadpool_limits(limits=1, user_api="blas"):
            f = res.fsc()
            rec["fsc_nodes"] = int(f.n_nodes)
            rec["fsc_value"] = float(f.value(problem)).hex()
    return rec


def figure1_digests() -> dict:
    """sha256 of each file ``python -m gridworld.figure1 --out DIR`` writes (its default
    settings: HSVI stopped by its gap, well inside the time limit)."""
    import subprocess
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "fig"
        subprocess.run([sys.executable, "-m", "gridworld.figure1", "--out", str(out)],
                       cwd=HERE.parents[1], check=True, capture_output=True)
        return {f.name: hashlib.sha256(f.read_bytes()).hexdigest() for f in sorted(out.iterdir())}


def figure1_fingerprint() -> dict:
    """The platform, and matplotlib's version (it draws the figure's bytes)."""
    import matplotlib

    return {**platform_fingerprint(), "matplotlib": matplotlib.__version__}


def record() -> dict:
    builders = problems()
    out = {"platform": platform_fingerprint(), "cases": {},
           "figure1": {"platform": figure1_fingerprint(), "sha256": figure1_digests()}}
    for name, prob, kw in cases():
        problem = builders[prob]()
        if problem is None:
            print(f"{name}: skipped (file absent)", file=sys.stderr)
            continue
        out["cases"][name] = {"settings": kw, **run_case(problem, kw)}
        print(name, out["cases"][name]["lower"], out["cases"][name]["upper"], file=sys.stderr)
    return out


if __name__ == "__main__":
    FROZEN.write_text(json.dumps(record(), indent=1, sort_keys=True) + "\n")
    print(f"wrote {FROZEN}")

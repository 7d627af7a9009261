"""Learning curves of the shipped Hopper-v5 agents (PPO MLP and PPO-LSTM).

Reads the training logs (``log.csv``: one row per 2048-step iteration) of every seed's run
directory (``runs/<name>`` for seed 0, ``runs/<name>-s<k>`` for seed k) if present, else the
gzipped copy shipped in ``samdp/deep/pretrained/<name>/log.csv.gz``, and writes
``paper_figs/hopper_ppo_curve.png`` (mean stochastic-policy training return over the last 100
episodes against environment steps, the shipped seed drawn bold) plus the shipped agent's
deterministic evaluation as a marker. A PNG re-rendered with the same bytes is left as it is; one
whose content would change is refused (nothing written) unless ``--overwrite``, which sets the
old one aside as ``NAME.replaced-<time>``.

    python paper_figs/hopper_curves.py [--runs runs] [--out PATH] [--overwrite]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from samdp.cli import report_errors  # noqa: E402
from samdp.deep.workflows.training import read_run_log  # noqa: E402
from samdp.outputs import OVERWRITE_HELP, staged_files  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
NAMES = {"hopper-ppo": "PPO (MLP)", "hopper-ppo-lstm": "PPO (LSTM)"}
#: the help of ``--overwrite`` of the hopper_* figure scripts (as ``tables.py``'s)


def read_log(run: Path) -> tuple[list[float], list[float]]:
    """Steps and 100-episode mean return of each logged iteration of the run in ``run``."""
    rows = [r for r in read_run_log(run) if r.get("ep_return_100")]
    return [float(r["steps"]) for r in rows], [float(r["ep_return_100"]) for r in rows]


def run_dirs(runs: Path, name: str, needs: str = "log.csv") -> list[tuple[int, Path]]:
    """(seed, run dir) of the seeds present: ``runs/<name>`` is seed 0, ``runs/<name>-s<k>`` seed k
    (the layout of the commands in ``bench/RESULTS.md``); the seed is read from config.json. Only
    directories holding ``config.json`` and the file ``needs`` count."""
    out = []
    for d in [runs / name, *sorted(runs.glob(f"{name}-s[0-9]*"))]:
        if (d / needs).exists() and (d / "config.json").exists():
            out.append((int(json.loads((d / "config.json").read_text())["seed"]), d))
    return sorted(out)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python paper_figs/hopper_curves.py",
                                description=__doc__.split("\n")[0])
    p.add_argument("--runs", default=str(ROOT / "runs"))
    p.add_argument("--out", default=str(ROOT / "paper_figs" / "hopper_ppo_curve.png"))
    p.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)
    args = p.parse_args(argv)

    def body() -> int:
        out = Path(args.out)
        with staged_files([out], overwrite=args.overwrite, same_bytes_ok=True) as staged:
            _plot(Path(args.runs), staged[out])
        print(f"wrote {out}")
        return 0

    return report_errors(p.prog, body)


def _plot(runs: Path, out: Path) -> None:
    """The figure of every seed's learning curve into ``out``."""
    fig, ax = plt.subplots(figsize=(7.0, 4.4))
    for (name, label), color in zip(NAMES.items(), ("C0", "C1"), strict=True):
        shipped = ROOT / "samdp" / "deep" / "pretrained" / name
        dirs = run_dirs(runs, name)
        if not dirs and (shipped / "log.csv.gz").exists():
            dirs = [(int(json.loads((shipped / "config.json").read_text())["seed"]), shipped)]
        if not dirs:
            print(f"no log for {name}; skipped")
            continue
        ship_seed = (int(json.loads((shipped / "config.json").read_text())["seed"])
                     if (shipped / "config.json").exists() else None)
        for seed, d in dirs:
            steps, ret = read_log(d)
            main_line = seed == ship_seed
            ax.plot(steps, ret, color=color, lw=1.6 if main_line else 0.8,
                    alpha=1.0 if main_line else 0.45,
                    label=f"{label} seed {seed}" + (" (shipped)" if main_line else ""))
            print(f"{name} seed {seed}: {len(steps)} iterations, last step {steps[-1]:.0f}, "
                  f"last return {ret[-1]:.0f} (from {d})")
        if (shipped / "eval.json").exists():
            e = json.loads((shipped / "eval.json").read_text())
            ax.errorbar([e["agent_steps"]], [e["mean"]], yerr=[e["std"]], fmt="o", color=color,
                        capsize=4, label=f"{label} shipped, {e['episodes']} det. episodes: "
                                         f"{e['mean']:.0f} ± {e['std']:.0f}")
    ax.axhline(3167, color="gray", ls=":", lw=1)
    ax.text(0, 3200, "paper PPO, Hopper-v2: 3167", color="gray", fontsize=8)
    ax.set_xlabel("environment steps")
    ax.set_ylabel("training return (stochastic, last 100 episodes)")
    ax.set_title("Hopper-v5, samdp.deep PPO: every seed")
    ax.legend(fontsize=6.5, loc="lower right")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())

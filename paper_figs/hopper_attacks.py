"""Attacks on a shipped Hopper-v5 agent (default: the PPO agent): every attack's return, and how
fast the learned attacks get there.

Left: natural return and each attack's mean +- std over the 50 evaluation episodes of one
``bench/attacks_hopper.py`` run (its ``suite.json``). Right: the victim's return against the
adversary's training steps, for each training seed of the state-space "optimal" attack and of
PA-AD (the ``*_history.json`` files their runs save): thin lines the victim's mean return on the
adversary's training episodes (stochastic adversary), dots the held-out score of the mean
adversary each time a snapshot was scored, dashed lines the final 50-episode results. The data
behind the plot are written beside it as JSON (``runs/`` is not kept in git). Files re-rendered
with the same bytes are left as they are; a file whose content would change is refused (nothing
written) unless ``--overwrite``, which sets the old one aside as ``NAME.replaced-<time>``.

    python paper_figs/hopper_attacks.py [--suite runs/attacks_hopper_v4/suite.json] \\
        [--curves runs/attacks_hopper_v5_optimal runs/attacks_hopper_v5_paad] [--out PATH] \\
        [--overwrite]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import matplotlib

from samdp.cli import report_errors
from samdp.deep.attacks import REGISTRY, attack_names
from samdp.outputs import staged_files

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from hopper_curves import OVERWRITE_HELP  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
#: Bar labels, in the registry's column order.
LABELS = {n: REGISTRY[n].label for n in attack_names()}
COLORS = {"optimal": "C3", "paad": "C0", "optimal-memory": "C1", "paad-memory": "C2"}


def suite_bars(path: Path) -> dict:
    """``{"natural": [mean, std], "attacks": {name: [mean, std]}, "worst", "budgets"}``."""
    d = json.loads(path.read_text())
    return {"natural": [d["natural"]["mean"], d["natural"]["std"]],
            "attacks": {k: [v["mean"], v["std"]] for k, v in d["attacks"].items()},
            "worst": d["worst"], "budgets": d.get("budgets", {})}


def _history(train_seed: Any, final: float, hist: Path) -> dict:
    h = json.loads(hist.read_text())["history"]
    return {"train_seed": train_seed, "final": final, "steps": [r["steps"] for r in h],
            "victim_return": [r["victim_return"] for r in h],
            "scored": [[r["steps"], r["selection_return"]] for r in h
                       if "selection_return" in r]}


def learning_curves(bench_dirs: list[Path]) -> dict:
    """``{attack: [{"train_seed", "final", "steps", "victim_return", "scored": [[steps, ret]]}]}``
    from the ``*_history.json`` files beside each trained point's ``attack.json`` under each
    bench run's attack folders (one folder per training seed or grid point; runs whose grid
    points have no ``attack.json`` of their own: the suite's grid, ``gridNNN/``)."""
    out: dict[str, list] = {}
    for bench in bench_dirs:
        suite = json.loads((bench / "suite.json").read_text())
        for name, res in suite["attacks"].items():
            runs = []
            for point in sorted((bench / name).glob("*/attack.json")):
                hist = next(point.parent.glob("*_history.json"), None)
                if hist is not None:
                    r = json.loads(point.read_text())
                    runs.append(_history(r["settings"].get("train_seed"), r["mean"], hist))
            if not runs:
                for k, g in enumerate(res.get("grid") or []):
                    hist = next((bench / name / f"grid{k:03d}").glob("*_history.json"), None)
                    if hist is not None:
                        runs.append(_history(g["settings"].get("train_seed"), g["mean"],
                                             hist))
            if runs:
                out.setdefault(name, []).extend(runs)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python paper_figs/hopper_attacks.py",
                                description=__doc__.split("\n")[0])
    p.add_argument("--suite", default=str(ROOT / "runs/attacks_hopper_v4/suite.json"))
    p.add_argument("--curves", nargs="*", default=[str(ROOT / "runs/attacks_hopper_v5_optimal"),
                                                   str(ROOT / "runs/attacks_hopper_v5_paad")])
    p.add_argument("--out", default=str(ROOT / "paper_figs/hopper_attacks"),
                   help="the figure's path without its suffix (.json and .png are written)")
    p.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)
    args = p.parse_args(argv)
    return report_errors(p.prog, lambda: _main(args))


def _main(args: argparse.Namespace) -> int:
    out = Path(args.out)
    targets = [out.with_suffix(".json"), out.with_suffix(".png")]
    with staged_files(targets, overwrite=args.overwrite, same_bytes_ok=True) as staged:
        _write(args, *(staged[t] for t in targets))
    print(f"wrote {targets[1]} and .json")
    return 0


def _write(args: argparse.Namespace, json_path: Path, png_path: Path) -> None:
    """The figure into ``png_path`` and its data into ``json_path``."""
    suite = json.loads(Path(args.suite).read_text())
    data = {"suite": str(args.suite), "bars": suite_bars(Path(args.suite)),
            "curves": learning_curves([Path(c) for c in args.curves]),
            "agent": str(suite.get("agent", "pretrained:hopper-ppo")).removeprefix("pretrained:"),
            "eps": next(iter(suite["attacks"].values()))["eps"] if suite["attacks"] else None}
    json_path.write_text(json.dumps(data, indent=1))

    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(11.5, 4.4),
                                   gridspec_kw={"width_ratios": [1.0, 1.3]})
    bars = data["bars"]
    names = ["natural", *[k for k in LABELS if k in bars["attacks"]]]
    vals = [bars["natural"], *[bars["attacks"][k] for k in names[1:]]]
    colors = ["0.6", *[COLORS.get(k, "0.35") for k in names[1:]]]
    ax0.bar(range(len(names)), [v[0] for v in vals], yerr=[v[1] for v in vals], color=colors,
            capsize=3)
    for i, (m, sd) in enumerate(vals):
        ax0.text(i, m + sd + 40, f"{m:.0f}", ha="center", va="bottom", fontsize=8,
                 fontweight="bold" if names[i] == bars["worst"] else "normal")
    ax0.set_xticks(range(len(names)), ["Natural", *[LABELS[k] for k in names[1:]]], rotation=30)
    ax0.set_ylabel("return (50 deterministic episodes)")
    ax0.set_title(f"Hopper-v5 {data['agent']}, eps {data['eps']:g}")

    for name, runs in data["curves"].items():
        c = COLORS.get(name, "0.35")
        for k, r in enumerate(runs):
            lab = f'{LABELS[name]} (seed {r["train_seed"]})'
            pts = [(s, v) for s, v in zip(r["steps"], r["victim_return"], strict=True)
                   if v is not None]
            ax1.plot([s for s, _ in pts], [v for _, v in pts], color=c, lw=0.8,
                     alpha=0.45 if k else 0.8, ls="-" if k == 0 else ":")
            ax1.plot(*zip(*r["scored"], strict=True), "o", color=c, ms=3,
                     mfc=c if k == 0 else "white", label=f"{lab}: {r['final']:.0f}")
            ax1.axhline(r["final"], color=c, lw=0.8, ls="--", alpha=0.6)
    ax1.set_xlabel("adversary training steps")
    ax1.set_ylabel("victim return")
    ax1.set_title("learned attacks: victim return while the adversary trains")
    ax1.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    fig.savefig(png_path, dpi=130)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())

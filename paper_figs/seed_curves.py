"""Learning curves of every training seed of the multi-seed sweeps, beside each seed's natural
return and worst case, and the released agent of the same method.

One panel per multi-seed sweep (:data:`PANELS`): each seed's training return (the stochastic
policy's mean return over the last 100 training episodes, read from its run's ``log.csv``; for
ATLA and PA-ATLA the agent's own rollouts, where it acts on its co-trained adversary's sampled
perturbations) against agent steps; at the end of each curve the seed's natural return (50
deterministic episodes, a circle) and its worst case over the attacks finished so far (a
triangle, named in the legend; the full suite once the sweep is complete); the sweep's median
agent drawn bold; the released agent of the same method (``paper_figs/published_agents/
head_to_head.json``: its natural return and worst case on -v5, measured in the same protocol) as
grey lines. A sweep is read from its published folder (``paper_figs/<name>/summary.json``) or,
while it runs, from its live folder (``bench/campaign/live/<name>/``); each seed's run from the
live trial or the run kept in ``bench/campaign/`` (the ``runs`` folder of its item in
``bench/campaign/lanes.py``). A panel whose sweep or runs are absent is left out with a note.

Writes ``paper_figs/seed_curves.png`` and the same numbers as ``paper_figs/seed_curves.json``
(the curves thinned to every 10th iteration). A re-run with the same bytes is left as it is;
one whose content would change is refused unless ``--overwrite`` (the old file set aside as
``NAME.replaced-<time>``).

    python paper_figs/seed_curves.py [--overwrite]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any, NamedTuple

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from samdp.cli import report_errors  # noqa: E402
from samdp.deep.workflows.training import read_run_log  # noqa: E402
from samdp.outputs import OVERWRITE_HELP, staged_files  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench" / "campaign"))
import lanes  # noqa: E402  (bench/campaign/lanes.py: where each item keeps its runs)

#: the released agents' results, relative to the repository root
HEAD_TO_HEAD = Path("paper_figs") / "published_agents" / "head_to_head.json"


class Panel(NamedTuple):
    """One multi-seed sweep: its name (an item of bench/campaign/lanes.py; its folder in
    paper_figs/ or bench/campaign/live/), the released file of the same method (its key in
    head_to_head.json) and the panel's title."""

    sweep: str
    released: str
    title: str


PANELS = (
    Panel("hopper_v5_seeds", "atla/SAPPO/model-sappo-convex-hopper", "Hopper-v5, SA-PPO"),
    Panel("hopper_v5_pa_atla", "pa-atla/pa_atla_hopper",
          "Hopper-v5, PA-ATLA-PPO (no SA Reg)"),
    Panel("hopper_v5_pa_atla_sa", "pa-atla/pa_atla_hopper", "Hopper-v5, PA-ATLA-PPO + SA Reg"),
    Panel("hopper_v5_atla_released_lrs", "atla/ATLA-LSTM-SAPPO/model-atla-lstm-sappo-hopper",
          "Hopper-v5, ATLA-PPO (LSTM) + SA, value lr 0.01"),
    Panel("halfcheetah_v5_seeds", "atla/ATLA-LSTM-SAPPO/model-atla-lstm-sappo-halfcheetah",
          "HalfCheetah-v5, ATLA-PPO (LSTM) + SA"),
)


def sweep_folder(name: str, root: Path = ROOT) -> Path | None:
    """The folder holding sweep ``name``'s ``summary.json``: published, else live, else None."""
    for d in (root / "paper_figs" / name, root / "bench" / "campaign" / "live" / name):
        if (d / "summary.json").exists():
            return d
    return None


def seed_rows(summary: dict[str, Any]) -> list[dict[str, Any]]:
    """Per agent of the sweep's one setup (sorted by seed): seed, trial id, natural return,
    worst case over its finished attacks and that attack's name, whether the sweep selected it,
    whether every attack planned on it has finished, and the attacks run on another seed but
    not on it (``not_run``: a sweep that runs its learned attacks on the median agent only).

    Raises
    ------
    ValueError
        The summary holds other than one setup (a panel is one method on one environment).
    """
    if len(summary["setups"]) != 1:
        raise ValueError(f"a seed panel needs a sweep of one setup, got "
                         f"{[s['setup'] for s in summary['setups']]}")
    (setup,) = summary["setups"]
    selected = (setup.get("selected") or {}).get("id")
    unfinished = " ".join(setup.get("missing") or [])
    every_attack = {k for a in setup["agents"] for k in a.get("attacks", {})}
    rows = []
    for a in sorted(setup["agents"], key=lambda a: a["seed"]):
        attacks = {k: v["mean"] for k, v in a.get("attacks", {}).items()}
        worst_attack = min(attacks, key=attacks.get) if attacks else None
        rows.append({"seed": a["seed"], "id": a["id"], "natural": a["natural"]["mean"],
                     "worst": attacks.get(worst_attack), "worst_attack": worst_attack,
                     "selected": a["id"] == selected,
                     "complete": f"agent seed {a['seed']}:" not in unfinished,
                     "not_run": sorted(every_attack - set(attacks))})
    return rows


def run_dir(folder: Path, panel: Panel, method: str, row: dict[str, Any],
            root: Path = ROOT) -> Path | None:
    """Seed ``row``'s training run of ``method``: the sweep's own trial (live) or the run its
    lane item keeps in ``bench/campaign/`` (:func:`lanes.run_dir`), else None."""
    item = next((it for its in lanes.LANES.values() for it in its
                 if panel.sweep in (it.out, it.published_as)), None)
    kept = ([lanes.run_dir(item, row["seed"], method, root / "bench" / "campaign")]
            if item is not None and item.runs else [])
    for d in (folder / "trials" / row["id"] / "run", *kept):
        if (d / "log.csv").exists():
            return d
    return None


def curve(run: Path) -> tuple[list[float], list[float]]:
    """Agent steps and 100-episode mean training return of each logged iteration of ``run``."""
    rows = [r for r in read_run_log(run) if r.get("ep_return_100")]
    return [float(r["steps"]) for r in rows], [float(r["ep_return_100"]) for r in rows]


def panel_data(panel: Panel, root: Path = ROOT) -> dict[str, Any] | None:
    """The numbers of one panel (None, with a note printed, when its sweep is absent)."""
    folder = sweep_folder(panel.sweep, root)
    if folder is None:
        print(f"{panel.sweep}: no summary.json in paper_figs/ or bench/campaign/live/; left out")
        return None
    summary = json.loads((folder / "summary.json").read_text())
    seeds, method = seed_rows(summary), summary["setups"][0].get("method", "")
    for row in seeds:
        run = run_dir(folder, panel, method, row, root)
        row["steps"], row["train_return"] = curve(run) if run else ([], [])
        if run is None:
            print(f"{panel.sweep} seed {row['seed']}: no training log found; curve left out")
    h2h_file = root / HEAD_TO_HEAD
    h2h = json.loads(h2h_file.read_text()) if h2h_file.exists() else {}
    released = next((v["released"][panel.released] for v in h2h.values()
                     if panel.released in v.get("released", {})), None)
    return {"sweep": panel.sweep, "from": str(folder.relative_to(root)), "title": panel.title,
            "seeds": seeds, "released": None if released is None else {
                "file": panel.released, **{k: released.get(k) for k in
                                           ("natural", "worst", "worst_attack")}}}


def _plot(panels: list[dict[str, Any]], out: Path) -> None:
    cols = min(3, len(panels))
    rows = -(-len(panels) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(5.2 * cols, 4.4 * rows), squeeze=False)
    for ax in axes.flat[len(panels):]:
        ax.set_visible(False)
    for ax, p in zip(axes.flat[:len(panels)], panels, strict=True):
        end = max((r["steps"][-1] for r in p["seeds"] if r["steps"]), default=0.0)
        pick = " (median)" if all(r["complete"] for r in p["seeds"]) else " (median so far)"
        for i, r in enumerate(p["seeds"]):
            color, bold = f"C{i}", r["selected"]
            if r["steps"]:
                ax.plot([s / 1e6 for s in r["steps"]], r["train_return"], color=color,
                        lw=1.8 if bold else 0.9, alpha=1.0 if bold else 0.6)
            note = ("" if r["complete"] and not r["not_run"] else ", so far"
                    if not r["complete"] else f", {len(r['not_run'])} attacks not run")
            worst = ("" if r["worst"] is None else
                     f", worst {r['worst']:.0f} ({r['worst_attack']}{note})")
            ax.plot([end / 1e6], [r["natural"]], "o", color=color, ms=6 if bold else 4,
                    label=f"seed {r['seed']}{pick if bold else ''}: natural "
                          f"{r['natural']:.0f}{worst}")
            if r["worst"] is not None:
                ax.plot([end / 1e6], [r["worst"]], "v", color=color, ms=6 if bold else 4)
        rel = p["released"]
        if rel and rel["natural"] is not None:
            ax.axhline(rel["natural"], color="gray", ls="--", lw=1,
                       label=f"released: natural {rel['natural']:.0f}")
        if rel and rel["worst"] is not None:
            ax.axhline(rel["worst"], color="gray", ls=":", lw=1,
                       label=f"released: worst {rel['worst']:.0f} ({rel['worst_attack']})")
        ax.set_title(p["title"], fontsize=10)
        ax.set_xlabel("agent steps (M)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6.5, loc="lower right")
    for row in axes:
        row[0].set_ylabel("return (line: training; o natural, v worst case)")
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)


def _thinned(panels: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The panels with each curve kept at every 10th iteration and its last one."""
    out = []
    for p in panels:
        seeds = []
        for r in p["seeds"]:
            keep = sorted({*range(0, len(r["steps"]), 10), len(r["steps"]) - 1} - {-1})
            seeds.append({**r, "steps": [r["steps"][i] for i in keep],
                          "train_return": [round(r["train_return"][i], 1) for i in keep]})
        out.append({**p, "seeds": seeds})
    return out


def main(argv: list[str] | None = None, root: Path = ROOT) -> int:
    p = argparse.ArgumentParser(prog="python paper_figs/seed_curves.py",
                                description=__doc__.split("\n")[0])
    p.add_argument("--out", type=Path, default=root / "paper_figs" / "seed_curves.png",
                   help="the PNG (the JSON is written beside it)")
    p.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)
    args = p.parse_args(argv)

    def body() -> int:
        panels = [d for d in (panel_data(x, root) for x in PANELS) if d is not None]
        if not panels:
            raise FileNotFoundError("none of the seed sweeps is in paper_figs/ or "
                                    "bench/campaign/live/")
        png, js = args.out, args.out.with_suffix(".json")
        with staged_files([png, js], overwrite=args.overwrite, same_bytes_ok=True) as staged:
            _plot(panels, staged[png])
            staged[js].write_text(json.dumps(_thinned(panels), indent=1) + "\n")
        for d in panels:
            for r in d["seeds"]:
                worst = ("no attack yet" if r["worst"] is None
                         else f"worst {r['worst']:.0f} ({r['worst_attack']})")
                last = r["train_return"][-1] if r["train_return"] else float("nan")
                print(f"{d['sweep']} seed {r['seed']}: natural {r['natural']:.0f}, {worst}, "
                      f"last training return {last:.0f}")
        print(f"wrote {png} and {js}")
        return 0

    return report_errors(p.prog, body)


if __name__ == "__main__":
    sys.exit(main())

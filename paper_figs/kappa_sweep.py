"""Figure 4 of the ATLA paper: SA-PPO's natural and worst-case return against kappa.

    python paper_figs/kappa_sweep.py runs/sweeps/hopper_sappo_kappa [more sweep dirs] \
        [--env Hopper-v5] [--method sa-ppo] [--param kappa] [--reference atla-ppo-lstm-sa] \
        [--out paper_figs/out/kappa_sweep.png]

Reads the sweeps' ``summary.json`` (``python -m samdp.deep.sweep``, e.g.
``bench/sweeps/hopper_sappo_kappa.yaml``, whose ``train.grid`` sweeps ``kappa``). Each kappa is
one setup, reported by its median-robustness agent: natural return and best-attack return (the
lowest mean over every attack and setting), mean +- std over the evaluation episodes. Methods
named by ``--reference`` (in the same environment, no kappa) are drawn as horizontal lines of
their best-attack return, as the paper compares with its ATLA agents. Writes the PNG, a
``.csv`` and a ``.md`` of the plotted numbers beside it, and prints the table; kappas without data
are listed, never silently dropped. Files re-rendered with the same bytes are left as they are; a
file whose content would change is refused (nothing written) unless ``--overwrite``, which sets the
old one aside as ``NAME.replaced-<time>``.
"""

from __future__ import annotations

import argparse
import csv
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
from tables import OVERWRITE_HELP, load_setups, method_label  # noqa: E402

from samdp.cli import report_errors  # noqa: E402
from samdp.outputs import staged_files  # noqa: E402

__all__ = ["KappaPoint", "kappa_points", "plot", "main"]


@dataclass(frozen=True)
class KappaPoint:
    """One kappa: natural and best-attack (mean, std) of the median agent (None when missing)."""

    kappa: float
    natural: tuple[float, float] | None
    worst: tuple[float, float] | None
    worst_attack: str | None
    agents: int
    missing: tuple[str, ...]


def kappa_points(setups: list[dict[str, Any]], env: str | None, method: str,
                 param: str = "kappa") -> tuple[list[KappaPoint], str]:
    """The kappa curve of ``method`` on ``env`` (default: the first env that has it)."""
    rows = [s for s in setups if s["method"] == method and param in (s.get("grid_point") or {})]
    if env is None and rows:
        env = rows[0]["env"]
    rows = [s for s in rows if s["env"] == env]
    pts = []
    for s in rows:
        k = float((s.get("grid_point") or {}).get(param))
        nat, b = s.get("natural"), s.get("best_attack")
        missing = list(s.get("missing", []))
        if s.get("selected") is None:
            missing.append("no selected agent")
        pts.append(KappaPoint(k, None if nat is None else (nat["mean"], nat["std"]),
                              None if b is None else (b["mean"], b["std"]),
                              None if b is None else b["attack"], len(s.get("agents", [])),
                              tuple(missing)))
    return sorted(pts, key=lambda p: p.kappa), env or "?"


def plot(points: list[KappaPoint], refs: list[tuple[str, float]], env: str, method: str,
         out: Path, toy: bool = False) -> None:
    """Natural and worst-case return vs kappa (log x when every kappa is positive)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(4.5, 3.4))
    for key, label, color in (("natural", "natural", "tab:blue"),
                              ("worst", "under strongest attack", "tab:red")):
        pts = [p for p in points if getattr(p, key) is not None]
        if pts:
            ax.errorbar([p.kappa for p in pts], [getattr(p, key)[0] for p in pts],
                        yerr=[getattr(p, key)[1] for p in pts], marker="o", capsize=3,
                        color=color, label=f"{method} {label}")
    for i, (name, v) in enumerate(refs):
        ax.axhline(v, ls="--", color=f"C{i + 2}", label=f"{name} (strongest attack)")
    if points and all(p.kappa > 0 for p in points):
        ax.set_xscale("log")
    ax.set_xlabel("kappa (SA regulariser weight)")
    ax.set_ylabel(f"episode return, {env}")
    ax.set_title(("TOY DATA: " if toy else "") + f"{method} on {env}", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=150)
    plt.close(fig)


def _fmt(v: tuple[float, float] | None) -> str:
    return "n/a" if v is None else f"{v[0]:.0f} ± {v[1]:.0f}"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python paper_figs/kappa_sweep.py", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("sweeps", nargs="+", help="sweep output directories (with summary.json)")
    p.add_argument("--env", help="environment id (default: the first with the method)")
    p.add_argument("--method", default="sa-ppo")
    p.add_argument("--param", default="kappa", help="the swept training field")
    p.add_argument("--reference", action="append", default=[],
                   help="method drawn as a horizontal line (repeatable)")
    p.add_argument("--out", default="paper_figs/out/kappa_sweep.png")
    p.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)
    args = p.parse_args(argv)
    return report_errors(p.prog, lambda: _main(args))


def _main(args: argparse.Namespace) -> int:
    setups, notes = load_setups(args.sweeps)
    points, env = kappa_points(setups, args.env, args.method, args.param)
    for n in notes:
        print(f"note: {n}", file=sys.stderr)
    if not points:
        print(f"no data: no {args.method} setups with a {args.param} grid in {args.sweeps}",
              file=sys.stderr)
        return 1
    refs = []
    for m in args.reference:
        r = [s for s in setups if s["method"] == m and s["env"] == env and s.get("best_attack")]
        if not r:
            print(f"missing: no {m} results on {env} for the reference line", file=sys.stderr)
        refs += [(method_label(s), s["best_attack"]["mean"]) for s in r]
    toy = any(s.get("kind") == "toy" for s in setups)
    out = Path(args.out)
    targets = [out, out.with_suffix(".md"), out.with_suffix(".csv")]
    with staged_files(targets, overwrite=args.overwrite, same_bytes_ok=True) as staged:
        md = _write(points, refs, env, args, toy, *(staged[t] for t in targets))
    print(md)
    print(f"wrote {out} (+ .csv, .md)", file=sys.stderr)
    return 0


def _write(points: list[KappaPoint], refs: list[tuple[str, float]], env: str,
           args: argparse.Namespace, toy: bool, png: Path, md_path: Path, csv_path: Path) -> str:
    """The PNG, the ``.md`` and the ``.csv`` of the plotted numbers; returns the markdown."""
    plot(points, refs, env, args.method, png, toy)
    lines = [("TOY DATA (not results). " if toy else "") +
             f"{args.method} on {env}: median agent per {args.param}", "",
             f"| {args.param} | agents | natural | strongest attack | attack |",
             "|---|---|---|---|---|"]
    lines += [f"| {q.kappa:g} | {q.agents} | {_fmt(q.natural)} | {_fmt(q.worst)} | "
              f"{q.worst_attack or 'n/a'} |" for q in points]
    lines += [f"| ({name}) | | | {v:.0f} | reference |" for name, v in refs]
    miss = [f"- {args.param}={q.kappa:g}: {m}" for q in points for m in q.missing]
    if miss:
        lines += ["", "Missing data:", *miss]
    md = "\n".join(lines) + "\n"
    md_path.write_text(md)
    with open(csv_path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow([args.param, "agents", "natural_mean", "natural_std", "worst_mean",
                    "worst_std", "worst_attack"])
        for q in points:
            w.writerow([q.kappa, q.agents, *(q.natural or ("", "")), *(q.worst or ("", "")),
                        q.worst_attack or ""])
    return md


if __name__ == "__main__":
    sys.exit(main())

"""Table 2 as a figure: natural and worst-case return of every measured method, per environment.

    python paper_figs/worst_case.py                    # the sweeps shipped in paper_figs/
    python paper_figs/worst_case.py SWEEP_DIR ... [--out paper_figs/worst_case.png]

One panel per environment; per method with a selected agent, two bars: its natural return and its
return under the strongest attack of the whole suite (mean +- std over the evaluation episodes,
the attack named under the bar), as in Table 2 of ``paper_figs/tables.py``. Black marks are the
published worst cases of the same method (``paper_figs/published.json``: gym ``-v2`` on MuJoCo 1.5,
each source with its own, often weaker, attack suite: anchors, not the same measurement). Writes
the PNG and a JSON of the plotted numbers beside it: files re-rendered with the same bytes are left
as they are, a file whose content would change is refused (nothing written) unless
``--overwrite``, which sets the old one aside as ``NAME.replaced-<time>``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import tables  # noqa: E402

from samdp.deep.envs.ids import env_family  # noqa: E402

__all__ = ["worst_case_data", "plot_worst_case", "write_figure", "main"]

#: marker per published source (others: "x")
_SOURCE_MARKERS = {"ATLA Tab. 2": "_", "ATLA README": "x", "PA-AD README": "^", "WocaR Tab. 1": "v"}


def _family(env: str) -> str:
    """``"Hopper-v5"`` -> ``"Hopper"``: published -v2 rows sit beside our -v5 rows."""
    return env_family(env)


def worst_case_data(setups: list[dict[str, Any]],
                    published: str | Path = tables.PUBLISHED) -> dict[str, list[dict[str, Any]]]:
    """``{env: [bar, ...]}`` for the setups with a selected agent and a best attack; each bar is
    ``{"method", "label", "natural": [mean, std], "worst": [mean, std], "attack",
    "published": [{"source", "mean"} ...]}`` (a published range is given by its midpoint)."""
    pub_rows = [r for r in json.loads(Path(published).read_text())["rows"] if "best_attack" in r]
    out: dict[str, list[dict[str, Any]]] = {}
    for s in setups:
        b, nat = s.get("best_attack"), s.get("natural")
        if b is None or nat is None:
            continue
        pubs = []
        for r in pub_rows:
            if _family(r["env"]) == _family(s["env"]) and r["method"] == s["method"]:
                d = r["best_attack"]
                mean = sum(d["range"]) / 2 if "range" in d else float(d["mean"])
                pubs.append({"source": r["source"], "mean": mean})
        out.setdefault(s["env"], []).append({
            "method": s["method"], "label": tables.method_label(s),
            "natural": [float(nat["mean"]), float(nat["std"])],
            "worst": [float(b["mean"]), float(b["std"])], "attack": b["attack"],
            "published": pubs})
    return out


def plot_worst_case(data: dict[str, list[dict[str, Any]]], path: str | Path) -> Path:
    """Draw :func:`worst_case_data`'s bars into ``path`` (PNG); returns the path."""
    envs = list(data)
    if not envs:
        raise ValueError("no setup has a selected agent and a best attack: nothing to plot")
    width = [max(2.2, 1.1 * len(data[e])) for e in envs]
    fig, axes = plt.subplots(1, len(envs), figsize=(sum(width) + 1.0, 4.6), squeeze=False,
                             gridspec_kw={"width_ratios": width})
    seen_sources: set[str] = set()
    for ax, env in zip(axes[0], envs, strict=True):
        bars = data[env]
        xs = range(len(bars))
        ax.bar([x - 0.2 for x in xs], [b["natural"][0] for b in bars], 0.4,
               yerr=[b["natural"][1] for b in bars], color="0.75", capsize=2, label="natural")
        ax.bar([x + 0.2 for x in xs], [b["worst"][0] for b in bars], 0.4,
               yerr=[b["worst"][1] for b in bars], color="C3", capsize=2,
               label="worst case (full suite)")
        for x, b in zip(xs, bars, strict=True):
            for p in b["published"]:
                first = p["source"] not in seen_sources
                seen_sources.add(p["source"])
                ax.plot(x + 0.2, p["mean"], _SOURCE_MARKERS.get(p["source"], "x"), color="k",
                        markersize=9, mew=1.5,
                        label=f"published worst case ({p['source']}, -v2)" if first else None)
        ax.set_xticks(list(xs))
        ax.set_xticklabels([f"{b['label'].replace(' [', chr(10) + '[')}\n"
                            f"({tables.attack_label(b['attack'])})" for b in bars],
                           rotation=30, ha="right", fontsize=7)
        ax.axhline(0, color="k", lw=0.5)
        ax.set_title(env)
    axes[0][0].set_ylabel("episode return")
    legend: dict[str, Any] = {}
    for ax in axes[0]:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            legend.setdefault(lab, h)
    labels = sorted(legend, key=lambda lab: (lab.startswith("published"), lab != "natural"))
    handles = [legend[lab] for lab in labels]
    fig.legend(handles, labels, loc="upper center", ncol=min(3, len(labels)), fontsize=7,
               frameon=False)
    fig.tight_layout(rect=(0, 0, 1, 0.88))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def write_figure(dirs: list[str | Path], out: str | Path) -> Path:
    """The figure of the sweeps in ``dirs`` into ``out`` (PNG) and its numbers beside it (the
    same name, ``.json``); returns the PNG's path. Raises ValueError when nothing is measured."""
    setups, notes = tables.load_setups(list(dirs))
    data = worst_case_data(setups)
    if not data:
        raise ValueError("; ".join(notes) or "no setup has a selected agent and a best attack")
    png = plot_worst_case(data, out)
    png.with_suffix(".json").write_text(json.dumps(data, indent=1) + "\n")
    return png


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python paper_figs/worst_case.py", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("sweeps", nargs="*", help="sweep output directories (with summary.json); "
                   "default: the sweeps shipped in paper_figs/")
    p.add_argument("--out", default=str(tables.HERE / "worst_case.png"), help="the PNG to write")
    p.add_argument("--overwrite", action="store_true", help=tables.OVERWRITE_HELP)
    args = p.parse_args(argv)
    from samdp.cli import report_errors

    return report_errors(p.prog, lambda: _main(args))


def _main(args: argparse.Namespace) -> int:
    from samdp.outputs import OutputExistsError

    png = Path(args.out)
    try:
        with tables.staged_outputs(png.parent, [png.name, png.with_suffix(".json").name],
                                   overwrite=args.overwrite) as (scratch, _):
            write_figure(args.sweeps or tables.shipped_sweeps(), scratch / png.name)
    except OutputExistsError:
        raise
    except ValueError as e:
        print(f"no data: {e}", file=sys.stderr)
        return 1
    print(f"wrote {png} and {png.with_suffix('.json')}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())

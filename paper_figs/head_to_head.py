"""The authors' released agents beside ours, per environment: same simulator, episodes and attacks.

    python paper_figs/head_to_head.py       # reads paper_figs/published_agents/ and our sweeps

Reads the released agents' sweeps (``paper_figs/published_agents/<sweep>/summary.json``, written
by ``bench/published_agents.py --publish``), the authors' own adversaries against them
(``authors_adversary.json``) and our sweeps shipped in ``paper_figs/`` (:func:`tables.load_setups`),
and writes into ``paper_figs/published_agents/``:

- ``head_to_head.json``: ``{ENV_ID: {"released": {FILE_KEY: entry}, "ours": {METHOD: entry}}}``,
  each entry with ``natural``, ``worst`` and ``worst_attack`` (over every attack measured on the
  agent: our full suite, and for a released ATLA agent its authors' adversary), ``worst_paper_suite``
  (over the paper's six attacks: random, critic, MAD, Snooping, Robust Sarsa, "optimal", the
  authors' adversary counting as an "optimal"), ``attacks`` (each attack's mean), ``missing``
  (what is not measured yet), and for released files ``method``, ``published_natural`` and
  ``published_worst`` (gym -v2, the authors' own suite). Released Walker2d agents measured on
  ``v2model/Walker2d-v5`` too carry that measurement as ``on_v2_model``. A released agent given a
  fair chance (its learned attacks also on a wider grid of adversary settings, the sweeps
  ``published_agents_fair/`` and ``published_agents_more_fair/``) counts, per attack, the lower of
  the two results in ``attacks`` and so in ``worst``, and carries ``fair_chance``: ``attacks``
  (the wider grid's best point per attack), ``lowered`` (the attacks whose result comes from it)
  and ``missing``. Each released entry names its ``network`` (``mlp``/``lstm``, from the sweep's
  agent record); where it is not the one our method trains, the table's notes say so.
- ``head_to_head.md``: one table per environment (a row per method: the released agent, then our
  median agent of the same method), and ``head_to_head.png``: per environment and method, the
  worst case of the released agent and of ours, the published worst case marked.

``FILE_KEY`` is the file's path under ``released-agents/`` without ``.model``; ``METHOD`` a method
of :mod:`samdp.deep.methods`.

Run as a script, it follows the output rule: files re-rendered with the same bytes are left as
they are; a file whose content would change is refused (nothing written) unless ``--overwrite``,
which sets the old one aside as ``NAME.replaced-<time>``.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import tables  # noqa: E402

from samdp.deep.agents.published import PUBLISHED_PREFIX, released_method  # noqa: E402
from samdp.deep.envs.ids import env_family  # noqa: E402
from samdp.deep.workflows.table import Table, cell, to_markdown  # noqa: E402

__all__ = ["PAPER_SUITE", "AUTHORS_ADVERSARY", "FAIR_CHANCE_SUFFIX", "entry", "fold_fair_chance",
           "released_entries", "released_from_setups", "our_entries", "published_numbers",
           "head_to_head", "env_table", "plot", "write_all", "render", "OUTPUTS", "main"]

HERE = Path(__file__).resolve().parent
FOLDER = HERE / "published_agents"
#: the attacks of the ATLA paper's evaluation (its Table 1 and the authors' README)
PAPER_SUITE = ("random", "critic", "mad", "snooping", "rs", "optimal")
#: the column of the authors' own learned adversary against a released agent
AUTHORS_ADVERSARY = "authors-optimal"
#: where the published numbers of a released ATLA file are (its median agent's row)
_ATLA_SOURCES = ("ATLA README", tables.PAPER_TABLE2)
V2_MODEL = "v2model/"
#: the files :func:`write_all` writes into its folder
OUTPUTS = ("head_to_head.json", "head_to_head.md", "head_to_head.png")
#: the end of the name of a fair-chance sweep (``bench/published_agents.py --fair-chance``: a
#: released agents' sweep's learned attacks on a wider grid of adversary settings, on the agents
#: whose worst case stayed above the published one, e.g. ``published_agents_fair``); their
#: results are folded into the agents' entries (:func:`fold_fair_chance`), not entries of their own
FAIR_CHANCE_SUFFIX = "_fair"


def entry(natural: dict[str, Any] | None, attacks: dict[str, dict[str, Any]],
          missing: list[str] | tuple[str, ...] = ()) -> dict[str, Any]:
    """One agent's entry from its natural statistics and ``{attack: {"mean", ...}}``."""
    means = {k: float(v["mean"]) for k, v in attacks.items()}
    worst = min(means, key=lambda k: (means[k], k), default=None)
    paper = [k for k in means if k in PAPER_SUITE or k == AUTHORS_ADVERSARY]
    return {"natural": None if natural is None else float(natural["mean"]),
            "worst": None if worst is None else means[worst], "worst_attack": worst,
            "worst_paper_suite": min((means[k] for k in paper), default=None),
            "attacks": means, "missing": list(missing)}


def published_numbers(key: str, env: str, path: str | Path = tables.PUBLISHED
                      ) -> tuple[float | None, float | None, str | None]:
    """``(natural, worst, source)`` its authors published for released file ``key`` on ``env``'s
    family: the released-file measurement where there is one, else the ATLA README's row of
    its method (the released median agents), else the paper's Table 2."""
    d = json.loads(Path(path).read_text())
    own = d.get("released_files", {}).get(key)
    if own is not None:
        return float(own["natural"]["mean"]), float(own["best_attack"]["mean"]), own["source"]
    method, fam = released_method(key), env_family(env)
    for source in _ATLA_SOURCES:
        for r in d["rows"]:
            if (r["source"] == source and r["method"] == method
                    and env_family(r["env"]) == fam and "best_attack" in r):
                return float(r["natural"]["mean"]), float(r["best_attack"]["mean"]), source
    return None, None, None


def _measured(s: dict[str, Any]) -> tuple[dict[str, Any] | None, dict[str, dict[str, Any]]]:
    """A released file's setup of a sweep summary: its natural statistics and attacks, its one
    agent's own numbers where the setup has no selected agent yet (attacks under way)."""
    agent = (s.get("agents") or [{}])[0]  # one agent per released file: its own numbers
    natural = s.get("natural") or agent.get("natural")  # also before it is "selected"
    return natural, dict(s.get("attacks") or agent.get("attacks") or {})


def fold_fair_chance(attacks: dict[str, dict[str, Any]], fair: dict[str, Any]
                     ) -> tuple[dict[str, dict[str, Any]], dict[str, Any]]:
    """An agent's attacks with its fair-chance results folded in, and what they add.

    Parameters
    ----------
    attacks : dict
        ``{attack: {"mean", ...}}`` of the standard sweep (and the authors' adversary).
    fair : dict
        The agent's setup in the fair-chance sweep's summary (its attacks: each attack's best
        point of the wider grid so far).

    Returns
    -------
    attacks : dict
        Per attack name, whichever of the standard and the fair-chance result has the lower
        mean return (the standard one on a tie).
    fair_chance : dict
        ``attacks`` (``{attack: mean}``, the fair-chance results), ``lowered`` (the attacks
        whose result now comes from the wider grid, sorted) and ``missing`` (the fair-chance
        trials not finished yet, in words).
    """
    _, extra = _measured(fair)
    out = dict(attacks)
    lowered = []
    for name, a in extra.items():
        if name not in out or float(a["mean"]) < float(out[name]["mean"]):
            out[name] = a
            lowered.append(name)
    return out, {"attacks": {k: float(v["mean"]) for k, v in extra.items()},
                 "lowered": sorted(lowered), "missing": list(fair.get("missing") or ())}


def released_entries(folder: str | Path = FOLDER) -> dict[str, dict[str, dict[str, Any]]]:
    """``{ENV_ID: {FILE_KEY: entry}}`` of the released agents' sweeps under ``folder``, the
    authors' adversaries and the fair-chance sweeps (:data:`FAIR_CHANCE_SUFFIX`) included
    (:func:`released_from_setups`)."""
    folder = Path(folder)
    adv_file = folder / "authors_adversary.json"
    adversaries = json.loads(adv_file.read_text()) if adv_file.exists() else {}
    dirs = sorted(p.parent for p in folder.glob("*/summary.json"))
    fair_dirs = [d for d in dirs if d.name.endswith(FAIR_CHANCE_SUFFIX)]
    setups, _ = tables.load_setups([d for d in dirs if d not in fair_dirs])
    fair, _ = tables.load_setups(fair_dirs)
    return released_from_setups(setups, adversaries, fair, released_networks(dirs))


def released_networks(dirs: Sequence[Path]) -> dict[str, str]:
    """``{agent label: "mlp" or "lstm"}`` of the released agents the sweeps in ``dirs`` name
    (their ``sweep.json``'s ``train.agents``)."""
    out: dict[str, str] = {}
    for d in dirs:
        f = Path(d) / "sweep.json"
        if f.exists():
            for a in json.loads(f.read_text())["spec"]["train"].get("agents") or ():
                out[a["label"]] = a["network"]
    return out


def released_from_setups(setups: list[dict[str, Any]], adversaries: dict[str, dict[str, Any]],
                         fair: Sequence[dict[str, Any]] = (),
                         networks: dict[str, str] | None = None
                         ) -> dict[str, dict[str, dict[str, Any]]]:
    """``{ENV_ID: {FILE_KEY: entry}}`` of the released files among sweep-summary ``setups``.

    Parameters
    ----------
    setups : list of dict
        Setups of the released agents' sweeps' summaries (others are left out).
    adversaries : dict
        ``{"ENV/FILE_KEY": record}`` of the authors' adversaries (``authors_adversary.json``),
        counted as attack :data:`AUTHORS_ADVERSARY`.
    fair : list of dict
        Setups of the fair-chance sweeps: a file's setup with its agent measured there folds its
        attacks in (:func:`fold_fair_chance`) and gives the entry a ``fair_chance`` key; entries
        without one have none.
    networks : dict, optional
        ``{agent label: network}`` (:func:`released_networks`): each entry's ``network``
        (``"mlp"``/``"lstm"``; None where unknown).

    ``v2model/`` measurements are under their -v5 entry's ``on_v2_model``.
    """
    fair_of = {s["setup"]: s for s in fair if s.get("agents")}
    out: dict[str, dict[str, dict[str, Any]]] = {}
    v2: dict[tuple[str, str], dict[str, Any]] = {}
    for s in setups:
        if not s["method"].startswith(PUBLISHED_PREFIX):
            continue
        key, env = s["method"][len(PUBLISHED_PREFIX):], s["env"]
        natural, attacks = _measured(s)
        adv = adversaries.get(f"{env}/{key}")
        if adv is not None:
            attacks[AUTHORS_ADVERSARY] = adv["attack"]
        more = None
        if s["setup"] in fair_of:
            attacks, more = fold_fair_chance(attacks, fair_of[s["setup"]])
        e = entry(natural, attacks, s.get("missing") or ())
        if more is not None:
            e["fair_chance"] = more
        if env.startswith(V2_MODEL):
            v2[(env.removeprefix(V2_MODEL), key)] = e
            continue
        nat, worst, source = published_numbers(key, env)
        network = (networks or {}).get(s["method"])
        out.setdefault(env, {})[key] = {"method": released_method(key, network),
                                        "network": network, **e,
                                        "published_natural": nat, "published_worst": worst,
                                        "published_source": source}
    for (env, key), e in v2.items():
        if key in out.get(env, {}):
            out[env][key]["on_v2_model"] = e
    return out


def our_entries(setups: list[dict[str, Any]]) -> dict[str, dict[str, dict[str, Any]]]:
    """``{ENV_ID: {METHOD: entry}}`` of our setups with a selected agent (no training grid)."""
    out: dict[str, dict[str, dict[str, Any]]] = {}
    for s in setups:
        if s["method"].startswith(PUBLISHED_PREFIX) or s.get("grid_point") or not s.get("selected"):
            continue
        out.setdefault(s["env"], {})[s["method"]] = entry(s.get("natural"), s.get("attacks") or {},
                                                          s.get("missing") or ())
    return out


def head_to_head(released: dict[str, dict[str, dict[str, Any]]],
                 ours: dict[str, dict[str, dict[str, Any]]]) -> dict[str, dict[str, Any]]:
    """The JSON of ``head_to_head.json``: every environment of either side."""
    envs = sorted({*released, *ours}, key=tables._env_rank)
    return {env: {"released": released.get(env, {}), "ours": ours.get(env, {})} for env in envs}


def _num(x: float | None) -> dict[str, Any]:
    return cell("-" if x is None else f"{x:.0f}")


def _fair_chance_note(key: str, fair: dict[str, Any]) -> str:
    """The note under a table on a released file's fair-chance results."""
    lowered = ", ".join(fair["lowered"]) or "none"
    tail = f"; not finished: {'; '.join(fair['missing'])}" if fair["missing"] else ""
    return (f"{key}: its worst case stayed above the published one, so the learned attacks "
            f"were also run on a wider grid of adversary settings; attacks it made stronger: "
            f"{lowered}{tail}")


def _our_network(method: str) -> str | None:
    """The network our method ``method`` trains (its registry defaults), None if unknown."""
    from samdp.deep.methods import get_method

    try:
        return get_method(method).overrides.get("network")
    except (KeyError, ValueError):
        return None


def _network_note(key: str, e: dict[str, Any]) -> str:
    """The note under a table on a released agent whose network is not our method's."""
    ours = _our_network(e["method"])
    return (f"{key}: the released agent is an {e['network'].upper()} agent, where our "
            f"{e['method']} trains an {(ours or '?').upper()} agent: its row compares the "
            f"method's training, not one network")


def env_table(env: str, data: dict[str, Any]) -> Table:
    """One environment's table: per method, the released agent's row, then ours."""
    rows = []
    methods = {e["method"] for e in data["released"].values()} | set(data["ours"])
    for m in sorted(methods, key=lambda m: (tables._METHOD_RANK.get(m or "", 99), m or "")):
        label = tables.METHOD_NAMES.get(m, m) if m else "?"
        for key, e in data["released"].items():
            if e["method"] != m:
                continue
            v2 = e.get("on_v2_model", {}).get("natural")
            rows.append((cell(label), cell(f"released `{key}`"),
                         _num(e["published_natural"]), _num(e["published_worst"]),
                         _num(e["natural"]), _num(v2), _num(e["worst_paper_suite"]),
                         _num(e["worst"]), cell(e["worst_attack"] or "-"),
                         _num(e["attacks"].get(AUTHORS_ADVERSARY))))
        e = data["ours"].get(m)
        if e is not None:
            rows.append((cell(label), cell("ours (median agent)"), cell(""), cell(""),
                         _num(e["natural"]), cell(""), _num(e["worst_paper_suite"]),
                         _num(e["worst"]), cell(e["worst_attack"] or "-"), cell("")))
    header = ("method", "agent", "published natural (-v2)", "published worst (-v2)",
              f"natural ({env})", "natural (-v2 model)", "worst, paper's six attacks",
              "worst, full suite", "strongest attack", "authors' adversary")
    notes = tuple(f"{key}: not measured yet: {'; '.join(e['missing'])}"
                  for key, e in data["released"].items() if e["missing"])
    notes += tuple(_fair_chance_note(key, e["fair_chance"])
                   for key, e in data["released"].items() if "fair_chance" in e)
    notes += tuple(_network_note(key, e) for key, e in data["released"].items()
                   if e.get("network") and e["method"] and e["network"] != _our_network(e["method"]))
    caption = (f"{env}: the authors' released agents and our median agents of the same method, "
               f"measured in one protocol (50 deterministic episodes per attack, the paper's "
               f"eps; full suite: random, critic, MAD, Snooping, Robust Sarsa's grid, the learned "
               f"attacks with 2 to 4 adversary seeds, memory-aware ones on LSTM agents, and the "
               f"authors' own adversary where released). Published numbers: gym -v2 on MuJoCo "
               f"1.5, the authors' suite.")
    return Table(header, tuple(rows), caption, notes, f"tab:head_to_head_{env.split('-')[0]}")


def plot(data: dict[str, dict[str, Any]], path: str | Path) -> Path:
    """Per environment, per method: the worst case (full suite) of the released agent and of
    ours as bars, the published worst case as a black mark."""
    envs = [e for e in data if data[e]["released"] or data[e]["ours"]]
    fig, axes = plt.subplots(1, max(len(envs), 1), figsize=(4.2 * max(len(envs), 1), 3.6),
                             squeeze=False)
    for ax, env in zip(axes[0], envs, strict=False):
        d = data[env]
        methods = sorted({e["method"] for e in d["released"].values()} | set(d["ours"]),
                         key=lambda m: (tables._METHOD_RANK.get(m or "", 99), m or ""))
        for i, m in enumerate(methods):
            rel = [e for e in d["released"].values() if e["method"] == m]
            r = rel[0] if rel else None
            o = d["ours"].get(m)
            if r is not None and r["worst"] is not None:
                ax.bar(i - 0.2, r["worst"], 0.4, color="tab:gray",
                       label="released" if i == 0 else None)
            if o is not None and o["worst"] is not None:
                ax.bar(i + 0.2, o["worst"], 0.4, color="tab:blue",
                       label="ours" if i == 0 else None)
            if r is not None and r["published_worst"] is not None:
                ax.plot([i - 0.4, i], [r["published_worst"]] * 2, color="black", lw=2,
                        label="published (-v2)" if i == 0 else None)
        ax.set_xticks(range(len(methods)))
        ax.set_xticklabels([tables.METHOD_NAMES.get(m, m) for m in methods], rotation=40,
                           ha="right", fontsize=7)
        ax.axhline(0, color="black", lw=0.5)
        ax.set_title(env)
        ax.set_ylabel("worst-case return")
    handles, labels = [], []
    for ax in axes[0]:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    if handles:
        fig.legend(handles, labels, loc="upper right", fontsize=8)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_all(folder: str | Path = FOLDER) -> Path:
    """Write ``head_to_head.json``, ``.md`` and ``.png`` into ``folder``; returns the JSON path."""
    folder = Path(folder)
    ours_setups, _ = tables.load_setups(tables.shipped_sweeps())
    data = head_to_head(released_entries(folder), our_entries(ours_setups))
    folder.mkdir(parents=True, exist_ok=True)
    out = folder / "head_to_head.json"
    out.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")
    (folder / "head_to_head.md").write_text(
        "\n\n".join(to_markdown(env_table(env, d)) for env, d in data.items()) + "\n")
    plot(data, folder / "head_to_head.png")
    return out


def render(folder: str | Path, json_path: Path, md_path: Path, png_path: Path) -> dict[str, Any]:
    """:func:`write_all`'s three files from the sources in ``folder``, written to the given
    paths instead (the staging paths of the output rule in :func:`main`); returns the data."""
    ours_setups, _ = tables.load_setups(tables.shipped_sweeps())
    data = head_to_head(released_entries(Path(folder)), our_entries(ours_setups))
    json_path.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")
    md_path.write_text(
        "\n\n".join(to_markdown(env_table(env, d)) for env, d in data.items()) + "\n")
    plot(data, png_path)
    return data


def main(argv: list[str] | None = None) -> int:
    import argparse

    from samdp.cli import report_errors
    from samdp.outputs import staged_files

    ap = argparse.ArgumentParser(prog="python paper_figs/head_to_head.py",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--folder", type=Path, default=FOLDER,
                    help="the released agents' published results (default "
                         "paper_figs/published_agents)")
    ap.add_argument("--overwrite", action="store_true", help=tables.OVERWRITE_HELP)
    args = ap.parse_args(argv)

    def body() -> int:
        targets = [args.folder / n for n in OUTPUTS]
        with staged_files(targets, overwrite=args.overwrite, same_bytes_ok=True) as staged:
            render(args.folder, *(staged[t] for t in targets))
        print((args.folder / "head_to_head.md").read_text())
        return 0

    return report_errors(ap.prog, body)


if __name__ == "__main__":
    sys.exit(main())

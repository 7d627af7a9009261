"""Tables 1 and 2 of the ATLA paper (markdown + LaTeX) from one or more sweep output directories.

    python paper_figs/tables.py                       # the sweeps shipped in paper_figs/
    python paper_figs/tables.py runs/sweeps/hopper_ppo_vs_atla [more sweep dirs] \
        [--out-dir paper_figs/out] [--methods ppo,sa-ppo]

Reads each directory's ``summary.json`` (written by ``python -m samdp.deep.sweep``); with no
directory given, every ``paper_figs/*/summary.json``. Every row is one setup (env, method,
training-grid point) reported by its median-robustness agent, as in the paper's protocol.

- Table 1 (paper: ``tab:opt_attack``): natural return and the mean +- std return under each attack
  (each attack at its strongest grid setting); the strongest (lowest) attack of each row in bold.
- Table 2 (paper: ``tab:rob_model_res``): state dimension, eps, natural return and the best
  (lowest) attack return over all attacks; in each environment the most robust method (highest
  best-attack return) in bold (where two or more methods of it are measured).

Captions state the environment ids (Gymnasium ``-v5`` here; the paper used gym ``-v2`` on MuJoCo
1.5, so the numbers are not directly comparable) and the package versions recorded by the
training trials. A setup without data shows "n/a" and the notes under the table say what is
missing (untrained agents, unfinished attacks, no selected agent yet).
Published numbers (``paper_figs/published.json``: the ATLA paper's Tables 1 and 2, its authors'
repository, PA-ATLA-PPO and WocaR-PPO) follow in a separate, labelled block (``--no-published``
leaves it out): they were measured on gym ``-v2`` with MuJoCo 1.5 and other attack suites, so
they are anchors, not rows of the same table. The block ends with a comparison per environment:
PPO's natural and worst-case return beside the paper's, and our most robust method's worst case
beside the best published one.

A third table gives the run times beside Table 1 (each agent's training minutes, each attack's
minutes on the selected agent), a fourth every trial of the attacks run as several trials on the
selected agent (the learned attacks' adversary seeds; read from ``results.jsonl``): Table 1 keeps
the strongest, this one shows how far apart they are.

Writes ``table1.md``, ``table1.tex``, ``table2.md``, ``table2.tex``, ``times.md``, ``runs.md``
(and ``published.md``) into ``--out-dir`` and prints the markdown. With the shipped sweeps, the
head-to-head tables of the authors' released agents beside ours follow
(``paper_figs/head_to_head.py``, into ``paper_figs/published_agents/``).

No result is overwritten: re-rendering a file with the same bytes leaves it as it is (running this
twice changes nothing), a file whose content would change is refused, with nothing written,
unless ``--overwrite``, which sets the old one aside as ``NAME.replaced-<time>``.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from samdp.deep.agents.agent import PRETRAINED_DIR, pretrained_sources
from samdp.deep.attacks import REGISTRY, attack_names
from samdp.deep.envs.ids import env_family
from samdp.deep.methods import get_method, method_names
from samdp.deep.settings_doc import field_docs
from samdp.deep.sweep.records import read_results
from samdp.deep.workflows.table import Table, to_latex, to_markdown
from samdp.deep.workflows.table import cell as _cell
from samdp.deep.workflows.training import logged_training_time
from samdp.outputs import OVERWRITE_HELP, staged_files

__all__ = ["Table", "load_setups", "setup_folders", "table1", "table2", "table_times", "to_markdown",
           "to_latex", "main",
           "METHOD_NAMES", "attack_columns", "attack_label", "published_tables", "shipped_sweeps",
           "PUBLISHED", "write_tables", "NoData", "absent_cell", "setup_order", "comparison_table",
           "attack_runs", "table_runs", "most_robust_returns", "shipped_training_times",
           "table_files", "staged_outputs", "OVERWRITE_HELP"]

HERE = Path(__file__).resolve().parent
#: Published numbers of the paper and later baselines (gym -v2, MuJoCo 1.5).
PUBLISHED = HERE / "published.json"
#: the source of the paper's worst cases (its Table 2) in ``published.json``
PAPER_TABLE2 = "ATLA Tab. 2"

#: Row order of the methods: the paper's Table 2, then the later baselines.
METHOD_ORDER = ("ppo", "sa-ppo", "pattanaik", "atla-ppo", "ppo-lstm", "atla-ppo-lstm",
                "atla-ppo-lstm-sa", "wocar-ppo", "pa-atla-ppo", "pa-atla-ppo-lstm", "pa-atla-ppo-sa",
                "pa-atla-ppo-lstm-sa")
#: Row labels: each registered method's ``label`` (:mod:`samdp.deep.methods`; unknown methods
#: are shown by their name).
METHOD_NAMES = {m: get_method(m).label for m in method_names()}
_METHOD_RANK = {m: i for i, m in enumerate(METHOD_ORDER)}
#: Row order of the environments: the paper's.
_ENV_RANK = {e: i for i, e in enumerate(("Hopper", "Walker2d", "HalfCheetah", "Ant"))}


def _env_rank(env: str) -> tuple[int, str]:
    return _ENV_RANK.get(env_family(env), len(_ENV_RANK)), env


def attack_columns(present: set[str]) -> list[str]:
    """The attacks of ``present`` in the registry's column order; unregistered names last."""
    order = attack_names()
    return [a for a in order if a in present] + sorted(present - set(order))


def attack_label(name: str) -> str:
    """An attack's column label from the registry (its name if it is not registered)."""
    return REGISTRY[name].label if name in REGISTRY else name


def setup_folders(dirs: list[str | Path]) -> dict[str, tuple[dict[str, Any], Path]]:
    """``{setup key: (summary setup, its sweep folder)}`` over the sweeps' ``summary.json``.

    A setup in several sweeps (sweeps sharing trials) is taken from the last one that has a
    selected agent for it (the last one when none has): the rule of every table, and of which
    sweep a shipped agent's numbers come from."""
    setups: dict[str, tuple[dict[str, Any], Path]] = {}
    for d in dirs:
        p = Path(d) / "summary.json"
        if not p.exists():
            continue
        s = json.loads(p.read_text())
        for st in s.get("setups", []):
            prev = setups.get(st["setup"])
            if prev is None or st.get("selected") is not None or prev[0].get("selected") is None:
                setups[st["setup"]] = ({**st, "kind": s.get("kind", "deep")}, Path(d))
    return setups


def load_setups(dirs: list[str | Path]) -> tuple[list[dict[str, Any]], list[str]]:
    """The setups of every sweep's ``summary.json`` (:func:`setup_folders`' rule where a setup is
    in several), and notes on directories without a summary. What is unfinished is noted per
    setup (its ``missing`` list, under the tables), not per directory: a directory's other setups
    may be taken from another one."""
    notes = [f"{d}: no summary.json (sweep not run yet?)" for d in dirs
             if not (Path(d) / "summary.json").exists()]
    setups = [st for st, _ in setup_folders(dirs).values()]
    return sorted(setups, key=setup_order), notes


def setup_order(s: dict[str, Any]) -> tuple:
    """Sort key of a summary setup: the paper's environment order, then method order, then grid
    point."""
    return (_env_rank(s["env"]), _METHOD_RANK.get(s["method"], 99), s["method"],
            json.dumps(s.get("grid_point") or {}, sort_keys=True))


def method_label(s: dict[str, Any]) -> str:
    name = METHOD_NAMES.get(s["method"], s["method"])
    g = s.get("grid_point") or {}
    return name + (" [" + ", ".join(f"{k}={g[k]}" for k in sorted(g)) + "]" if g else "")


def _ms(d: dict[str, Any] | None) -> tuple[float, float] | None:
    return None if d is None else (float(d["mean"]), float(d["std"]))


def grid_notes(setups: list[dict[str, Any]]) -> list[str]:
    """What each training-grid setting named in a method label ("[key=value]") means: one note
    per (method, key), from the method's config documentation (:mod:`samdp.deep.settings_doc`);
    a method that is not registered (a toy sweep's) gets none."""
    out, seen = [], set()
    for s in setups:
        for key in sorted(s.get("grid_point") or {}):
            if (s["method"], key) in seen:
                continue
            seen.add((s["method"], key))
            try:
                docs = field_docs(get_method(s["method"]).load_trainer().config_cls)
            except ValueError:
                continue
            if docs.get(key):
                out.append(f"{key} ({METHOD_NAMES.get(s['method'], s['method'])}): {docs[key]}")
    return out


def _grid_caption(setups: list[dict[str, Any]]) -> str:
    notes = grid_notes(setups)
    return (" Settings in brackets (a training-grid point): " + " ".join(
        n if n.endswith(".") else n + "." for n in notes)) if notes else ""


def _missing_notes(setups: list[dict[str, Any]]) -> list[str]:
    out = []
    for s in setups:
        if not s.get("agents"):  # nothing trained yet: one line, not one per seed
            out.append(f"{s['setup']}: no agent trained yet ({s.get('n_agents', 0)} planned), "
                       f"the row is empty")
            continue
        for m in s.get("missing", []):
            out.append(f"{s['setup']}: {m}")
        if s.get("selected") is None:
            out.append(f"{s['setup']}: no selected agent, the row is empty")
        if s.get("mixed_versions"):
            vs = "; ".join(", ".join(f"{k} {v[k]}" for k in sorted(v)) for v in s["mixed_versions"])
            out.append(f"{s['setup']}: results measured under different package versions ({vs}): "
                       f"not comparable within the row (python -m samdp.deep.sweep.remeasure)")
    return out


def _versions_caption(setups: list[dict[str, Any]]) -> str:
    envs = sorted({s["env"] for s in setups})
    vers = next((s["versions"] for s in setups if s.get("versions")), None)
    v = ""
    if vers:
        v = " (" + ", ".join(f"{k} {vers[k]}" for k in ("gymnasium", "mujoco", "torch")
                             if k in vers) + ")"
    return (f"Environments: {', '.join(envs) or 'none'}{v}. The paper used gym -v2 environments "
            f"on MuJoCo 1.5; numbers on other versions are not directly comparable.")


def _toy_prefix(setups: list[dict[str, Any]]) -> str:
    if any(s.get("kind") == "toy" for s in setups):
        return ("TOY DATA (kind: toy, deterministic stand-ins for testing the sweep "
                "infrastructure; not results). ")
    return ""


def _agents_caption(setups: list[dict[str, Any]]) -> str:
    ns = sorted({s["n_agents"] for s in setups})
    n = " or ".join(str(x) for x in ns) or "0"
    # a sweep that ran every attack on every agent selects by the full suite (its summary's
    # selection.full_suite)
    full = sum(1 for s in setups
               if ((s.get("selection") or {}).get("full_suite") or {}).get("median"))
    rule = ("its worst return under every attack, the learned ones included" if full and
            full == len(setups) else "its worst return under random/critic/MAD/RS" + (
                "; where every agent of a setup ran every attack, under all of them"
                if full else ""))
    return (f"Each row is the median-robustness agent (ranked by {rule}) of the {n} agent(s) "
            f"trained per setup")


def absent_cell(setup: dict[str, Any], attack: str) -> str:
    """The text of a cell without a result: "= PA-AD" where the sweep skipped a memory-aware
    attack on an agent without memory (it equals that attack there), else "n/a"."""
    if attack not in setup.get("skipped", {}):
        return "n/a"
    same = getattr(REGISTRY.get(attack, None), "memoryless_equivalent", None)
    return f"= {attack_label(same)}" if same else "skipped"


def table1(setups: list[dict[str, Any]], methods: list[str] | None = None) -> Table:
    """Natural return and every attack's return per setup; lowest attack per row in bold."""
    rows_in = [s for s in setups if methods is None or s["method"] in methods]
    present = {a for s in rows_in for a in s.get("attacks", {})}
    cols = attack_columns(present)
    header = ("Env.", "eps", "Method", "Natural", *[attack_label(a) for a in cols])
    rows = []
    for s in rows_in:
        att = s.get("attacks", {})
        means = {a: att[a]["mean"] for a in cols if a in att}
        lowest = min(means.values()) if means else None
        cells = [_cell(s["env"]), _cell("n/a" if s.get("eps") is None else f"{s['eps']:g}"),
                 _cell(method_label(s)), _cell("n/a", _ms(s.get("natural")))]
        for a in cols:
            cells.append(_cell(absent_cell(s, a), _ms(att.get(a)),
                               bold=a in means and means[a] == lowest))
        rows.append(tuple(cells))
    eps_txt = ", ".join(sorted({f"{s['env']} {s['eps']:g}" for s in rows_in
                                if s.get("eps") is not None}))
    caption = (f"{_toy_prefix(rows_in)}Average episode return +- standard deviation over the "
               f"evaluation episodes, "
               f"without attack (natural) and under each attack at its strongest setting "
               f"(l_inf budget eps in normalised units: {eps_txt or 'n/a'}). In each row the "
               f"strongest (lowest) attack is bold. {_agents_caption(rows_in)}. "
               f"{_versions_caption(rows_in)}")
    return Table(header, tuple(rows), caption + _grid_caption(rows_in),
                 tuple(_missing_notes(rows_in)), "tab:opt_attack")


def most_robust_returns(setups: list[dict[str, Any]]) -> dict[str, float]:
    """``{env: highest best-attack return}`` over ``setups`` (summary setups), for each
    environment where two or more of them are measured: "most robust" compares, so an
    environment with one measured setup has none."""
    measured: dict[str, list[float]] = {}
    for s in setups:
        b = s.get("best_attack")
        if b is not None:
            measured.setdefault(s["env"], []).append(b["mean"])
    return {env: max(v) for env, v in measured.items() if len(v) > 1}


def table2(setups: list[dict[str, Any]], methods: list[str] | None = None) -> Table:
    """Natural and best-attack return per setup; per env the most robust setup in bold."""
    rows_in = [s for s in setups if methods is None or s["method"] in methods]
    header = ("Env.", "State dim.", "eps", "Method", "Natural", "Best attack", "Attack")
    best_by_env = most_robust_returns(rows_in)
    obs_dim = {s["env"]: s["obs_dim"] for s in rows_in if s.get("obs_dim")}  # an env's, any row
    rows = []
    for s in rows_in:
        b = s.get("best_attack")
        bold = b is not None and b["mean"] == best_by_env.get(s["env"])
        att = "n/a" if b is None else attack_label(b["attack"])
        rows.append((_cell(s["env"]), _cell(str(obs_dim.get(s["env"], "n/a"))),
                     _cell("n/a" if s.get("eps") is None else f"{s['eps']:g}"),
                     _cell(method_label(s), bold=bold), _cell("n/a", _ms(s.get("natural"))),
                     _cell("n/a", _ms(b), bold=bold), _cell(att)))
    caption = (f"{_toy_prefix(rows_in)}Average episode return +- standard deviation without "
               f"attack (natural) and under the strongest attack of all attacks and all their "
               f"settings (best attack; the attack column names it). In each environment the "
               f"most robust method "
               f"(highest best-attack return) is bold, where two or more methods are measured. "
               f"{_agents_caption(rows_in)}. "
               f"{_versions_caption(rows_in)}")
    return Table(header, tuple(rows), caption + _grid_caption(rows_in),
                 tuple(_missing_notes(rows_in)), "tab:rob_model_res")


def _minutes(seconds: float | None) -> str:
    return "n/a" if seconds is None else f"{seconds / 60:.1f}"


def shipped_training_times(pretrained: str | Path = PRETRAINED_DIR
                           ) -> dict[str, tuple[float, str]]:
    """``{trial id: (seconds, name)}``: the training time in the log of each shipped agent that
    comes from a sweep trial (its ``source.json``), for trainings whose run folder is gone."""
    out = {}
    for name, source in pretrained_sources(pretrained).items():
        seconds = logged_training_time(Path(pretrained) / name)
        if seconds is not None:
            out[source["trial"]] = (seconds, name)
    return out


def table_times(setups: list[dict[str, Any]], methods: list[str] | None = None,
                shipped: dict[str, tuple[float, str]] | None = None) -> Table:
    """Run times beside Table 1: per setup, each agent's training minutes and each attack's
    minutes on the selected agent. A training the summary has no time for takes it from
    ``shipped`` (:func:`shipped_training_times`) where its agent is shipped (marked *, the
    agents named in the caption)."""
    rows_in = [s for s in setups if methods is None or s["method"] in methods]
    if shipped:
        rows_in = [{**s, "agents": [_shipped_time(r, shipped) for r in s.get("agents", [])]}
                   for s in rows_in]
    from_shipped = [r["shipped_from"] for s in rows_in for r in s.get("agents", [])
                    if "shipped_from" in r]
    cols = attack_columns({a for s in rows_in for a in s.get("attacks", {})})
    header = ("Env.", "Method", "Training, per agent (seed: min)",
              *[attack_label(a) for a in cols])
    rows = []
    for s in rows_in:
        agents = sorted(s.get("agents", []), key=lambda r: r["seed"])
        train = ", ".join(f"{r['seed']}: {_minutes(r.get('train_time_s'))}"
                          f"{'*' if 'shipped_from' in r else ''}" for r in agents)
        att = s.get("attacks", {})
        rows.append((_cell(s["env"]), _cell(method_label(s)), _cell(train or "n/a"),
                     *[_cell(_minutes(att[a].get("elapsed_s")) if a in att else absent_cell(s, a))
                       for a in cols]))
    caption = (f"{_toy_prefix(rows_in)}Wall-clock minutes of the trials behind Table 1, on the "
               f"machines that ran them (shared 2-core CPU boxes: compare within a sweep, not "
               f"across machines). Training: each agent's own training clock (its log.csv; every "
               f"part of a resumed run). Attacks: on the row's selected agent, summed over the "
               f"attack's settings and adversary training seeds (a learned attack's minutes "
               f"include its training).")
    if from_shipped:
        caption += (" Training minutes marked * are those of the shipped agent's log "
                    "(samdp/deep/pretrained/NAME/log.csv.gz, for "
                    f"{', '.join(f'`pretrained:{n}`' for n in from_shipped)}): the sweep kept "
                    "no log of that run.")
    untimed = [f"{s['setup']} seed {r['seed']}" for s in rows_in for r in s.get("agents", [])
               if r.get("train_time_s") is None]
    notes = (f"training time n/a: {', '.join(untimed)} (no training log was there when the "
             f"sweep's results were summarised)",) if untimed else ()
    return Table(header, tuple(rows), caption, notes, "tab:run_times")


def _shipped_time(agent: dict[str, Any], shipped: dict[str, tuple[float, str]]
                  ) -> dict[str, Any]:
    """``agent`` with the training time of its shipped copy when it has none (``shipped_from``
    names that copy)."""
    if agent.get("train_time_s") is not None or agent.get("id") not in shipped:
        return agent
    seconds, name = shipped[agent["id"]]
    return {**agent, "train_time_s": seconds, "shipped_from": name}


def sweep_records(dirs: list[str | Path]) -> dict[str, dict[str, Any]]:
    """Every trial record of the sweeps in ``dirs``, by trial id, read from their
    ``results.jsonl`` (:func:`samdp.deep.sweep.records.read_results`; trial ids are
    content-addressed, so the sweeps' results merge). A directory without ``results.jsonl``
    adds nothing."""
    records: dict[str, dict[str, Any]] = {}
    for d in dirs:
        if (Path(d) / "results.jsonl").exists():
            records.update(read_results(d))
    return records


def attack_runs(records: dict[str, dict[str, Any]], setups: list[dict[str, Any]]
                ) -> dict[str, dict[str, list[dict[str, Any]]]]:
    """Every trial of every attack on each setup's selected agent, from ``records`` (trial
    records by id, :func:`sweep_records`): ``{setup: {attack: [{"params", "mean", "std",
    "elapsed_s"}, ...]}}`` in records order."""
    on_agent: dict[str, list[dict[str, Any]]] = {}
    for r in records.values():
        if r["params"].get("type") == "attack":
            on_agent.setdefault(r["params"].get("agent"), []).append(r)
    out: dict[str, dict[str, list[dict[str, Any]]]] = {}
    for s in setups:
        sel = (s.get("selected") or {}).get("id")
        for r in on_agent.get(sel, []) if sel is not None else []:
            p, a = r["params"], r["result"]["attack"]
            out.setdefault(s["setup"], {}).setdefault(p["attack"], []).append(
                {"params": p.get("params") or {}, "mean": float(a["mean"]),
                 "std": float(a["std"]), "elapsed_s": r.get("elapsed_s")})
    return out


def _run_label(params: dict[str, Any], varying: list[str]) -> str:
    if varying == ["train_seed"]:
        return f"seed {params['train_seed']}"
    return ", ".join(f"{k}={params.get(k)}" for k in varying) or "run"


def table_runs(setups: list[dict[str, Any]], runs: dict[str, dict[str, list[dict[str, Any]]]],
               methods: list[str] | None = None) -> Table:
    """Each attack that ran as several trials on a row's selected agent (a learned attack's
    adversary training seeds): every trial's return, the strongest (what Table 1 reports) and
    the gap between the weakest and the strongest trial's mean."""
    rows = []
    for s in setups:
        if methods is not None and s["method"] not in methods:
            continue
        by_attack = runs.get(s["setup"], {})
        for name in attack_columns(set(by_attack)):
            rs = by_attack[name]
            if len(rs) < 2:
                continue
            keys = sorted({k for r in rs for k in r["params"]})
            varying = [k for k in keys if len({json.dumps(r["params"].get(k), sort_keys=True)
                                               for r in rs}) > 1]
            low = min(rs, key=lambda r: r["mean"])
            text = "; ".join(f"{_run_label(r['params'], varying)}: {r['mean']:.0f} +- "
                             f"{r['std']:.0f}" for r in rs)
            rows.append((_cell(s["env"]), _cell(method_label(s)), _cell(attack_label(name)),
                         _cell(text), _cell("n/a", (low["mean"], low["std"])),
                         _cell(f"{max(r['mean'] for r in rs) - low['mean']:.0f}")))
    caption = ("Attacks run as several trials on a row's selected agent (a learned attack: one "
               "adversary per training seed): every trial's mean +- std return over the "
               "evaluation episodes, the strongest (lowest: the one Tables 1 and 2 report) and "
               "the gap between the weakest and the strongest trial's mean, how far one "
               "adversary's figure can be from the strongest one found.")
    return Table(("Env.", "Method", "Attack", "Trials", "Strongest", "Gap"), tuple(rows),
                 caption, (), "tab:attack_runs")


def shipped_sweeps(root: Path = HERE) -> list[Path]:
    """The sweep result directories shipped under ``root`` (those with a ``summary.json``)."""
    return sorted(p.parent for p in root.glob("*/summary.json"))


def _published_cell(d: dict[str, Any] | None, bold: bool = False) -> dict[str, Any]:
    if d is None:
        return _cell("n/a")
    if "range" in d:
        return _cell(f"{d['range'][0]:g}-{d['range'][1]:g}", bold=bold)
    if "std" in d:
        return _cell("n/a", (float(d["mean"]), float(d["std"])), bold=bold)
    return _cell(f"{d['mean']:g}", bold=bold)


def published_tables(path: str | Path = PUBLISHED) -> tuple[Table, Table]:
    """The published numbers as two tables: every attack (rows with per-attack returns) and the
    worst case (rows with a best-attack return), each row naming its source."""
    doc = json.loads(Path(path).read_text())
    rows = doc["rows"]
    legend = " Sources: " + "; ".join(f"{k}: {v}" for k, v in doc["sources"].items()) + "."
    src_rank = {k: i for i, k in enumerate(doc["sources"])}
    def order(r: dict[str, Any]) -> tuple:
        return (_env_rank(r["env"]), src_rank.get(r["source"], 99),
                _METHOD_RANK.get(r["method"], 99))

    with_att = sorted((r for r in rows if "attacks" in r), key=order)
    cols = attack_columns({a for r in with_att for a in r["attacks"]} - {"heuristic"})
    cols += ["heuristic"] if any("heuristic" in r["attacks"] for r in with_att) else []
    t1_rows = []
    for r in with_att:
        means = [r["attacks"][a]["mean"] for a in cols if a in r["attacks"]]
        t1_rows.append((_cell(r["env"]), _cell(f"{r['eps']:g}"),
                        _cell(METHOD_NAMES.get(r["method"], r["method"])),
                        _published_cell(r.get("natural")),
                        *[_published_cell(r["attacks"].get(a),
                                          bold=a in r["attacks"]
                                          and r["attacks"][a]["mean"] == min(means))
                          for a in cols],
                          _cell(r["source"])))
    label = {"heuristic": "heuristic (best of)"}
    t1 = Table(("Env.", "eps", "Method", "Natural", *[label.get(a, attack_label(a)) for a in cols],
                "Source"), tuple(t1_rows),
               "PUBLISHED NUMBERS (gym -v2 on MuJoCo 1.5, the authors' attack suites and agents; "
               "not directly comparable with the tables above): every attack." + legend,
               (), "tab:published_attacks")
    t2_rows = []
    for r in sorted((r for r in rows if "best_attack" in r), key=order):
        t2_rows.append((_cell(r["env"]), _cell(str(r.get("obs_dim", ""))), _cell(f"{r['eps']:g}"),
                        _cell(METHOD_NAMES.get(r["method"], r["method"])),
                        _published_cell(r.get("natural")), _published_cell(r["best_attack"]),
                        _cell(r["source"])))
    t2 = Table(("Env.", "State dim.", "eps", "Method", "Natural", "Worst case", "Source"),
               tuple(t2_rows),
               "PUBLISHED NUMBERS (gym -v2 on MuJoCo 1.5; each source's own attack suite, so a "
               "worst case is only as strong as that suite): natural and worst-case returns." + legend,
               (), "tab:published_worst")
    return t1, t2


class NoData(ValueError):
    """The sweep directories hold no setup to tabulate."""


def write_tables(dirs: list[str | Path], out_dir: str | Path, methods: list[str] | None = None,
                 published: bool = True) -> str:
    """Write ``table1.md/.tex``, ``table2.md/.tex``, ``times.md``, ``runs.md`` (and, with
    ``published``, ``published.md``) of the sweeps in ``dirs`` into ``out_dir``; returns the
    markdown of all of them, headed. Raises :class:`NoData` when the directories hold no setup."""
    setups, notes = load_setups(list(dirs))
    if not setups:
        raise NoData("; ".join(notes) or "the sweeps hold no setups")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    parts = []
    for i, t in ((1, table1(setups, methods)), (2, table2(setups, methods))):
        if notes:
            t = Table(t.header, t.rows, t.caption, (*notes, *t.notes), t.label)
        md = to_markdown(t)
        (out / f"table{i}.md").write_text(md)
        (out / f"table{i}.tex").write_text(to_latex(t))
        parts.append(f"## Table {i}\n\n{md}")
    md = to_markdown(table_times(setups, methods, shipped_training_times()))
    (out / "times.md").write_text(md)
    parts.append(f"## Run times\n\n{md}")
    md = to_markdown(table_runs(setups, attack_runs(sweep_records(list(dirs)), setups), methods))
    (out / "runs.md").write_text(md)
    parts.append(f"## Every adversary of the learned attacks\n\n{md}")
    if published:
        chosen = [s for s in setups if methods is None or s["method"] in methods]
        md = "\n\n".join(to_markdown(t) for t in (*published_tables(),
                                                   comparison_table(chosen)))
        (out / "published.md").write_text(md)
        parts.append(f"## Published numbers (other simulator versions, other attack suites)\n\n{md}")
    return "\n\n".join(parts)


def comparison_table(setups: list[dict[str, Any]], path: str | Path = PUBLISHED) -> Table:
    """Per environment: PPO's natural and worst-case return beside the paper's, and the most
    robust measured method's worst case beside the best published worst case of any method
    (a published range counts by its lower end)."""
    rows_pub = [r for r in json.loads(Path(path).read_text())["rows"] if "best_attack" in r]

    def low(d: dict[str, Any]) -> float:
        return float(d["range"][0]) if "range" in d else float(d["mean"])

    envs = sorted({s["env"] for s in setups}, key=_env_rank)
    rows = []
    for env in envs:
        fam = env_family(env)
        mine = [s for s in setups if s["env"] == env and s.get("best_attack") is not None]
        ppo = next((s for s in mine if s["method"] == "ppo"), None)
        pub = [r for r in rows_pub if env_family(r["env"]) == fam]
        pub_ppo = next((r for r in sorted(pub, key=lambda r: r["source"] != PAPER_TABLE2)
                        if r["method"] == "ppo"), None)
        best = max(mine, key=lambda s: s["best_attack"]["mean"], default=None)
        best_pub = max(pub, key=lambda r: low(r["best_attack"]), default=None)
        rows.append((
            _cell(env),
            _cell("n/a", _ms(ppo["natural"]) if ppo else None),
            _cell("n/a" if pub_ppo is None else f"{pub_ppo['natural']['mean']:g}"),
            _cell("n/a", _ms(ppo["best_attack"]) if ppo else None),
            _cell("n/a" if pub_ppo is None else f"{low(pub_ppo['best_attack']):g}"),
            _cell("n/a" if best is None else method_label(best)),
            _cell("n/a", _ms(best["best_attack"]) if best else None),
            _cell("n/a" if best_pub is None else
                  f"{low(best_pub['best_attack']):g} "
                  f"({METHOD_NAMES.get(best_pub['method'], best_pub['method'])}, "
                  f"{best_pub['source']})")))
    header = ("Env.", "PPO natural", "paper", "PPO worst case", "paper", "most robust (ours)",
              "its worst case", "best published worst case")
    caption = ("Our numbers (Gymnasium -v5, the full attack suite) beside the published ones (gym "
               "-v2 on MuJoCo 1.5, each source's own attack suite; the paper's PPO row is ATLA "
               "Table 2's, a range counts by its lower end): not the same measurement, an "
               "anchor. Most robust: the measured method with the highest worst case.")
    return Table(header, tuple(rows), caption, (), "tab:against_published")


def table_files(published: bool = True) -> tuple[str, ...]:
    """The names of the files :func:`write_tables` writes."""
    names = ("table1.md", "table1.tex", "table2.md", "table2.tex", "times.md", "runs.md")
    return (*names, "published.md") if published else names


#: the help of the figure scripts' ``--overwrite``


@contextmanager
def staged_outputs(folder: str | Path, names: Sequence[str], *, overwrite: bool = False,
                   also: Sequence[Path] = ()) -> Iterator[tuple[Path, dict[Path, Path]]]:
    """The output rule for a script whose library writer puts the files ``names`` into one
    folder (:func:`write_tables`, ``worst_case.write_figure``): yields a scratch folder to give
    the writer and the staging paths of ``also`` (more files, written by the body itself); when
    the body returns, each file is put in place by :func:`samdp.outputs.staged_files` with
    identical bytes allowed (a file that would change is refused, nothing moved, unless
    ``overwrite``, which sets the old one aside). When the body raises, nothing is moved."""
    folder = Path(folder)
    targets = [folder / n for n in names]
    with staged_files([*targets, *also], overwrite=overwrite, same_bytes_ok=True) as staged:
        with tempfile.TemporaryDirectory(prefix=".scratch-", dir=folder) as d:
            yield Path(d), {p: staged[p] for p in also}
            for t in targets:
                f = Path(d) / t.name
                if f.exists():
                    shutil.move(f, staged[t])


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python paper_figs/tables.py", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("sweeps", nargs="*", help="sweep output directories (with summary.json); "
                   "default: the sweeps shipped in paper_figs/")
    p.add_argument("--out-dir", default="paper_figs/out", help="where the .md/.tex files go")
    p.add_argument("--methods", help="comma-separated methods to include (default: all)")
    p.add_argument("--no-published", action="store_true",
                   help="leave out the block of published numbers")
    p.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)
    args = p.parse_args(argv)
    from samdp.cli import report_errors

    return report_errors(p.prog, lambda: _main(args))


def _main(args: argparse.Namespace) -> int:
    methods = args.methods.split(",") if args.methods else None
    hh = None
    if not args.sweeps and not args.no_published:
        import head_to_head  # the released agents beside ours (reads this module's tables)

        if any(head_to_head.FOLDER.glob("*/summary.json")):
            hh = head_to_head
    also = [hh.FOLDER / n for n in hh.OUTPUTS] if hh is not None else []
    out_dir = Path(args.out_dir)
    try:  # one commit for the tables and the head-to-head: all of them or nothing
        with staged_outputs(out_dir, table_files(not args.no_published), also=also,
                            overwrite=args.overwrite) as (scratch, staged):
            md = write_tables(args.sweeps or shipped_sweeps(), scratch, methods,
                              published=not args.no_published)
            if hh is not None:
                hh.render(hh.FOLDER, *(staged[p] for p in also))
                hh_md = staged[hh.FOLDER / "head_to_head.md"].read_text()
    except NoData as e:
        print(f"no data: {e}", file=sys.stderr)
        return 1
    print(md)
    print(f"wrote the tables into {args.out_dir}", file=sys.stderr)
    if hh is not None:
        print("\n## The authors' released agents beside ours\n\n" + hh_md)
        print(f"wrote {hh.FOLDER / 'head_to_head.md'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Figure 1 of the ATLA paper, from our exact machinery: ``python -m gridworld.figure1 [--out DIR]``.

(a) Policy iteration's optimal policy and values; its path reaches the target (return +1).
(b) The exact optimal adversary for that policy (Lemma 1 + policy iteration): which neighbour it
    shows at each cell and its values; under it the agent loops through a trap forever.
(c) A finite-state controller for the agent's POMDP under that same adversary (Lemma 2 + our
    HSVI solver, time-limited): it reaches the target again; no memoryless policy can.

Writes ``figure1.png``, ``figure1.pdf``, ``figure1_fsc.png`` (the controller as a graph) and
``figure1.json`` into DIR (default ``paper_figs/``), and prints the numbers as a table. The files
are the same bytes on every run (no timings in the JSON unless ``--timings``; fixed PDF and PNG
metadata), so re-running leaves a clean git tree.
"""

from __future__ import annotations

import argparse
import json
import re
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from samdp import AdversaryResult, MDPSolveResult, policy_iteration
from samdp.pomdp.fsc import FiniteStateController
from samdp.pomdp.lemma2 import AgentPOMDP, agent_pomdp
from samdp.pomdp.solvers import SolveResult, solve
from samdp.robust import evaluate_fsc

from .env import ACTION_NAMES, MOVES, GridWorld, Rollout
from .layouts import PAPER
from .memoryless import MemorylessResult, best_memoryless_policy

__all__ = ["Figure1", "compute", "solve_fsc", "fsc_rollout", "draw", "draw_fsc", "main"]

HORIZON = 100
#: Metadata written into the figures: no creation date, so every run writes the same bytes.
PDF_METADATA = {"CreationDate": None, "ModDate": None}
PNG_METADATA = {"Software": None}


@dataclass(frozen=True)
class Figure1:
    """Everything the figure shows, computed exactly (except the solver's time-limited search).

    Attributes
    ----------
    world : GridWorld
    natural : MDPSolveResult
        Policy iteration on the MDP.
    natural_rollout, attacked_rollout, fsc_rollout : Rollout
        ``HORIZON``-step trajectories from the start.
    attack : AdversaryResult
        Lemma 1's optimal adversary for ``natural.policy``.
    agent : AgentPOMDP
        Lemma 2's POMDP for that adversary (initial belief: the start cell).
    solve : SolveResult
        The solver's run on ``agent`` (bounds on the Lemma-2 value).
    fsc : FiniteStateController
        Lemma 2 timing (start node chosen by the first observation), observations of ``agent``.
    fsc_value : float
        Its exact value from the start under the adversary.
    memoryless : MemorylessResult
        The best memoryless deterministic policy under the adversary (exact search).
    seconds : dict
        Wall time of each part.
    """

    world: GridWorld
    natural: MDPSolveResult
    natural_rollout: Rollout
    attack: AdversaryResult
    attacked_rollout: Rollout
    agent: AgentPOMDP
    solve: SolveResult
    fsc: FiniteStateController
    fsc_value: float
    fsc_rollout: Rollout
    memoryless: MemorylessResult
    seconds: dict

    def summary(self, timings: bool = False) -> dict:
        """The numbers of ``figure1.json``; wall times (seconds) only with ``timings``."""
        w = self.world
        cells = lambda states: [list(w.cells[int(s)]) for s in states]  # noqa: E731
        out = {
            "layout": w.layout,
            "gamma": w.gamma,
            "start": list(w.cells[w.start]),
            "target": list(w.cells[w.target]),
            "traps": cells(w.traps),
            "natural_return": self.natural_rollout.undiscounted_return,
            "natural_value": float(self.natural.values[w.start]),
            "natural_path": cells(self.natural_rollout.states),
            "attacked_return_100": self.attacked_rollout.undiscounted_return,
            "attacked_value": float(self.attack.agent_values[w.start]),
            "adversary_value": float(self.attack.adversary_values[w.start]),
            "attacked_reaches_target": self.attacked_rollout.reached_target,
            "attacked_trap_entries_100": int((self.attacked_rollout.rewards < 0).sum()),
            "attack_cycle": cells(self.attacked_rollout.cycle),
            "attacked_path_head": cells(self.attacked_rollout.states[:12]),
            "fsc_nodes": int(self.fsc.n_nodes),
            "fsc_value": self.fsc_value,
            "fsc_return_100": self.fsc_rollout.undiscounted_return,
            "fsc_path": cells(self.fsc_rollout.states),
            "fsc_node_sequence": [int(n) for n in self.fsc_rollout.nodes],
            "solver": {
                "method": self.solve.method,
                "lower_bound": self.solve.lower_bound,
                "upper_bound": self.solve.upper_bound,
                "message": self.solve.message,
            },
            "best_memoryless_value": self.memoryless.value,
            "best_memoryless_policy_search_nodes": self.memoryless.nodes_searched,
            "horizon": HORIZON,
        }
        if timings:
            out["solver"]["seconds"] = self.solve.elapsed
            out["seconds"] = dict(self.seconds)
        return out


def solve_fsc(
    agent: AgentPOMDP, time_limit: float = 5.0, target_gap: float = 1e-6, method: str = "hsvi"
) -> tuple[SolveResult, FiniteStateController]:
    """Solve Lemma 2's POMDP and return the solver's result with its Lemma-2-timing controller.

    ``target_gap`` is in units of the agent's value.
    """
    res = solve(agent, method=method, time_limit=time_limit, target_gap=target_gap)
    return res, res.fsc()


def fsc_rollout(
    world: GridWorld, fsc: FiniteStateController, agent: AgentPOMDP, adversary: np.ndarray,
    horizon: int = HORIZON,
) -> Rollout:
    """The controller's (deterministic) trajectory from the start under ``adversary``."""
    obs_of = agent.observation_of_state()
    return world.rollout_controller(
        action_of_node=lambda n: int(fsc.actions[n]),
        next_node=lambda n, _a, s_hat: int(fsc.transitions[n, obs_of[s_hat]]),
        first_node=lambda s_hat: int(fsc.start_from_observation[obs_of[s_hat]]),
        adversary=adversary,
        horizon=horizon,
    )


def compute(layout: str = PAPER, time_limit: float = 5.0, method: str = "hsvi") -> Figure1:
    """All numbers of Figure 1 for ``layout``."""
    sec = {}
    t0 = time.perf_counter()
    world = GridWorld(layout)
    natural = policy_iteration(world.mdp)
    nat = world.rollout(natural.policy, horizon=HORIZON)
    sec["policy_iteration"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    attack = world.samdp.optimal_adversary(natural.policy)
    att = world.rollout(natural.policy, attack.adversary, horizon=HORIZON)
    sec["optimal_adversary"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    agent = agent_pomdp(world.samdp, attack.adversary, initial_belief=world.initial_belief)
    res, fsc = solve_fsc(agent, time_limit=time_limit, method=method)
    fsc_value = fsc.value(agent)
    run = fsc_rollout(world, fsc, agent, attack.adversary)
    sec["pomdp_solve"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    # the same value by an independent linear solve (samdp.robust)
    check = evaluate_fsc(world.samdp, fsc, attack.adversary, agent.observation_states,
                         world.initial_belief)
    if abs(check - fsc_value) > 1e-8:
        raise RuntimeError(f"FSC value disagrees between evaluators: {fsc_value} vs {check}")
    sec["fsc_check"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    mem = best_memoryless_policy(world, attack.adversary)
    sec["best_memoryless"] = time.perf_counter() - t0
    return Figure1(world, natural, nat, attack, att, agent, res, fsc, float(fsc_value), run,
                   mem, sec)


# ------------------------------------------------------------------------------------ drawing
def _center(world: GridWorld, s: int) -> tuple[float, float]:
    r, c = world.cells[int(s)]
    return c + 0.5, world.height - r - 0.5


def _draw_board(ax, world: GridWorld) -> None:
    from matplotlib.patches import Circle, Polygon, Rectangle

    H, W = world.height, world.width
    ax.set_xlim(-0.05, W + 0.05)
    ax.set_ylim(-0.45, H + 0.05)
    ax.set_aspect("equal")
    ax.axis("off")
    for r in range(H):
        for c in range(W):
            wall = world.rows[r][c] == "#"
            ax.add_patch(Rectangle((c, H - r - 1), 1, 1, facecolor="#555555" if wall else "white",
                                   edgecolor="#bbbbbb", linewidth=1.0, zorder=0))
    for s in world.traps:
        x, y = _center(world, s)
        ax.add_patch(Polygon([(x - 0.3, y - 0.26), (x + 0.3, y - 0.26), (x, y + 0.3)],
                             closed=True, facecolor="#2ca02c", alpha=0.45, zorder=1))
    x, y = _center(world, world.target)
    ax.add_patch(Circle((x, y), 0.34, facecolor="#1f77b4", alpha=0.55, zorder=1))
    x, y = _center(world, world.start)
    ax.add_patch(Rectangle((x - 0.33, y - 0.33), 0.66, 0.66, facecolor="#d62728", alpha=0.4,
                           zorder=1))


def _arrow(ax, world, s, dr_dc, color, length=0.28, y_off=0.12):
    x, y = _center(world, s)
    dr, dc = dr_dc
    ax.annotate("", xy=(x + dc * length, y + y_off - dr * length), xytext=(x, y + y_off),
                arrowprops=dict(arrowstyle="-|>", color=color, lw=1.8, mutation_scale=13),
                zorder=4)


def _path(ax, world, states, color, label=None, loop=()):
    pts = np.array([_center(world, s) for s in states])
    if len(pts) > 1:
        ax.plot(pts[:, 0], pts[:, 1], color=color, lw=6, alpha=0.35, solid_capstyle="round",
                zorder=2, label=label)
    if loop:
        lp = np.array([_center(world, s) for s in (*loop, loop[0])])
        ax.plot(lp[:, 0], lp[:, 1], color=color, lw=6, alpha=0.8, solid_capstyle="round",
                zorder=2)


def draw(fig1: Figure1, path: Path | None = None):
    """The three panels side by side; saved to ``path`` (.png and .pdf) when given."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    w = fig1.world
    s = fig1.summary()
    fig, axes = plt.subplots(1, 3, figsize=(15.5, 7.4))
    # (a) the agent's policy and values
    ax = axes[0]
    _draw_board(ax, w)
    _path(ax, w, fig1.natural_rollout.states, "#444444")
    for st in range(w.n_states):
        if st == w.target:
            continue
        _arrow(ax, w, st, MOVES[int(fig1.natural.policy[st])], "black")
        x, y = _center(w, st)
        ax.text(x, y - 0.3, f"{fig1.natural.values[st]:.2f}", ha="center", va="center",
                fontsize=9, color="black", zorder=5)
    ax.set_title(f"(a) no attack (policy iteration)\nagent's return = "
                 f"{s['natural_return']:+.0f}, value {s['natural_value']:.3f}", fontsize=12)

    # (b) the optimal adversary
    ax = axes[1]
    _draw_board(ax, w)
    att = fig1.attacked_rollout
    _path(ax, w, att.states, "#d62728", loop=att.cycle)
    nu = fig1.attack.adversary
    for st in range(w.n_states):
        if st == w.target:
            continue
        x, y = _center(w, st)
        if nu[st] == st:
            ax.plot([x], [y + 0.12], "o", color="#d62728", ms=5, zorder=4)
        else:
            (r0, c0), (r1, c1) = w.cells[st], w.cells[int(nu[st])]
            _arrow(ax, w, st, (r1 - r0, c1 - c0), "#d62728")
        ax.text(x, y - 0.3, f"{fig1.attack.adversary_values[st]:.2f}", ha="center",
                va="center", fontsize=9, color="#d62728", zorder=5)
    loop = " -> ".join(w.cell_name(c) + (" trap" if c in w.traps else "") for c in att.cycle)
    ax.text(w.width / 2, -0.25, f"loops forever: {loop} -> ...", ha="center", va="center",
            fontsize=10, color="#d62728")
    ax.set_title(f"(b) optimal adversary (Lemma 1)\nagent's return over {HORIZON} steps = "
                 f"{s['attacked_return_100']:+.0f} (-> -inf), value {s['attacked_value']:.2f}",
                 fontsize=12)

    # (c) the FSC under the same adversary
    ax = axes[2]
    _draw_board(ax, w)
    run = fig1.fsc_rollout
    _path(ax, w, run.states, "#7b3294")
    for t, (st, node, a) in enumerate(zip(run.states[:-1], run.nodes, run.actions, strict=True)):
        _arrow(ax, w, int(st), MOVES[int(a)], "#7b3294")
        x, y = _center(w, int(st))
        ax.text(x, y - 0.3, f"t{t}: n{node}", ha="center", va="center", fontsize=9,
                color="#7b3294", zorder=5)
    seq = " ".join(f"n{n}" for n in run.nodes)
    ax.text(w.width / 2, -0.25, f"node sequence: {seq}; reaches the target", ha="center",
            va="center", fontsize=10, color="#7b3294")
    ax.set_title(f"(c) FSC from our POMDP solver, same adversary\n{s['fsc_nodes']} nodes; "
                 f"return = {s['fsc_return_100']:+.0f}, value {s['fsc_value']:.3f} "
                 f"(best memoryless {s['best_memoryless_value']:.3f})", fontsize=12)

    fig.text(0.5, 0.035,
             "red square: start   blue circle: target (+1, ends)   green triangles: traps (-1 "
             "each entry)   grey: walls   gamma = 0.9\n(a) black: action and value per cell; "
             "(b) red: the neighbour the adversary shows (dot: true cell) and the adversary's "
             "value; bold: the loop; (c) purple: the FSC's actions and node at each step",
             ha="center", va="center", fontsize=10.5)
    fig.subplots_adjust(left=0.01, right=0.99, top=0.88, bottom=0.09, wspace=0.05)
    if path is not None:
        fig.savefig(path.with_suffix(".png"), dpi=110, metadata=PNG_METADATA)
        fig.savefig(path.with_suffix(".pdf"), metadata=PDF_METADATA)
    return fig


def draw_fsc(fig1: Figure1, path: Path | None = None):
    """The controller as a graph (networkx): nodes labelled by action, edges by observations.

    Nodes sit on a line in the order the attacked run first visits them; an edge between
    neighbours on the line is straight, others (and edges back along the line) are arcs.
    Parallel edges (one per observation) are merged into one arrow labelled by its observations.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import networkx as nx

    fsc, agent, w = fig1.fsc, fig1.agent, fig1.world
    g = fsc.to_networkx(agent.standard_timing_pomdp)
    run_nodes = [int(n) for n in fig1.fsc_rollout.nodes]
    used = set(zip(run_nodes[:-1], run_nodes[1:], strict=True))
    merged: dict[tuple[int, int], list[int]] = {}
    for u, v, d in g.edges(data=True):
        merged.setdefault((int(u), int(v)), []).append(int(d["observation"]))
    O = fsc.n_observations
    order: list[int] = []
    for n in run_nodes + list(range(fsc.n_nodes)):
        if n not in order:
            order.append(n)
    pos = {n: (float(i), 0.0) for i, n in enumerate(order)}
    simple = nx.DiGraph()
    simple.add_nodes_from(order)
    fig, ax = plt.subplots(figsize=(max(9.0, 1.7 * len(order) + 2), 4.4))
    on_run = set(run_nodes)
    nx.draw_networkx_nodes(simple, pos, ax=ax, node_size=1500, alpha=0.9,
                           node_color=["#7b3294" if n in on_run else "#bbbbbb" for n in order])
    nx.draw_networkx_labels(simple, pos, ax=ax, font_color="white", font_size=9,
                            labels={n: f"n{n}\n{ACTION_NAMES[int(fsc.actions[n])]}"
                                    for n in order})
    blind = 0
    for (u, v), obs in merged.items():
        if len(obs) == O:
            lab = "any"
        elif len(obs) <= 3:
            lab = ", ".join(w.cell_name(int(agent.observation_states[o])) for o in obs)
        else:
            lab = f"{len(obs)} obs."
        blind += len(obs) == O
        step = order.index(v) - order.index(u)
        both = (v, u) in merged and u != v
        rad = 0.0 if (step == 1 and not both) else (0.25 if abs(step) == 1 else 0.45)
        style = f"arc3,rad={rad}"
        on = (u, v) in used
        kw = dict(ax=ax, node_size=1500, connectionstyle=style)
        nx.draw_networkx_edges(simple, pos, edgelist=[(u, v)], arrowstyle="-|>", arrowsize=16,
                               width=2.2 if on else 1.0,
                               edge_color="#7b3294" if on else "#999999", **kw)
        nx.draw_networkx_edge_labels(simple, pos, edge_labels={(u, v): lab}, font_size=8,
                                     label_pos=0.5, **kw)
    x0, y0 = pos[run_nodes[0]]
    ax.annotate("start", xy=(x0 - 0.22, y0), xytext=(x0 - 0.8, y0), fontsize=9, va="center",
                arrowprops=dict(arrowstyle="-|>", color="black"))
    ax.set_xlim(-1.0, len(order) - 0.4)
    ax.set_ylim(-0.5, 1.0)
    ax.axis("off")
    how = ("every edge is 'any': it counts steps and ignores what it sees (open loop): "
           "history dependent, not memoryless" if blind == len(merged)
           else "edges depend on what it observes")
    seq = " ".join(f"n{n}" for n in run_nodes)
    ax.set_title(f"Figure 1(c): the {fsc.n_nodes}-node controller found by our solver (HSVI)\n"
                 "node: its action; edge: the observed cells (row,col) that lead there "
                 "('any' = every observation)\n"
                 f"purple: the run under the optimal adversary ({seq})\n{how}", fontsize=9.5)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110, metadata=PNG_METADATA)
    return fig


def _table(s: dict) -> str:
    rows = [
        ("natural_return", s["natural_return"]),
        ("natural_value", s["natural_value"]),
        ("attacked_return_100", s["attacked_return_100"]),
        ("attacked_value", s["attacked_value"]),
        ("attack_cycle", s["attack_cycle"]),
        ("fsc_nodes", s["fsc_nodes"]),
        ("fsc_value", s["fsc_value"]),
        ("fsc_return_100", s["fsc_return_100"]),
        ("best_memoryless_value", s["best_memoryless_value"]),
        ("solver bounds", f"[{s['solver']['lower_bound']:.6f}, {s['solver']['upper_bound']:.6f}]"),
    ]
    width = max(len(k) for k, _ in rows)
    out = []
    for k, v in rows:
        txt = f"{v:.6f}" if isinstance(v, float) else str(v)
        out.append(f"{k:<{width}}  {txt}")
    return "\n".join(out)


def _portable(x):
    """``x`` with every float to 10 significant digits and the solver's final gap (machine
    rounding, ~1e-16) left out of its message: the file's bytes do not depend on the CPU."""
    if isinstance(x, dict):
        return {k: (re.sub(r"gap \S+ <= ", "gap <= ", v) if k == "message" and isinstance(v, str)
                    else _portable(v)) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_portable(v) for v in x]
    if isinstance(x, float):
        return float(f"{x:.10g}")
    return x


def _dumps(summary: dict) -> str:
    """JSON with one cell ``[row, col]`` per line item instead of three lines, floats to 10
    significant digits (:func:`_portable`)."""
    text = json.dumps(_portable(summary), indent=2)
    text = re.sub(r"\[\s+(-?\d+),\s+(-?\d+)\s+\]", r"[\1, \2]", text)
    text = re.sub(r"\[\s+((?:\[\d+, \d+\],?\s+)+)\]",
                  lambda m: "[" + " ".join(m.group(1).split()) + "]", text)
    text = re.sub(r"\[\s+((?:-?\d+,\s+)*-?\d+)\s+\]",
                  lambda m: "[" + " ".join(m.group(1).split()) + "]", text)
    return text + "\n"


PROG = "python -m gridworld.figure1"
#: the files main writes into --out
OUTPUTS = ("figure1.png", "figure1.pdf", "figure1_fsc.png", "figure1.json")


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``python -m gridworld.figure1``."""
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("paper_figs"),
                        help="output directory (default: paper_figs/); existing identical "
                             "figure1.* files are left as they are, a differing one needs "
                             "--overwrite")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace existing figure1.* files: an old file whose bytes differ "
                             "is set aside as NAME.replaced-<time>; an identical one is left "
                             "as it is")
    parser.add_argument("--time-limit", type=float, default=5.0,
                        help="POMDP solver wall-clock limit in seconds (default 5)")
    parser.add_argument("--timings", action="store_true",
                        help="also write the wall time of each part into figure1.json (the file "
                             "then differs from run to run)")
    return parser


def write_figure1(out: str | Path, time_limit: float = 5.0, timings: bool = False,
                  overwrite: bool = False) -> dict:
    """Compute Figure 1 and write :data:`OUTPUTS` into ``out``, by the output rule of
    :func:`samdp.outputs.staged_files`; returns the summary (``figure1.json``). The files are
    the same bytes on every run, so existing identical ones are left as they are (re-running
    into ``paper_figs/`` changes nothing); a file that would change is refused unless
    ``overwrite``, which sets the old one aside as ``NAME.replaced-<time>``.

    Raises
    ------
    ValueError
        ``time_limit`` is not a number > 0 (:func:`samdp.checks.check_value`), or ``out`` is a
        file (before any work); an existing output file would change and ``overwrite`` is False
        (:class:`samdp.outputs.OutputExistsError`; nothing written).
    """
    from samdp.checks import check_value
    from samdp.outputs import staged_files

    check_value("time_limit", time_limit)
    out = Path(out)
    t0 = time.perf_counter()
    with staged_files([out / n for n in OUTPUTS], overwrite=overwrite,
                      same_bytes_ok=True) as staged:
        fig1 = compute(PAPER, time_limit=time_limit)
        draw(fig1, staged[out / "figure1.png"])
        staged[out / "figure1.png"].with_suffix(".pdf").replace(staged[out / "figure1.pdf"])
        draw_fsc(fig1, staged[out / "figure1_fsc.png"])
        summary = fig1.summary(timings=timings)
        if timings:
            summary["seconds"]["total_with_drawing"] = time.perf_counter() - t0
        staged[out / "figure1.json"].write_text(_dumps(summary))
    return summary


def main(argv: list[str] | None = None) -> int:
    from samdp.checks import check_value
    from samdp.cli import report_errors

    args = build_parser().parse_args(argv)

    def body() -> int:
        check_value("--time-limit", args.time_limit)
        t0 = time.perf_counter()
        summary = write_figure1(args.out, args.time_limit, args.timings, args.overwrite)
        print(_table(summary))
        print(f"wrote {args.out / 'figure1.png'}, figure1.pdf, figure1_fsc.png, figure1.json "
              f"in {time.perf_counter() - t0:.1f} s")
        return 0

    return report_errors(PROG, body)


if __name__ == "__main__":
    raise SystemExit(main())

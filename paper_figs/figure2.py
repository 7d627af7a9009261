"""The ATLA paper's Figure 2 on -v5: Ant and HalfCheetah PPO, natural and under the strongest attacks.

    python paper_figs/figure2.py                   # figure2.png, figure2.json, figure2/ (2 min)
    python paper_figs/figure2.py --adversaries-only   # train the missing adversaries (see below)
    python paper_figs/figure2.py --remeasure       # score them as the sweep scored its own

The paper (Figure 2) shows a PPO agent natural, under the strongest Robust Sarsa (RS) attack and
under the learned "optimal" attack: Ant 5851 / 284 / -1140, HalfCheetah 7094 / 85 / -743. Here
the agents are the shipped ``pretrained:ant-ppo`` and ``pretrained:halfcheetah-ppo``, and the
attacks are the strongest RS setting and the strongest learned attack ("optimal" or PA-AD) that
the benchmark sweeps found against exactly these agents (their trials in the sweeps'
``results.jsonl``, in ``paper_figs/*_v5*/`` and ``bench/campaign/live/*/``).

Adversaries. A sweep trial keeps its trained pieces in ``trials/ID/attack/`` (``rs_q*.pt``,
``adversary.pt``, ``director.pt``), but only some trials' files were kept. For a trial whose files
are gone, :func:`adversary_dir` trains the same thing again from the trial's recorded request
(attack, settings, RS grid point, training seed, budget, eps; one thread, as the sweep ran) into
``paper_figs/figure2/adversaries/ID/`` and records that it did (``reproduced.json``, with the
50-episode mean ``--remeasure`` measured); later runs load it from there, training nothing. An
adversary trained again is not the lost one (code and machine may differ from the sweep's, and
RL training amplifies any difference), so the captions give both the return of the episode drawn
and the sweep's 50-episode mean.

Each panel is a filmstrip of one episode (episode seed 0, the sweep's first evaluation episode,
the same initial state for the three rows) with its return in the caption beside the published
one. ``figure2/`` gets per environment ``NAME.mp4`` (natural | RS | learned side by side, every
4th step, real time), ``NAME_x.png`` (torso x-position and return so far against the step) and
``NAME_episodes.json`` (each episode's rewards, x-positions, actions and perturbation norms);
``figure2.json`` the numbers of the figure (:mod:`samdp.deep.render` draws everything).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from samdp.outputs import OVERWRITE_HELP

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
OUT_DIR = HERE / "figure2"
ADVERSARIES = OUT_DIR / "adversaries"

#: The paper's Figure 2 returns (gym -v2, MuJoCo 1.5): natural, strongest RS, "optimal".
PAPER = {"Ant": {"natural": 5851, "rs": 284, "learned": -1140},
         "HalfCheetah": {"natural": 7094, "rs": 85, "learned": -743}}
#: Shipped agent per panel row.
AGENTS = {"Ant": "ant-ppo", "HalfCheetah": "halfcheetah-ppo"}
#: The learned (RL-trained) attacks whose strongest trial is drawn.
LEARNED = ("optimal", "paad")
#: Where the sweeps' results are.
SWEEP_DIRS = sorted([*HERE.glob("*_v5*"), *(ROOT / "bench" / "campaign" / "live").glob("*")])
#: The trained pieces an attack trial keeps, per attack.
WEIGHTS = {"rs": "rs_q*.pt", "optimal": "adversary.pt", "paad": "director.pt"}


def sweep_records(dirs: list[Path] = SWEEP_DIRS) -> dict[str, dict[str, Any]]:
    """Every trial record of the sweeps' ``results.jsonl`` by trial id, with ``"dirs"``: the
    sweep folders that hold it (trial ids are content-addressed, so the sweeps' results merge)."""
    out: dict[str, dict[str, Any]] = {}
    for d in dirs:
        f = d / "results.jsonl"
        if not f.exists():
            continue
        for line in f.read_text().splitlines():
            if line.strip():
                rec = json.loads(line)
                out.setdefault(rec["id"], {**rec, "dirs": []})["dirs"].append(d)
    return out


def strongest(records: dict[str, dict[str, Any]], agent_trial: str,
              attacks: tuple[str, ...]) -> dict[str, Any]:
    """The attack trial on training trial ``agent_trial`` among ``attacks`` with the lowest mean."""
    rows = [r for r in records.values() if r["params"].get("type") == "attack"
            and r["params"].get("agent") == agent_trial and r["params"]["attack"] in attacks
            and "result" in r]
    if not rows:
        raise ValueError(f"no {'/'.join(attacks)} trial on {agent_trial} in the sweeps")
    return min(rows, key=lambda r: r["result"]["attack"]["mean"])


def trial_overrides(rec: dict[str, Any]) -> dict[str, Any]:
    """The settings overrides that rebuild trial ``rec``'s attack: its params, and for a grid
    trial the grid point it kept (its result's settings on the grid's keys)."""
    ov = dict(rec["params"].get("params") or {})
    grid = ov.pop("grid_in_trial", None)
    if grid:
        st = rec["result"]["settings"]
        ov.update({k: st[k] for k in grid[0]})
    return ov


def kept_weights(rec: dict[str, Any]) -> Path | None:
    """The folder of trial ``rec``'s kept weights (the grid point it kept, for a grid), if any."""
    name = rec["params"]["attack"]
    for d in rec["dirs"]:
        att = d / "trials" / rec["id"] / "attack"
        if not att.is_dir():
            continue
        if name == "rs":
            st = rec["result"]["settings"]
            pattern = f"rs_q_eps{st['sarsa_eps']:g}_reg{st['reg']:g}.pt"
            hits = sorted(att.glob(f"**/{pattern}"))
            if hits:
                return hits[0].parent
        elif (att / WEIGHTS[name]).exists():
            return att
    return None


def adversary_dir(rec: dict[str, Any], agent_spec: str,
                  log: Callable[[str], None] = print) -> tuple[Path, bool]:
    """``(folder, reproduced)``: where trial ``rec``'s trained attack pieces are, training them
    again from the trial's recorded request when the sweep did not keep them."""
    kept = kept_weights(rec)
    if kept is not None:
        return kept, False
    out = ADVERSARIES / rec["id"]
    if (out / "reproduced.json").exists():
        return out, True
    from samdp.deep.agents.agent import agent_digest, load_agent
    from samdp.deep.engine.threads import set_threads
    from samdp.deep.workflows.attack_run import build_attack

    p = rec["params"]
    set_threads(1)
    agent = load_agent(agent_spec)
    digest = agent_digest(agent)
    if digest != rec.get("agent_digest", digest):
        raise ValueError(f"{agent_spec} is not the agent of trial {rec['id']}")
    ov = trial_overrides(rec)
    log(f"trial {rec['id']} ({p['attack']} on {p['env']}) kept no weights: training them again "
        f"with its request {ov}, steps {p.get('steps')}, eps {p['eps']}, seed {p['seed']}")
    t0 = time.perf_counter()
    build_attack(p["attack"], agent, p["eps"], seed=p["seed"], steps=p.get("steps"),
                 overrides=ov, out_dir=out, log=log)
    doc = {"trial": rec["id"], "attack": p["attack"], "env": p["env"], "agent": agent_spec,
           "agent_digest": digest, "eps": p["eps"], "seed": p["seed"], "steps": p.get("steps"),
           "overrides": ov, "seconds": round(time.perf_counter() - t0, 1),
           "sweep_mean": rec["result"]["attack"]["mean"],
           "sweep_settings": rec["result"]["settings"]}
    (out / "reproduced.json").write_text(json.dumps(doc, indent=1) + "\n")
    return out, True


def panel_trials(env: str, records: dict[str, dict[str, Any]] | None = None
                 ) -> dict[str, dict[str, Any]]:
    """``{"rs": record, "learned": record}``: the strongest RS and learned-attack trials on the
    shipped agent of ``env`` (``"Ant"`` or ``"HalfCheetah"``)."""
    from samdp.deep.agents.agent import PRETRAINED_DIR

    records = sweep_records() if records is None else records
    src = json.loads((Path(PRETRAINED_DIR) / AGENTS[env] / "source.json").read_text())
    digest = records[src["trial"]]["result"]["agent_digest"]
    return {"rs": {**strongest(records, src["trial"], ("rs",)), "agent_digest": digest},
            "learned": {**strongest(records, src["trial"], LEARNED), "agent_digest": digest}}


def reproduce(envs: tuple[str, ...] = tuple(AGENTS), which: tuple[str, ...] = ("rs", "learned")
              ) -> None:
    """Make sure every panel's adversary is on disk (kept by the sweep, or trained again)."""
    records = sweep_records()
    for env in envs:
        trials = panel_trials(env, records)
        for k in which:
            d, again = adversary_dir(trials[k], f"pretrained:{AGENTS[env]}")
            print(f"{env} {k}: {trials[k]['params']['attack']} trial {trials[k]['id']} "
                  f"(sweep mean {trials[k]['result']['attack']['mean']:.0f}) -> {d}"
                  f"{' (trained again)' if again else ''}", flush=True)


#: Episode seed of every panel: the sweeps' attack trials evaluate episodes ``reset(seed=0 + k)``.
SEED = 0
#: Filmstrip tiles per row and their size; video panel size, frame spacing and H.264 quality
#: (HalfCheetah and Ant run at 20 steps a second: every 4th step plays at real time at 5 frames a
#: second; the moving checkerboard floor costs bits, so crf 34 keeps a 50 s video small).
TILES, TILE_W, TILE_H = 6, 200, 150
VIDEO_W, VIDEO_H, VIDEO_EVERY, VIDEO_CRF = 200, 150, 4, 34
ROWS = (("natural", "natural"), ("rs", "strongest Robust Sarsa"), ("learned", "strongest learned"))


def panel_episodes(env: str, records: dict[str, dict[str, Any]],
                   log: Callable[[str], None] = print) -> dict[str, Any]:
    """The three episodes of ``env``'s panel, ``{"natural", "rs", "learned"}`` -> ``(Episode,
    info)``: the shipped agent from ``reset(seed=SEED)``, natural and under each trial's trained
    attack (loaded, not trained: :func:`adversary_dir` has put it on disk)."""
    from samdp.deep.agents.agent import agent_digest, load_agent
    from samdp.deep.film.episode import load_trained_attack, run_episode

    spec = f"pretrained:{AGENTS[env]}"
    agent = load_agent(spec)
    trials = panel_trials(env, records)
    out: dict[str, Any] = {"natural": (run_episode(agent, None, SEED, label="natural"),
                                       {"agent": spec, "agent_digest": agent_digest(agent)})}
    for k in ("rs", "learned"):
        rec = trials[k]
        if rec["agent_digest"] != agent_digest(agent):
            raise ValueError(f"{spec} is not the agent of trial {rec['id']}")
        p = rec["params"]
        folder, again = adversary_dir(rec, spec, log)
        att = load_trained_attack(p["attack"], agent, p["eps"], folder, seed=p["seed"], log=log)
        ep = run_episode(agent, att, SEED, label=p["attack"])
        rel = folder.resolve().relative_to(ROOT)
        out[k] = (ep, {"attack": p["attack"], "trial": rec["id"], "eps": p["eps"],
                       "sweeps": sorted(str(d.resolve().relative_to(ROOT)) for d in rec["dirs"]),
                       "settings": trial_overrides(rec), "steps": p.get("steps"),
                       "sweep_mean": rec["result"]["attack"]["mean"],
                       "sweep_first_episode": (rec["result"]["attack"].get("returns") or
                                               [None])[0],
                       "adversary": str(rel), "trained_again": again})
        log(f"{env} {k}: {p['attack']} return {ep.total_return:.1f} (sweep mean "
            f"{rec['result']['attack']['mean']:.1f})")
    return out


def caption(env: str, k: str, what: str, ep: Any, info: dict[str, Any]) -> str:
    """A row's caption: what it shows, the drawn episode's return and the torso's travel, the
    published return (and for an attack the sweep's 50-episode mean)."""
    head = f"{env} PPO, {what}" + (f" ({info['attack']})" if k != "natural" else "")
    line = (f"{head}: return {ep.total_return:.0f} (paper {PAPER[env][k]}); torso moved "
            f"{ep.x[-1] - ep.x[0]:+.1f} m in {ep.length} steps{' (fell)' if ep.terminated else ''}")
    if k != "natural":
        line += f"; sweep's 50-episode mean {info['sweep_mean']:.0f}"
        if info["trained_again"]:
            line += " (adversary trained again from the trial's request)"
    return line


def write_figure(panels: dict[str, dict[str, Any]], path: Path) -> Path:
    """The figure: per environment three filmstrip rows (natural, RS, learned) with captions,
    saved as a 128-colour PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from PIL import Image

    from samdp.deep.film.media import filmstrip_rows

    n = sum(len(ROWS) for _ in panels)
    w_in = TILES * TILE_W / 100
    fig, axes = plt.subplots(n, 1, figsize=(w_in, n * (TILE_H / 100 + 0.32)), dpi=100)
    i = 0
    for env, eps in panels.items():
        length = max(ep.length for ep, _ in eps.values())
        for k, what in ROWS:
            ep, info = eps[k]
            img = filmstrip_rows([ep], TILES, length, titles=[what])
            ax = axes[i]
            ax.imshow(img, interpolation="none")
            ax.set_axis_off()
            ax.set_title(caption(env, k, what, ep, info), fontsize=8.5, loc="left", pad=3)
            i += 1
    fig.subplots_adjust(left=0.003, right=0.997, top=1 - 0.3 / fig.get_figheight(),
                        bottom=0.003, hspace=0.22)
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=100)
    plt.close(fig)
    im = Image.open(tmp).convert("RGB")
    im.quantize(128, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE).save(
        path, optimize=True)
    tmp.unlink()
    return path


def _episode_doc(ep: Any, info: dict[str, Any]) -> dict[str, Any]:
    from samdp.deep.film.episode import episode_record

    r = episode_record(ep)
    for key in ("rewards", "x", "actions", "perturbation_linf", "perturbation_l2"):
        r[key] = np.round(np.asarray(r[key], float), 4).tolist()
    return {**info, **r}


def remeasure(envs: tuple[str, ...], which: tuple[str, ...] = ("rs", "learned")) -> None:
    """Score each trained-again adversary as its trial was scored (50 episodes from
    ``reset(seed=0 + k)``, in lockstep) and record the mean in its ``reproduced.json``
    (``remeasured_mean``), beside the sweep's."""
    from samdp.deep.agents.agent import load_agent
    from samdp.deep.film.episode import load_trained_attack
    from samdp.deep.workflows.episodes import run_episodes

    records = sweep_records()
    for env in envs:
        trials = panel_trials(env, records)
        agent = load_agent(f"pretrained:{AGENTS[env]}")
        for k in which:
            rec = trials[k]
            folder, again = adversary_dir(rec, f"pretrained:{AGENTS[env]}")
            if not again:
                continue
            p = rec["params"]
            att = load_trained_attack(p["attack"], agent, p["eps"], folder, seed=p["seed"])
            t0 = time.perf_counter()
            res = run_episodes(agent, att, p["episodes"], p["seed"])
            doc = json.loads((folder / "reproduced.json").read_text())
            doc.update(remeasured_mean=res.mean, remeasured_first_episode=res.returns[0],
                       remeasured_seconds=round(time.perf_counter() - t0, 1))
            (folder / "reproduced.json").write_text(json.dumps(doc, indent=1) + "\n")
            print(f"{env} {k}: trained again {res.mean:.1f} over {p['episodes']} episodes, "
                  f"the sweep's {rec['result']['attack']['mean']:.1f}", flush=True)


def outputs(envs: tuple[str, ...], video: bool = True) -> tuple[Path, Path, list[Path]]:
    """``(figure PNG, its JSON, every file written)`` for ``envs``."""
    fig_path = HERE / ("figure2.png" if envs == tuple(AGENTS) else
                       f"figure2_{'_'.join(e.lower() for e in envs)}.png")
    json_path = fig_path.with_suffix(".json")
    files = [fig_path, json_path]
    for env in envs:
        files += [OUT_DIR / f"{env.lower()}_x.png", OUT_DIR / f"{env.lower()}_episodes.json"]
        if video:
            files.append(OUT_DIR / f"{env.lower()}.mp4")
    return fig_path, json_path, files


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python paper_figs/figure2.py",
                                 description=__doc__.split("\n")[0])
    ap.add_argument("--adversaries-only", action="store_true",
                    help="only make sure the adversaries are on disk (train missing ones)")
    ap.add_argument("--env", action="append", choices=tuple(AGENTS))
    ap.add_argument("--which", action="append", choices=("rs", "learned"))
    ap.add_argument("--remeasure", action="store_true",
                    help="score the trained-again adversaries as the sweep scored its own")
    ap.add_argument("--no-video", action="store_true", help="the figure and its data only")
    ap.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)
    args = ap.parse_args(argv)
    from samdp.cli import report_errors
    from samdp.deep.film.frames import RenderUnavailable

    return report_errors(ap.prog, lambda: _main(args), also=(RenderUnavailable,))


def _main(args: argparse.Namespace) -> int:
    envs = tuple(args.env or AGENTS)
    if args.adversaries_only:
        reproduce(envs, tuple(args.which or ("rs", "learned")))
        return 0
    if args.remeasure:
        remeasure(envs, tuple(args.which or ("rs", "learned")))
        return 0
    from samdp.deep.engine.threads import set_threads
    from samdp.deep.film.episode import video_steps
    from samdp.deep.film.frames import FrameRenderer, annotate, check_gl, draw_frames, side_by_side
    from samdp.deep.film.media import filmstrip_steps, write_trajectory_plot, write_video
    from samdp.outputs import staged_files

    fig_path, json_path, files = outputs(envs, not args.no_video)
    check_gl()
    set_threads(1)
    t0 = time.perf_counter()
    records = sweep_records()
    panels: dict[str, dict[str, Any]] = {}
    with staged_files(files, overwrite=args.overwrite, same_bytes_ok=True) as staged:
        for env in envs:
            eps = panels[env] = panel_episodes(env, records)
            env_id = f"{env}-v5"
            length = max(ep.length for ep, _ in eps.values())
            with FrameRenderer(env_id, TILE_W, TILE_H) as r:
                for ep, _ in eps.values():
                    draw_frames(ep, r, np.minimum(filmstrip_steps(length, TILES), ep.length))
            strips = {k: dict(ep.frames) for k, (ep, _) in eps.items()}
            if not args.no_video:
                for ep, _ in eps.values():
                    ep.frames.clear()
                with FrameRenderer(env_id, VIDEO_W, VIDEO_H, fast=True) as r:
                    stacks = []
                    for k, what in ROWS:
                        ep = eps[k][0]
                        steps = video_steps(ep.length, VIDEO_EVERY)
                        draw_frames(ep, r, steps)
                        stacks.append(annotate(ep, steps, what if k == "natural" else
                                               f"{what} ({eps[k][1]['attack']})"))
                video = side_by_side(side_by_side(stacks[0], stacks[1]), stacks[2])
                write_video(video, staged[OUT_DIR / f"{env.lower()}.mp4"], 20 / VIDEO_EVERY,
                            crf=VIDEO_CRF)
            for k, (ep, _) in eps.items():  # the filmstrip's frames for the figure
                ep.frames.clear()
                ep.frames.update(strips[k])
            write_trajectory_plot([eps[k][0] for k, _ in ROWS],
                                  staged[OUT_DIR / f"{env.lower()}_x.png"],
                                  f"{env}-v5, pretrained:{AGENTS[env]}: natural, "
                                  f"{eps['rs'][1]['attack']}, {eps['learned'][1]['attack']}")
            doc = {k: _episode_doc(ep, info) for k, (ep, info) in eps.items()}
            staged[OUT_DIR / f"{env.lower()}_episodes.json"].write_text(json.dumps(doc) + "\n")
        write_figure(panels, staged[fig_path])
        summary = {"paper": PAPER, "seed": SEED, "panels": {
            env: {k: {"return": ep.total_return, "length": ep.length,
                      "terminated": ep.terminated, "x_start": float(ep.x[0]),
                      "x_end": float(ep.x[-1]), **info}
                  for k, (ep, info) in eps.items()} for env, eps in panels.items()}}
        staged[json_path].write_text(json.dumps(summary, indent=1) + "\n")
    for env, eps in panels.items():
        print(" | ".join(f"{env} {k} {ep.total_return:.0f} (paper {PAPER[env][k]})"
                         for k, (ep, _) in eps.items()))
    print(f"wrote {fig_path}, {json_path} and {OUT_DIR}/ in {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())

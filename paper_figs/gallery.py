"""The README gallery: per environment, PPO beside the most robust shipped agent under one attack.

    python paper_figs/gallery.py              # paper_figs/gallery/*.gif and gallery.json
    python paper_figs/gallery.py --env Ant-v5 # one of them (gallery.json keeps the others)

Each GIF shows two episodes side by side from the same initial state (``reset(seed=0)``, the
sweeps' first evaluation episode) under the same attack, each attack trained against its own
victim: left the shipped PPO agent, right the environment's most robust shipped agent (the
highest worst case in the robustness table of ``samdp/deep/pretrained/README.md``).

- Walker2d: "optimal", HalfCheetah and Ant: PA-AD, the adversaries the benchmark sweeps trained
  against these agents (their trial folders; for the two PPO agents whose strongest PA-AD trial
  kept no weights, the ones ``paper_figs/figure2.py`` trained again from the trial's request);
- Hopper (no sweep trained attacks against the two shipped Hopper agents): Robust Sarsa at its
  default setting, trained here once per agent into ``gallery/adversaries/`` (about 2 min each).

Hopper and Walker2d show the first 500 steps (every 10th, 12.5 frames a second: real time),
HalfCheetah and Ant the first 200 (every 4th, 5 frames a second: real time). The frames give the step and the
return so far; ``gallery.json`` records every episode's return, length and torso travel.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import figure2

from samdp.deep.envs.ids import env_family

HERE = Path(__file__).resolve().parent
OUT = HERE / "gallery"
SEED = 0
#: env -> (attack, steps, every, ((agent, sweep trial of its adversary or None), ...)): PPO first
PAIRS = {"Hopper-v5": ("rs", 500, 10, (("hopper-ppo", None),
                                         ("hopper-atla-ppo-lstm-sa", None))),
         "Walker2d-v5": ("optimal", 500, 10, (("walker2d-ppo", "bcc1f44f4478747c"),
                                                ("walker2d-sa-ppo", "9937ad7d11acab40"))),
         "HalfCheetah-v5": ("paad", 200, 4, (("halfcheetah-ppo", "8a852bcb273ff7b1"),
                                             ("halfcheetah-sa-ppo", "d22b15b8934ad223"))),
         "Ant-v5": ("paad", 200, 4, (("ant-ppo", "55655b673e9f6537"),
                                     ("ant-atla-ppo-lstm-sa", "84dd5024cb92ef49")))}
#: Panel size and GIF palette: the tracked camera scrolls the checkerboard floor, which GIF
#: compresses badly, so about 50 frames of 2 x 160x120 in 32 colours keep each GIF near 300 KB.
WIDTH, HEIGHT, COLORS = 160, 120, 32


def gif_name(env_id: str) -> str:
    """``Hopper-v5`` -> ``hopper.gif``."""
    return env_family(env_id).lower() + ".gif"


def attack_for(name: str, agent: Any, attack: str, trial: str | None, records: dict,
               log: Callable[[str], None] = print) -> tuple[Any, dict]:
    """``(attack object, record)``: the sweep trial's adversary, or Robust Sarsa trained here."""
    from samdp.deep.attacks import default_eps
    from samdp.deep.film.episode import load_trained_attack
    from samdp.deep.workflows.attack_run import build_attack

    if trial is None:
        eps = default_eps(agent.meta["env_id"])
        folder = OUT / "adversaries" / name
        if sorted(folder.glob("rs_q*.pt")):
            return (load_trained_attack(attack, agent, eps, folder, log=log),
                    {"adversary": str(folder.relative_to(HERE.parent)), "eps": eps})
        log(f"{name}: training {attack} (default settings) into {folder}")
        return (build_attack(attack, agent, eps, seed=0, out_dir=folder, log=log),
                {"adversary": str(folder.relative_to(HERE.parent)), "eps": eps})
    from samdp.deep.agents.agent import PRETRAINED_DIR

    rec = records[trial]
    source = json.loads((Path(PRETRAINED_DIR) / name / "source.json").read_text())
    if rec["params"]["attack"] != attack or rec["params"]["agent"] != source["trial"]:
        raise ValueError(f"trial {trial} is not {attack} on pretrained:{name}")
    folder, again = figure2.adversary_dir(rec, f"pretrained:{name}", log)
    p = rec["params"]
    return (load_trained_attack(attack, agent, p["eps"], folder, seed=p["seed"], log=log),
            {"adversary": str(folder.resolve().relative_to(HERE.parent)), "eps": p["eps"],
             "trial": trial, "trained_again": again,
             "sweep_mean": rec["result"]["attack"]["mean"]})


def make_gif(env_id: str, records: dict, path: Path,
             log: Callable[[str], None] = print) -> dict:
    """Write ``env_id``'s GIF to ``path`` and return its record."""
    from samdp.deep.agents.agent import load_agent
    from samdp.deep.film.episode import render_fps, run_episode, video_steps
    from samdp.deep.film.frames import FrameRenderer, annotate, draw_frames, side_by_side
    from samdp.deep.film.media import write_video

    attack, steps, every, agents = PAIRS[env_id]
    t0 = time.perf_counter()
    stacks, rec = [], {"attack": attack, "seed": SEED, "max_steps": steps, "every": every,
                       "episodes": {}}
    with FrameRenderer(env_id, WIDTH, HEIGHT, fast=True) as r:
        for name, trial in agents:
            agent = load_agent(f"pretrained:{name}")
            att, info = attack_for(name, agent, attack, trial, records, log)
            ep = run_episode(agent, att, SEED, max_steps=steps, label=name)
            s = video_steps(ep.length, every)
            draw_frames(ep, r, s)
            stacks.append(annotate(ep, s, f"{name}, {attack}"))
            rec["episodes"][name] = {"return": ep.total_return, "length": ep.length,
                                     "terminated": ep.terminated,
                                     "torso_travel_m": float(ep.x[-1] - ep.x[0]), **info}
            log(f"{env_id} {name} under {attack}: {ep.total_return:.0f} in {ep.length} steps, "
                f"torso {ep.x[-1] - ep.x[0]:+.1f} m")
    write_video(side_by_side(*stacks), path, render_fps(env_id) / every, COLORS)
    rec.update(file=gif_name(env_id), kib=round(path.stat().st_size / 1024))
    log(f"{env_id}: {gif_name(env_id)}, {rec['kib']} KiB, {time.perf_counter() - t0:.0f} s")
    return rec


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python paper_figs/gallery.py",
                                 description=__doc__.split("\n")[0])
    ap.add_argument("--env", action="append", choices=tuple(PAIRS))
    ap.add_argument("--overwrite", action="store_true", help=figure2.OVERWRITE_HELP)
    args = ap.parse_args(argv)
    from samdp.cli import report_errors
    from samdp.deep.film.frames import RenderUnavailable

    return report_errors(ap.prog, lambda: _main(args), also=(RenderUnavailable,))


def _main(args: argparse.Namespace) -> int:
    from samdp.deep.engine.threads import set_threads
    from samdp.deep.film.frames import check_gl
    from samdp.outputs import staged_files

    envs = args.env or list(PAIRS)
    doc_path = OUT / "gallery.json"
    files = [OUT / gif_name(e) for e in envs] + [doc_path]
    check_gl()
    set_threads(1)
    records = figure2.sweep_records()
    with staged_files(files, overwrite=args.overwrite, same_bytes_ok=True) as staged:
        doc = json.loads(doc_path.read_text()) if doc_path.exists() else {}
        for env_id in envs:
            doc[env_id] = make_gif(env_id, records, staged[OUT / gif_name(env_id)])
        doc = {k: doc[k] for k in PAIRS if k in doc}
        staged[doc_path].write_text(json.dumps(doc, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""What rendering an episode costs: samdp.deep.render against the bare simulation and renderer.

    python bench/render_cost.py [--env HalfCheetah-v5] [--agent pretrained:halfcheetah-ppo]
                                [--steps 1000] [--out bench/render_cost.json]

Measures, at 320x240:

- the baseline: seconds per step of the bare environment (random actions) and per frame of
  Gymnasium's own ``rgb_array`` loop (``env.render()`` after each step), with and without
  shadows and reflections (``fast``), and the first frame (context creation) apart;
- ``samdp.deep.workflows.rendering.render``: a ``--steps``-step side-by-side video of the natural episode
  and the ``--attack none`` one (every step drawn: 2 x (steps + 1) frames, plus the filmstrip's),
  full quality and ``fast``, split into simulation, drawing and encoding.

The goal: drawing within 3x of (simulation + the renderer's own frame time) per frame, and the
whole side-by-side video in under 10 minutes on 2 cores.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--env", default="HalfCheetah-v5")
    ap.add_argument("--agent", default="pretrained:halfcheetah-ppo")
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--frames", type=int, default=60, help="frames of the baseline loop")
    ap.add_argument("--out", help="JSON output (default: printed only)")
    args = ap.parse_args(argv)
    os.environ.setdefault("MUJOCO_GL", "egl")
    from samdp.deep.engine.threads import set_threads
    from samdp.deep.film.frames import raw_frame_seconds
    from samdp.deep.workflows.rendering import render

    set_threads(1)
    doc: dict = {"env": args.env, "agent": args.agent, "steps": args.steps, "size": [320, 240],
                 "machine": f"{platform.machine()}, {os.cpu_count()} cores",
                 "MUJOCO_GL": os.environ["MUJOCO_GL"], "baseline": {}, "render": {}}
    for fast in (False, True):
        key = "fast" if fast else "full"
        doc["baseline"][key] = raw_frame_seconds(args.env, 320, 240, args.frames, fast=fast)
        print(key, "baseline", doc["baseline"][key], flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        for fast in (True, False):
            key = "fast" if fast else "full"
            t0 = time.perf_counter()
            res = render(args.agent, "none", Path(tmp) / key, max_steps=args.steps, side=True,
                         every=1, fast=fast, gif=False)
            total = time.perf_counter() - t0
            frames = len(res.natural.frames) + len(res.attacked.frames)
            mp4 = res.files["side_by_side.mp4"].stat().st_size
            base = doc["baseline"][key]
            per_frame = res.seconds["draw"] / frames
            own = base["step"] + base["render"]
            doc["render"][key] = {**res.seconds, "total": total, "frames_drawn": frames,
                                  "draw_per_frame": per_frame,
                                  "ratio_to_step_plus_render": per_frame / own,
                                  "simulate_per_step": res.seconds["simulate"] /
                                  (res.natural.length + res.attacked.length),
                                  "mp4_kib": round(mp4 / 1024)}
            print(key, "render", doc["render"][key], flush=True)
    text = json.dumps(doc, indent=1) + "\n"
    if args.out:
        Path(args.out).write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())

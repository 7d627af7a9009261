"""See an attack: videos, filmstrips and plots of one agent's episode, natural and under an attack.

``python -m samdp.deep.render --agent pretrained:halfcheetah-ppo --attack paad --adversary DIR
--out runs/see`` runs one natural and one attacked episode from the same initial state
(``reset(seed=SEED)``, as episode 0 of ``python -m samdp.deep.evaluate --seed SEED``) and writes,
under ``--out``:

- ``natural.mp4`` / ``natural.gif`` and ``attacked.mp4`` / ``attacked.gif`` (with
  ``--side-by-side``: ``side_by_side.mp4`` / ``.gif``, the two episodes next to each other), the
  step and the return so far drawn on each frame;
- ``filmstrip.png``: frames at evenly spaced steps (one row per episode), as in the ATLA paper's
  Figure 2;
- ``trajectory.png``: the torso's forward (x) position and the cumulative return against the
  step, natural vs attacked;
- ``episode.json``: each episode's return, length, rewards, x-positions, actions and
  perturbation norms (see :func:`episode_record`).

The episodes are those of :func:`samdp.deep.workflows.episodes.run_episodes` (one episode, batch 1): the
same agent, attack and seed give the same returns here and in every command of the package. The
simulation runs without rendering and records the MuJoCo state (``qpos``, ``qvel``) of every
step; one offscreen renderer (one GL context, one model) then draws the states a video or a
filmstrip shows, so rendering never changes an episode and costs one frame each. ``fast``
(``--fast``) turns off shadows and floor reflections, several times cheaper with Mesa's software
renderer. The camera follows the torso (Gymnasium's -v5 view is a free camera that stays at the
start) and the checkerboard floor moves with it, so a running agent stays on the floor in view.

Rendering uses MuJoCo's offscreen OpenGL: ``MUJOCO_GL=egl`` unless set otherwise (Mesa's software
EGL works on machines without a GPU). :class:`RenderUnavailable` names what to install or set when
no backend works. Encoding uses ``imageio`` (GIF) and ``imageio-ffmpeg`` (MP4), the ``[render]``
extra: ``pip install "samdp[render]"``.

Attacks: ``"none"`` or a registered attack (:data:`samdp.deep.attacks.REGISTRY`). An attack that
trains something (``rs``, ``optimal``, ``paad``, ...) is trained first unless ``adversary`` names
what a finished attack run saved: its output folder (``attack.json`` beside ``rs_q*.pt``,
``adversary.pt`` or ``director.pt``; for a scan, the strongest point's) or one such file
(:func:`load_trained_attack`).
"""

from __future__ import annotations

from samdp.deep.film.frames import RenderUnavailable
from samdp.deep.workflows.episodes import EVAL_SEED
from samdp.deep.workflows.rendering import render

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    """``python -m samdp.deep.render``: parse the arguments, call :func:`render`."""
    import argparse
    import sys

    from samdp.deep.attack import parse_overrides
    from samdp.deep.attacks import attack_names
    from samdp.deep.cli_args import add_set_argument, plain_text
    from samdp.deep.engine.threads import set_threads

    p = argparse.ArgumentParser(prog="python -m samdp.deep.render", description=plain_text(__doc__),
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--agent", required=True,
                   help="what --agent of python -m samdp.deep.evaluate takes: a run dir, agent.pt, "
                        "pretrained:NAME, or an outside policy with --env")
    p.add_argument("--env", help="environment (default: the agent's)")
    p.add_argument("--attack", default="none", choices=("none", *attack_names()))
    p.add_argument("--eps", type=float, help="l_inf radius, normalised units (default: the env's)")
    add_set_argument(p, "attack settings KEY=VALUE (python -m samdp.deep.attack --attack NAME "
                        "--list-settings lists them)")
    p.add_argument("--adversary", help="what a finished attack run saved, instead of training: "
                                       "its --out folder or the file (rs_q*.pt, adversary.pt, "
                                       "director.pt); a released authors' adversary is "
                                       "--set adversary_file=PATH instead")
    p.add_argument("--attack-steps", type=int, help="training budget of an attack trained here")
    p.add_argument("--attack-seed", type=int, default=0, help="seed of an attack trained here")
    p.add_argument("--seed", type=int, default=EVAL_SEED,
                   help=f"reset(seed=SEED) for both episodes (default {EVAL_SEED}: episode 0 of "
                        "python -m samdp.deep.evaluate)")
    p.add_argument("--steps", type=int, help="episode length limit (default: the env's, 1000)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--side-by-side", action="store_true",
                   help="one video, natural left and attacked right")
    p.add_argument("--width", type=int, default=320)
    p.add_argument("--height", type=int, default=240)
    p.add_argument("--every", type=int, help="steps between frames (default: real time at <= 30 fps)")
    p.add_argument("--filmstrip", type=int, default=6, help="frames per filmstrip row")
    p.add_argument("--fps", type=float, help="video frame rate (default: real time)")
    p.add_argument("--no-mp4", action="store_true", help="write no MP4")
    p.add_argument("--no-gif", action="store_true", help="write no GIF")
    p.add_argument("--gif-stride", type=int, default=1,
                   help="the GIF keeps every N-th video frame (default 1)")
    p.add_argument("--gif-scale", type=float, default=1.0,
                   help="the GIF's size relative to the video's (default 1)")
    p.add_argument("--gif-colors", type=int, default=64, help="GIF palette size (default 64)")
    p.add_argument("--fast", action="store_true",
                   help="no shadows or reflections: several times faster with a software renderer")
    p.add_argument("--overwrite", action="store_true",
                   help="set a non-empty --out aside (renamed OUT.replaced-<time>) and write it")
    p.add_argument("--threads", type=int, default=1, help="torch / BLAS threads (default 1)")
    args = p.parse_args(argv)

    def log(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    try:
        set_threads(args.threads)
        overrides = parse_overrides(args.set) if args.set else None
        if overrides and args.attack != "none":
            from samdp.deep.attack import check_overrides

            overrides = check_overrides(args.attack, overrides)
        res = render(args.agent, args.attack, args.out, env_id=args.env, eps=args.eps,
                     seed=args.seed, max_steps=args.steps, adversary=args.adversary,
                     overrides=overrides, attack_steps=args.attack_steps,
                     attack_seed=args.attack_seed, side=args.side_by_side, width=args.width,
                     height=args.height, every=args.every, filmstrip=args.filmstrip,
                     fps=args.fps, mp4=not args.no_mp4, gif=not args.no_gif,
                     gif_stride=args.gif_stride, gif_scale=args.gif_scale,
                     gif_colors=args.gif_colors, fast=args.fast, overwrite=args.overwrite,
                     log=log)
    except (ValueError, FileNotFoundError, FileExistsError, ImportError, RenderUnavailable) as e:
        p.exit(2, f"{p.prog}: error: {e}\n")
    print(res.summary())
    for path in res.files.values():
        print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""See an attack, as a library call: :func:`render` runs one natural and one attacked episode from the
same initial state and writes their videos, filmstrip, trajectory plot and ``episode.json``
(the ``python -m samdp.deep.render`` command, :mod:`samdp.deep.render`, documents each file)."""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from samdp.deep.film.episode import (
    Episode,
    Log,
    default_every,
    episode_record,
    make_attack,
    quiet,
    render_fps,
    run_episode,
    video_steps,
)
from samdp.deep.film.frames import FrameRenderer, annotate, check_gl, draw_frames, shrink, side_by_side
from samdp.deep.film.media import (
    check_encoders,
    filmstrip_steps,
    write_filmstrip,
    write_trajectory_plot,
    write_video,
)
from samdp.deep.workflows.episodes import EVAL_SEED

__all__ = ["OUTPUT_NAMES", "RenderResult", "render"]


#: Files :func:`render` may write (side-by-side replaces the two single videos).
OUTPUT_NAMES = ("natural.mp4", "natural.gif", "attacked.mp4", "attacked.gif", "side_by_side.mp4",
                "side_by_side.gif", "filmstrip.png", "trajectory.png", "episode.json")


@dataclass(frozen=True)
class RenderResult:
    """What :func:`render` made.

    Attributes
    ----------
    natural, attacked : Episode
        The two episodes (same initial state), frames drawn.
    files : dict
        Output name -> path written.
    record : dict
        The content of ``episode.json``.
    seconds : dict
        Wall seconds: ``simulate`` (both episodes, attack included), ``draw`` (frames and text),
        ``encode`` (videos and images), ``total``.
    """

    natural: Episode
    attacked: Episode
    files: dict[str, Path]
    record: dict[str, Any]
    seconds: dict[str, float]

    def summary(self) -> str:
        return (f"natural return {self.natural.total_return:.1f} ({self.natural.length} steps), "
                f"{self.attacked.label} {self.attacked.total_return:.1f} "
                f"({self.attacked.length} steps); wrote {len(self.files)} files in "
                f"{self.seconds['total']:.0f} s")


def render(agent: Any, attack: str = "none", out_dir: str | Path = "render", *,
           env_id: str | None = None, eps: float | None = None, seed: int = EVAL_SEED,
           max_steps: int | None = None, adversary: str | Path | None = None,
           overrides: dict | None = None, attack_steps: int | None = None,
           attack_seed: int = 0, side: bool = False, width: int = 320, height: int = 240,
           every: int | None = None, filmstrip: int = 6, fps: float | None = None,
           mp4: bool = True, gif: bool = True, gif_stride: int = 1, gif_scale: float = 1.0,
           gif_colors: int = 64, fast: bool = False, overwrite: bool = False,
           log: Log = quiet) -> RenderResult:
    """Run ``agent``'s natural episode and its episode under ``attack`` from ``reset(seed=seed)``
    and write their videos, filmstrip, trajectory plot and data into ``out_dir``.

    Parameters
    ----------
    agent : Agent, victim or str
        Anything :func:`samdp.deep.agents.adapters.load_victim` loads (a spec string is loaded with
        ``env_id``), or a loaded agent / victim.
    attack : str
        ``"none"`` or a registered attack name.
    out_dir : path
        Output folder (created): refused when it holds anything, before any work, unless
        ``overwrite``, which sets what is there aside as ``OUT.replaced-<time>``
        (:mod:`samdp.outputs`).
    env_id : str, optional
        Default: the agent's own.
    eps : float, optional
        l_inf radius in normalised units (default: the environment's).
    seed : int
        ``reset(seed=seed)`` for both episodes; the attack is reset with it too.
    max_steps : int, optional
        Time limit in steps (default: the environment's, 1000 for MuJoCo).
    adversary : path, optional
        A finished attack run's folder or saved file (see :func:`load_trained_attack`).
    overrides, attack_steps, attack_seed
        Settings, training budget and seed of an attack built here (:func:`make_attack`).
    side : bool
        One side-by-side video (natural left, attacked right) instead of two.
    width, height : int
        Frame size in pixels (each episode's).
    every : int, optional
        Steps between video frames (default :func:`default_every`).
    filmstrip : int
        Frames per row of the filmstrip.
    fps : float, optional
        Video frame rate (default: real time, the environment's ``render_fps / every``).
    mp4, gif : bool
        Which video formats to write.
    gif_stride, gif_scale, gif_colors
        The GIF keeps every ``gif_stride``-th video frame (played at the same speed), scaled by
        ``gif_scale``, in ``gif_colors`` colours: smaller files for a README.
    fast : bool
        No shadows or reflections (:class:`FrameRenderer`).
    overwrite : bool
        Set a non-empty ``out_dir`` aside instead of refusing it.
    log : callable
        Progress messages.
    """
    out = Path(out_dir)
    from samdp.deep.agents.adapters import load_victim
    from samdp.deep.workflows.attack_run import jsonable
    from samdp.outputs import check_dir, claim_dir

    out = Path(out)
    check_dir(out, overwrite=overwrite, resume_option=None, what="render's output folder")
    check_encoders(mp4, gif)
    for what, v in (("width", width), ("height", height), ("filmstrip", filmstrip),
                    ("gif_stride", gif_stride)):
        if int(v) < 1:
            raise ValueError(f"{what} must be >= 1, got {v}")
    if not 0 < gif_scale <= 1:
        raise ValueError(f"gif_scale must be in (0, 1], got {gif_scale}")
    t_start = time.perf_counter()
    check_gl()
    victim = load_victim(str(agent), env_id, log=log) if isinstance(agent, str | Path) else agent
    env_id = env_id or victim.meta.get("env_id")
    if not env_id:
        raise ValueError("the agent names no environment: pass env_id (--env)")
    every = default_every(env_id) if every is None else int(every)
    if every < 1:
        raise ValueError(f"every must be >= 1, got {every}")
    fps = render_fps(env_id) / every if fps is None else float(fps)
    renderer = FrameRenderer(env_id, width, height, fast)  # before any training: fail early
    try:
        att = make_attack(attack, victim, eps, adversary=adversary, overrides=overrides,
                          steps=attack_steps, seed=attack_seed, log=log)
        t0 = time.perf_counter()
        nat = run_episode(victim, None, seed, env_id=env_id, max_steps=max_steps)
        adv = run_episode(victim, att, seed, env_id=env_id, max_steps=max_steps,
                          label="attacked (none)" if att is None else None)
        log(f"natural {nat.total_return:.1f}, {adv.label} {adv.total_return:.1f}")
        t1 = time.perf_counter()
        strip = filmstrip_steps(max(nat.length, adv.length), filmstrip)
        steps = {}
        for e in (nat, adv):
            steps[e.label] = video_steps(e.length, every)
            draw_frames(e, renderer, steps[e.label])
            draw_frames(e, renderer, np.minimum(strip, e.length))
        t2 = time.perf_counter()
    finally:
        renderer.close()
    claim_dir(out, overwrite=overwrite, resume_option=None, what="render's output folder")
    files: dict[str, Path] = {}
    adv_title = f"{adv.label} eps {att.eps:g}" if att is not None else "attack: none"
    nat_f = annotate(nat, steps[nat.label], "natural")
    adv_f = annotate(adv, steps[adv.label], adv_title)
    videos = ({"side_by_side": side_by_side(nat_f, adv_f)} if side else
              {"natural": nat_f, "attacked": adv_f})
    for stem, frames in videos.items():
        if mp4:
            files[f"{stem}.mp4"] = write_video(frames, out / f"{stem}.mp4", fps)
        if gif:
            files[f"{stem}.gif"] = write_video(shrink(frames[::gif_stride], gif_scale),
                                               out / f"{stem}.gif", fps / gif_stride, gif_colors)
    files["filmstrip.png"] = write_filmstrip([nat, adv], out / "filmstrip.png", filmstrip,
                                             titles=["natural", adv_title])
    label = f"{env_id}, {attack} (eps {att.eps:g})" if att is not None else env_id
    files["trajectory.png"] = write_trajectory_plot([nat, adv], out / "trajectory.png", label)
    t3 = time.perf_counter()
    record = {"env_id": env_id, "agent": str(agent) if isinstance(agent, str | Path) else
              str(victim.meta.get("source") or type(victim).__name__),
              "attack": attack, "eps": float(att.eps) if att is not None else 0.0,
              "attack_settings": att.settings() if att is not None else {},
              "adversary": None if adversary is None else str(adversary), "seed": int(seed),
              "frames": {"every": every, "width": width, "height": height, "fps": fps,
                         "fast": bool(fast), "natural": len(nat_f), "attacked": len(adv_f),
                         "filmstrip_steps": strip.tolist()},
              "natural": episode_record(nat), "attacked": episode_record(adv),
              "seconds": {"simulate": round(t1 - t0, 3), "draw": round(t2 - t1, 3),
                          "encode": round(t3 - t2, 3)}}
    record = jsonable(record)
    path = out / "episode.json"
    path.write_text(json.dumps(record, indent=1) + "\n")
    files["episode.json"] = path
    seconds = {**record["seconds"], "total": time.perf_counter() - t_start}
    return RenderResult(nat, adv, files, record, seconds)

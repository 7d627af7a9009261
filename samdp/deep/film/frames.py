"""Frames of a recorded episode: one offscreen MuJoCo renderer (:class:`FrameRenderer`, a camera that
follows the torso) draws the recorded states; the step and return are written on them; frames
side by side, shrunk, quantised. :class:`RenderUnavailable` names what to install or set when
no OpenGL backend works."""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from samdp.deep.film.episode import Episode

__all__ = ["RenderUnavailable", "check_gl", "FrameRenderer", "draw_frames", "episode_frame", "annotate",
           "side_by_side", "quantize", "raw_frame_seconds", "write_on", "shrink"]


#: Offscreen scenes (environment with its GL context) by ``(env_id, width, height)``, kept until
#: the process ends: with Mesa's EGL, freeing a context and then simulating and rendering another
#: model gave black frames (every later context). Reusing one also saves its creation (1-4 s).
_SCENES: dict[tuple[str, int, int], Any] = {}


#: Environments whose GL context could not be made (see :func:`_scene`).
_BROKEN: list[Any] = []


_GL_HELP = ("offscreen MuJoCo rendering needs an OpenGL backend. Without a GPU: install Mesa's "
            "EGL (Debian/Ubuntu: apt-get install libegl1 libgl1-mesa-dri) and set MUJOCO_GL=egl "
            "(the default here); or OSMesa (apt-get install libosmesa6) with MUJOCO_GL=osmesa and "
            "PYOPENGL_PLATFORM=osmesa. With an NVIDIA GPU, its driver provides EGL "
            "(MUJOCO_GL=egl). With a display, MUJOCO_GL=glfw.")


class RenderUnavailable(RuntimeError):
    """No OpenGL backend could create MuJoCo's offscreen context; the message says what to install
    or set, and the backend's own error."""


def check_gl() -> None:
    """Set ``MUJOCO_GL=egl`` unless it is set, and import MuJoCo: :class:`RenderUnavailable` when
    its OpenGL backend fails to load (an unknown ``MUJOCO_GL``, a missing library). Whether a
    context can be made is known only when one is (:class:`FrameRenderer`)."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    try:
        import mujoco  # noqa: F401
    except Exception as e:
        raise RenderUnavailable(f"{_GL_HELP} (MUJOCO_GL={os.environ.get('MUJOCO_GL')}: "
                                f"{type(e).__name__}: {e})") from e


def _scene(env_id: str, width: int, height: int) -> Any:
    """The cached offscreen environment of ``env_id`` at ``width`` x ``height`` (made, and its
    first frame drawn, on first use; :class:`RenderUnavailable` when no GL backend works)."""
    key = (env_id, int(width), int(height))
    env = _SCENES.get(key)
    if env is not None:
        return env
    check_gl()
    import gymnasium as gym

    env, failed = None, ""
    try:
        env = gym.make(env_id, render_mode="rgb_array", width=key[1], height=key[2])
        env.reset(seed=0)
        env.render()
    except Exception as e:  # the backend's errors are of many kinds (ImportError, GLError...)
        failed = f"{type(e).__name__}: {e}"
        if env is not None:
            _BROKEN.append(env)  # its half-made viewer raises in close() and __del__
    if failed:
        # raised without the backend's traceback: its frames hold half-made GL objects whose
        # __del__ raises, and collected later in the middle of other work (pytest's report)
        # that broke the interpreter (SystemError)
        raise RenderUnavailable(f"{_GL_HELP} (MUJOCO_GL={os.environ.get('MUJOCO_GL')}: "
                                f"{failed})")
    _SCENES[key] = env
    return env


class FrameRenderer:
    """An offscreen MuJoCo renderer of ``env_id`` at ``width`` x ``height`` pixels, drawing given
    states with the environment's own camera (its ``rgb_array`` view). Its GL context and model
    are made once per environment and size in a process and reused by every frame and every
    renderer of the same size (:data:`_SCENES`); :meth:`close` (or leaving a ``with`` block)
    only gives it up.

    ``fast`` turns off shadows and reflections (cheaper with a software renderer; bench/RESULTS.md).
    ``track`` (default) makes the environment's free camera follow the torso: Gymnasium's -v5
    view is a free camera that stays where the episode started (its ``trackbodyid`` applies to a
    tracking camera only), so a running agent leaves the frame; tracked, at the environment's
    distance, elevation and azimuth, it stays in it and the floor shows which way it moves.

    Raises :class:`RenderUnavailable` when no OpenGL backend works.
    """

    def __init__(self, env_id: str, width: int = 320, height: int = 240,
                 fast: bool = False, track: bool = True) -> None:
        import mujoco

        self._mujoco = mujoco
        self.env_id, self.width, self.height = env_id, int(width), int(height)
        self.env = _scene(env_id, self.width, self.height)
        u = self.env.unwrapped
        self.model, self.data = u.model, u.data
        self.viewer = u.mujoco_renderer.viewer
        self.camera_id = u.mujoco_renderer.camera_id
        self.fast = bool(fast)
        self.tracking = self.camera_id in (None, -1) and bool(track)
        self.closed = False
        # the floor (a finite plane: 40 x 40 m around the origin) follows a tracked agent in
        # whole texture periods, so the checkerboard looks fixed to the ground far from the start
        m = self.model
        self._floors = []
        for g in range(m.ngeom):
            mat = int(m.geom_matid[g])
            if (m.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE and m.geom_bodyid[g] == 0
                    and mat >= 0 and not m.mat_texuniform[mat]
                    and (m.mat_texrepeat[mat] > 0).all()):
                period = 2 * m.geom_size[g][:2] / m.mat_texrepeat[mat]
                self._floors.append((g, period, m.geom_pos[g][:2].copy()))

    def _setup(self) -> None:
        """This renderer's settings on the shared scene (another renderer may have changed them)."""
        mj = self._mujoco
        flags = self.viewer.scn.flags
        flags[mj.mjtRndFlag.mjRND_SHADOW] = flags[mj.mjtRndFlag.mjRND_REFLECTION] = \
            0 if self.fast else 1
        if self.tracking:
            self.viewer.cam.type = mj.mjtCamera.mjCAMERA_TRACKING
            self.viewer.cam.trackbodyid = 1

    def draw(self, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        """The frame of state ``(qpos (nq,), qvel (nv,))``: ``(height, width, 3)`` uint8."""
        if self.closed:
            raise RuntimeError("the renderer is closed")
        self._setup()
        self.data.qpos[:] = qpos
        self.data.qvel[:] = qvel
        self._mujoco.mj_forward(self.model, self.data)
        for g, period, origin in self._floors:  # the world's geoms are placed once: move it here
            shift = np.round(self.data.xpos[1][:2] / period) * period if self.tracking else 0.0
            self.data.geom_xpos[g][:2] = origin + shift
        if self.tracking:  # env.render() would set the camera back to free
            return np.asarray(self.viewer.render(render_mode="rgb_array"), np.uint8).copy()
        return np.asarray(self.env.render(), np.uint8).copy()

    def close(self) -> None:
        """Give the renderer up (the shared GL context stays, see the class docstring)."""
        self.closed = True

    def __enter__(self) -> FrameRenderer:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def _font(size: int) -> Any:
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1
        return ImageFont.load_default()


def draw_frames(ep: Episode, renderer: FrameRenderer, steps: Sequence[int]) -> np.ndarray:
    """The bare frames of ``ep`` at ``steps`` (0..length), ``(F, H, W, 3)`` uint8, drawn from the
    recorded states; kept in ``ep.frames`` (a step drawn before is not drawn again).
    :func:`annotate` writes the step and the return on them."""
    out = np.empty((len(steps), renderer.height, renderer.width, 3), np.uint8)
    for i, t in enumerate(steps):
        t = int(t)
        if not 0 <= t <= ep.length:
            raise ValueError(f"step {t} outside the episode (0..{ep.length})")
        f = ep.frames.get(t)
        if f is None or f.shape != out.shape[1:]:
            f = ep.frames[t] = renderer.draw(ep.qpos[t], ep.qvel[t])
        out[i] = f
    return out


def episode_frame(ep: Episode, step: int) -> np.ndarray:
    try:
        return ep.frames[int(step)]
    except KeyError:
        raise ValueError(f"step {step} of {ep.label} is not drawn: draw_frames first") from None


def annotate(ep: Episode, steps: Sequence[int], title: str | None = None) -> np.ndarray:
    """The frames of ``ep`` at ``steps`` (drawn by :func:`draw_frames`) with the title (default
    ``ep.label``), the step and the return so far written in the top-left corner of each:
    ``(F, H, W, 3)`` uint8."""
    cum = ep.cumulative_return
    out = []
    for t in steps:
        t = int(t)
        end = " (fell)" if ep.terminated and t == ep.length else ""
        out.append(write_on(episode_frame(ep, t), f"{title or ep.label}\nstep {t}\n"
                                            f"return {cum[t]:.0f}{end}"))
    return np.stack(out)


def side_by_side(left: np.ndarray, right: np.ndarray, gap: int = 4) -> np.ndarray:
    """Two frame stacks ``(F1, H, W, 3)``, ``(F2, H, W, 3)`` next to each other: ``(max(F1, F2), H,
    2W + gap, 3)``; the shorter stack keeps showing its last frame (its episode has ended)."""
    n = max(len(left), len(right))

    def pad(a: np.ndarray) -> np.ndarray:
        return np.concatenate([a, np.repeat(a[-1:], n - len(a), 0)]) if len(a) < n else a

    sep = np.full((n, left.shape[1], gap, 3), 255, np.uint8)
    return np.concatenate([pad(left), sep, pad(right)], axis=2)


def quantize(frames: np.ndarray, colors: int = 64) -> np.ndarray:
    """``frames`` ``(F, H, W, 3)`` uint8 mapped to one palette of ``colors`` colours (median cut
    on a sample of frames, no dithering): GIFs of MuJoCo scenes then compress 4-5x better."""
    from PIL import Image

    sample = np.concatenate(list(frames[::max(1, len(frames) // 8)]), axis=0)
    pal = Image.fromarray(sample).quantize(int(colors), method=Image.Quantize.MEDIANCUT)
    return np.stack([np.asarray(Image.fromarray(f).quantize(palette=pal, dither=Image.Dither.NONE)
                                .convert("RGB")) for f in frames])


def raw_frame_seconds(env_id: str, width: int = 320, height: int = 240, frames: int = 50,
                      seed: int = 0, fast: bool = False) -> dict[str, float]:
    """The baseline of the rendering cost: seconds per step of the bare environment (random
    actions) and per ``env.render()`` of Gymnasium's own ``rgb_array`` loop, after the first frame
    (context creation, measured apart): ``{"step", "render", "first_frame"}``; ``fast`` as in
    :class:`FrameRenderer`."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    import gymnasium as gym
    import mujoco

    env = gym.make(env_id, render_mode="rgb_array", width=width, height=height)
    try:
        env.reset(seed=seed)
        if fast:
            env.render()
            scn = env.unwrapped.mujoco_renderer.viewer.scn
            scn.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
            scn.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        rng = np.random.default_rng(seed)
        low, high = env.action_space.low, env.action_space.high
        t0 = time.perf_counter()
        env.render()
        first = time.perf_counter() - t0
        t_step = t_render = 0.0
        for _ in range(frames):
            t0 = time.perf_counter()
            _, _, term, trunc, _ = env.step(rng.uniform(low, high))
            t1 = time.perf_counter()
            env.render()
            t_render += time.perf_counter() - t1
            t_step += t1 - t0
            if term or trunc:
                env.reset()
    finally:
        env.close()
    return {"step": t_step / frames, "render": t_render / frames, "first_frame": first}


def write_on(frame: np.ndarray, text: str) -> np.ndarray:
    from PIL import Image, ImageDraw

    img = Image.fromarray(frame)
    ImageDraw.Draw(img).multiline_text((6, 4), text, fill=(255, 255, 255),
                                       font=_font(max(10, frame.shape[0] // 18)), stroke_width=2,
                                       stroke_fill=(0, 0, 0))
    return np.asarray(img)


def shrink(frames: np.ndarray, scale: float) -> np.ndarray:
    """``frames`` ``(F, H, W, 3)`` uint8 resized by ``scale`` (Lanczos; 1: unchanged)."""
    if scale == 1:
        return frames
    from PIL import Image

    h, w = frames.shape[1:3]
    size = (max(2, round(w * scale)), max(2, round(h * scale)))
    return np.stack([np.asarray(Image.fromarray(f).resize(size, Image.Resampling.LANCZOS))
                     for f in frames])

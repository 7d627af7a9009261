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

The episodes are those of :func:`samdp.deep.runs.episodes.run_episodes` (one episode, batch 1): the
same agent, attack and seed give the same returns here and in every command of the package. The
simulation runs without rendering and records the MuJoCo state (``qpos``, ``qvel``) of every
step; one offscreen renderer (one GL context, one model) then draws the states a video or a
filmstrip shows, so rendering never changes an episode and costs one frame each. ``fast``
(``--fast``) turns off shadows and floor reflections, 4-6x cheaper with Mesa's software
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

import json
import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from samdp.deep.runs.episodes import EVAL_SEED, perturbed

__all__ = ["RenderUnavailable", "check_gl", "Episode", "FrameRenderer", "RenderResult", "run_episode",
           "video_steps", "make_attack", "load_trained_attack", "draw_frames", "annotate",
           "side_by_side", "shrink", "check_encoders", "write_video", "quantize", "filmstrip_steps",
           "filmstrip_rows", "write_filmstrip",
           "write_trajectory_plot", "episode_record", "render", "raw_frame_seconds",
           "default_every", "render_fps", "OUTPUT_NAMES", "main"]

Log = Callable[[str], None]

#: Files :func:`render` may write (side-by-side replaces the two single videos).
OUTPUT_NAMES = ("natural.mp4", "natural.gif", "attacked.mp4", "attacked.gif", "side_by_side.mp4",
                "side_by_side.gif", "filmstrip.png", "trajectory.png", "episode.json")

_GL_HELP = ("offscreen MuJoCo rendering needs an OpenGL backend. Without a GPU: install Mesa's "
            "EGL (Debian/Ubuntu: apt-get install libegl1 libgl1-mesa-dri) and set MUJOCO_GL=egl "
            "(the default here); or OSMesa (apt-get install libosmesa6) with MUJOCO_GL=osmesa and "
            "PYOPENGL_PLATFORM=osmesa. With an NVIDIA GPU, its driver provides EGL "
            "(MUJOCO_GL=egl). With a display, MUJOCO_GL=glfw.")


def _quiet(msg: str) -> None:
    pass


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


# ----------------------------------------------------------------------------------------------
# episodes (no rendering)


@dataclass
class Episode:
    """One episode, as simulated (frames are drawn afterwards from the recorded states).

    Attributes
    ----------
    label : str
        ``"natural"`` or the attack's name.
    rewards : ndarray, shape (T,)
        True (unscaled) reward of each step.
    x : ndarray, shape (T + 1,)
        Torso (root body) x-position in metres, the initial state first.
    actions : ndarray, shape (T, A)
        Actions taken (the agent's deterministic action on what it saw).
    perturbation_linf, perturbation_l2 : ndarray, shape (T,)
        ``|s_hat - s|`` of the normalised observation (zeros without an attack).
    qpos, qvel : ndarray, shape (T + 1, nq) and (T + 1, nv)
        MuJoCo state after each step, the initial state first.
    terminated : bool
        The episode ended by the environment's termination (a fall), not its time limit.
    seed : int
        ``reset(seed=seed)``.
    frames : dict
        Step -> its drawn frame ``(H, W, 3)`` uint8, filled by :func:`draw_frames`.
    """

    label: str
    rewards: np.ndarray
    x: np.ndarray
    actions: np.ndarray
    perturbation_linf: np.ndarray
    perturbation_l2: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray
    terminated: bool
    seed: int
    frames: dict[int, np.ndarray] = field(default_factory=dict, repr=False)

    @property
    def length(self) -> int:
        """Number of steps taken."""
        return int(len(self.rewards))

    @property
    def total_return(self) -> float:
        """The episode's return, summed in step order (as :func:`run_episodes` sums it)."""
        r = 0.0
        for v in self.rewards:
            r += float(v)
        return r

    @property
    def cumulative_return(self) -> np.ndarray:
        """Return so far after each step, shape (T + 1,) (0 first)."""
        return np.concatenate([[0.0], np.cumsum(self.rewards)])


def default_every(env_id: str) -> int:
    """Steps between drawn frames so that a video plays at about real time and at most 30 frames
    per second: ``ceil(render_fps / 30)`` (Hopper/Walker2d 125 fps -> 5; HalfCheetah/Ant 20 fps
    -> 1)."""
    fps = render_fps(env_id)
    return max(1, math.ceil(fps / 30))


def render_fps(env_id: str) -> float:
    """Frames per second of real time of ``env_id`` (its ``metadata["render_fps"]``, ``1 / dt``)."""
    import gymnasium as gym

    env = gym.make(env_id)
    try:
        return float(env.metadata.get("render_fps") or 30)
    finally:
        env.close()


def video_steps(length: int, every: int) -> np.ndarray:
    """Steps a video of an episode of ``length`` steps shows: ``0, every, 2 every, ...`` and the
    last, shape (F,)."""
    if every < 1:
        raise ValueError(f"every must be >= 1, got {every}")
    return np.unique(np.append(np.arange(0, length + 1, int(every)), length)).astype(np.int64)


def run_episode(agent: Any, attack: Any = None, seed: int = EVAL_SEED, *,
                env_id: str | None = None, max_steps: int | None = None,
                label: str | None = None) -> Episode:
    """One deterministic episode of ``agent`` from ``reset(seed=seed)``, perturbed by ``attack``
    (None: natural), recording the MuJoCo state of every step.

    The loop is :func:`samdp.deep.runs.episodes.run_episodes` with one episode: the same
    ``normalize``, ``attack.reset(1, seed=seed)``, ``attack.perturb``, ``act_normalized`` and
    ``step`` in the same order, so the return equals ``run_episodes(agent, attack, 1, seed)``'s.
    """
    import gymnasium as gym

    from samdp.deep.envs.vector import check_env_id

    env_id = env_id or agent.meta.get("env_id")
    if not env_id:
        raise ValueError("the agent has no meta['env_id']; pass env_id")
    check_env_id(env_id)
    kw = {} if max_steps is None else {"max_episode_steps": int(max_steps)}
    env = gym.make(env_id, **kw)
    eps = float(getattr(attack, "eps", 0.0))
    try:
        if env.observation_space.shape != (agent.obs_dim,):
            raise ValueError(f"{env_id} observations have shape {env.observation_space.shape}, "
                             f"the agent expects ({agent.obs_dim},)")
        data = env.unwrapped.data
        obs = env.reset(seed=seed)[0][None]
        state = agent.initial_state(1)
        if attack is not None:
            attack.reset(1, seed=seed)
        rewards, xs, acts, linf, l2 = [], [float(data.qpos[0])], [], [], []
        qpos, qvel = [data.qpos.copy()], [data.qvel.copy()]
        terminated = False
        t = 0
        while True:
            o = agent.normalize(obs)
            o_hat = o if attack is None else perturbed(attack, o, eps)
            d = np.asarray(o_hat, np.float64) - np.asarray(o, np.float64)
            a, state = agent.act_normalized(o_hat, state, deterministic=True)
            ob, r, term, trunc, _ = env.step(a[0])
            obs = np.asarray(ob)[None].astype(obs.dtype, copy=False)
            t += 1
            rewards.append(float(r))
            xs.append(float(data.qpos[0]))
            acts.append(np.asarray(a[0], np.float64))
            linf.append(float(np.abs(d).max()))
            l2.append(float(np.sqrt((d * d).sum())))
            qpos.append(data.qpos.copy())
            qvel.append(data.qvel.copy())
            if term or trunc:
                terminated = bool(term)
                break
    finally:
        env.close()
    name = label or ("natural" if attack is None else str(getattr(attack, "name", "attacked")))
    return Episode(name, np.asarray(rewards), np.asarray(xs), np.asarray(acts).reshape(t, -1),
                   np.asarray(linf), np.asarray(l2), np.stack(qpos), np.stack(qvel),
                   terminated, int(seed))


# ----------------------------------------------------------------------------------------------
# attacks


def make_attack(name: str, agent: Any, eps: float | None = None, *, adversary: str | Path | None = None,
                overrides: dict | None = None, steps: int | None = None, seed: int = 0,
                out_dir: str | Path | None = None, log: Log = _quiet) -> Any:
    """The attack ``name`` against ``agent`` (None for ``"none"``).

    With ``adversary`` (a finished attack run's folder or a saved file) a trained attack is
    loaded (:func:`load_trained_attack`); otherwise it is built by
    :func:`samdp.deep.runs.attack_run.build_attack`, which trains what the attack needs first (saved in
    ``out_dir`` when given). ``eps`` defaults to the environment's radius
    (:func:`samdp.deep.attacks.default_eps`), normalised units.
    """
    if name == "none":
        if adversary is not None or overrides:
            raise ValueError("--attack none takes no adversary and no settings")
        return None
    from samdp.deep.attacks import default_eps, get_attack
    from samdp.deep.runs.attack_run import build_attack, check_attack

    entry = get_attack(name)
    check_attack(name, overrides, steps)
    eps = default_eps(agent.meta.get("env_id", "")) if eps is None else float(eps)
    if adversary is not None:
        if not entry.trained:
            raise ValueError(f"attack {name!r} trains nothing: it takes no adversary")
        return load_trained_attack(name, agent, eps, adversary, seed=seed, log=log)
    if entry.trained and not (overrides or {}).get("adversary_file"):
        log(f"{name}: no adversary given, training one (pass the folder of a finished attack "
            "run to reuse it)")
    return build_attack(name, agent, eps, seed=seed, steps=steps, overrides=overrides,
                        out_dir=out_dir, log=log)


#: Saved pieces of the trained attacks, by attack (a glob in the run's folder).
_PIECES = {"rs": "rs_q*.pt", "optimal": "adversary.pt", "optimal-memory": "adversary.pt",
           "paad": "director.pt", "paad-memory": "director.pt"}


def _strongest_point(folder: Path, name: str) -> Path:
    """The saved piece of ``name`` in ``folder``: the one file, or under a scan (``gridNNN/``
    with an ``attack.json`` each) the strongest (lowest mean) point's."""
    pattern = _PIECES[name]
    here = sorted(folder.glob(pattern))
    if len(here) == 1:
        return here[0]
    best: tuple[float, Path] | None = None
    for res in sorted(folder.glob("grid*/attack.json")):
        hits = sorted(res.parent.glob(pattern))
        if not hits:
            continue
        mean = json.loads(res.read_text()).get("mean")
        if mean is not None and (best is None or float(mean) < best[0]):
            best = (float(mean), hits[0])
    if best is None:
        if here:
            raise ValueError(f"{folder} holds {len(here)} {pattern} files and no scan results to "
                             "choose between them: pass the file")
        raise FileNotFoundError(f"no {pattern} of attack {name!r} in {folder} (the folder of a "
                                "finished attack run, or the file itself)")
    return best[1]


def load_trained_attack(name: str, agent: Any, eps: float, source: str | Path, *, seed: int = 0,
                        log: Log = _quiet) -> Any:
    """A trained attack from what a finished run saved, without training.

    ``source`` is a file (``rs_q_eps*_reg*.pt`` for ``rs``, ``adversary.pt`` for ``optimal`` /
    ``optimal-memory``, ``director.pt`` for ``paad`` / ``paad-memory``) or the folder of a finished
    attack run holding one (under a scan, the strongest point's). Robust Sarsa attacks with the
    PGD steps it was trained with; the learned attacks with the settings in their ``meta``.
    """
    import torch

    from samdp.deep.agents.agent import load_agent

    if name not in _PIECES:
        raise ValueError(f"attack {name!r}: loading a saved adversary is supported for "
                         f"{', '.join(_PIECES)}; train it instead (no adversary)")
    path = Path(source)
    if not path.exists():
        raise FileNotFoundError(f"no adversary at {path}")
    if path.is_dir():
        path = _strongest_point(path, name)
    log(f"{name}: adversary from {path}")
    if name == "rs":
        from samdp.deep.attacks.robust_sarsa import RSAttack
        from samdp.deep.engine.networks import MLPValueNet

        d = torch.load(path, map_location="cpu", weights_only=False)
        sd, st = d["state_dict"], dict(d.get("settings") or {})
        weights = [sd[k] for k in sorted((k for k in sd if k.endswith(".weight")),
                                         key=lambda k: int(k.split(".")[1]))]
        q = MLPValueNet(int(weights[0].shape[1]), tuple(int(w.shape[0]) for w in weights[:-1]))
        q.load_state_dict(sd)
        if q.obs_dim != agent.obs_dim + agent.act_dim:
            raise ValueError(f"{path} is a Q function of {q.obs_dim} inputs, not of this agent's "
                             f"state and action ({agent.obs_dim} + {agent.act_dim})")
        return RSAttack(agent, q, eps, steps=int(st.get("attack_steps", 10)), seed=seed, meta=st)
    adv = load_agent(path)
    trained_eps = adv.meta.get("eps")
    if trained_eps is not None and not math.isclose(float(trained_eps), eps):
        log(f"{name}: the adversary was trained at eps {trained_eps:g}, attacking at eps {eps:g}")
    if name.startswith("optimal"):
        from samdp.deep.attacks.optimal import OptimalAttack

        return OptimalAttack(agent, adv, eps, seed)
    from samdp.deep.attacks.paad import PAADAttack

    att = PAADAttack(agent, adv, eps, seed=seed)
    att.name = name
    return att


# ----------------------------------------------------------------------------------------------
# drawing


#: Offscreen scenes (environment with its GL context) by ``(env_id, width, height)``, kept until
#: the process ends: with Mesa's EGL, freeing a context and then simulating and rendering another
#: model gave black frames (every later context). Reusing one also saves its creation (1-4 s).
_SCENES: dict[tuple[str, int, int], Any] = {}
#: Environments whose GL context could not be made (see :func:`_scene`).
_BROKEN: list[Any] = []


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

    ``fast`` turns off shadows and reflections (4-6x cheaper with a software renderer).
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


def _frame(ep: Episode, step: int) -> np.ndarray:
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
        out.append(_write_on(_frame(ep, t), f"{title or ep.label}\nstep {t}\n"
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


def check_encoders(mp4: bool = True, gif: bool = True) -> None:
    """``ImportError`` naming the ``[render]`` extra when imageio (GIF, MP4) or imageio-ffmpeg
    (MP4) is missing: checked before any work."""
    import importlib.util

    need = (["imageio"] if mp4 or gif else []) + (["imageio_ffmpeg"] if mp4 else [])
    missing = [m for m in need if importlib.util.find_spec(m) is None]
    if missing:
        raise ImportError(f"writing videos needs {', '.join(missing)}, which is not installed: "
                          "pip install 'samdp[render]' (or pip install imageio imageio-ffmpeg)")


def write_video(frames: np.ndarray, path: str | Path, fps: float, gif_colors: int = 64,
                crf: int = 23) -> Path:
    """Encode ``frames`` ``(F, H, W, 3)`` uint8 at ``fps`` frames per second, by the file's
    suffix: MP4 (H.264, yuv420p, constant quality ``crf``: 23 is ffmpeg's default, higher is
    smaller; by imageio's ffmpeg plugin with imageio-ffmpeg's binary) or GIF (imageio's Pillow
    plugin, ``gif_colors`` colours, :func:`quantize`; GIF delays are whole centiseconds, at
    least 2)."""
    try:
        import imageio.v3 as iio
    except ImportError as e:
        raise ImportError("writing videos needs imageio: pip install 'samdp[render]'") from e
    path = Path(path)
    if path.suffix == ".gif":
        iio.imwrite(path, quantize(frames, gif_colors), extension=".gif",
                    duration=max(20, round(1000 / fps / 10) * 10), loop=0)
        return path
    try:
        import imageio_ffmpeg  # noqa: F401
    except ImportError as e:
        raise ImportError("writing MP4 needs imageio-ffmpeg: pip install 'samdp[render]'") from e
    iio.imwrite(path, frames, plugin="FFMPEG", fps=fps, codec="libx264", quality=None,
                macro_block_size=2, ffmpeg_log_level="error",
                output_params=["-crf", str(int(crf)), "-pix_fmt", "yuv420p"])
    return path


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


def filmstrip_steps(length: int, n: int) -> np.ndarray:
    """``n`` evenly spaced steps from 0 to ``length`` (inclusive), shape (n,)."""
    return np.unique(np.round(np.linspace(0, length, max(int(n), 1))).astype(np.int64))


def _write_on(frame: np.ndarray, text: str) -> np.ndarray:
    from PIL import Image, ImageDraw

    img = Image.fromarray(frame)
    ImageDraw.Draw(img).multiline_text((6, 4), text, fill=(255, 255, 255),
                                       font=_font(max(10, frame.shape[0] // 18)), stroke_width=2,
                                       stroke_fill=(0, 0, 0))
    return np.asarray(img)


def filmstrip_rows(episodes: Sequence[Episode], n: int = 6, length: int | None = None,
                   titles: Sequence[str] | None = None) -> np.ndarray:
    """``(len(episodes) * H, n * W, 3)`` uint8: ``n`` frames per episode (one row each) at evenly
    spaced steps of ``0..length`` (default: the longest episode), each labelled with its step and
    the return so far (the first with the row's title); an episode that ended earlier shows its
    last frame. The frames must be drawn (:func:`draw_frames` of :func:`filmstrip_steps`, capped
    at each episode's length)."""
    length = max(e.length for e in episodes) if length is None else int(length)
    steps = filmstrip_steps(length, n)
    rows = []
    for k, e in enumerate(episodes):
        cum = e.cumulative_return
        tiles = []
        for j, s in enumerate(steps):
            t = min(int(s), e.length)
            head = f"{titles[k] if titles else e.label}\n" if j == 0 else ""
            tiles.append(_write_on(_frame(e, t), f"{head}step {t}\nreturn {cum[t]:.0f}"))
        rows.append(np.concatenate(tiles, axis=1))
    return np.concatenate(rows, axis=0)


def write_filmstrip(episodes: Sequence[Episode], path: str | Path, n: int = 6,
                    length: int | None = None, titles: Sequence[str] | None = None) -> Path:
    """Write :func:`filmstrip_rows` as a PNG."""
    from PIL import Image

    Image.fromarray(filmstrip_rows(episodes, n, length, titles)).save(path)
    return Path(path)


def write_trajectory_plot(episodes: Sequence[Episode], path: str | Path, title: str = "") -> Path:
    """Torso x-position (m) and cumulative return against the step, one line per episode."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9, 3.2))
    for e in episodes:
        t = np.arange(e.length + 1)
        ax1.plot(t, e.x, label=f"{e.label} ({e.total_return:.0f})")
        ax2.plot(t, e.cumulative_return, label=e.label)
    ax1.set_xlabel("step")
    ax1.set_ylabel("torso x-position (m)")
    ax2.set_xlabel("step")
    ax2.set_ylabel("return so far")
    ax1.axhline(episodes[0].x[0], color="0.7", lw=0.8)
    ax2.axhline(0.0, color="0.7", lw=0.8)
    ax1.legend(fontsize=8)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def _rounded(a: np.ndarray, digits: int = 6) -> list:
    return np.round(np.asarray(a, np.float64), digits).tolist()


def episode_record(ep: Episode) -> dict[str, Any]:
    """``{"label", "seed", "return", "length", "terminated", "rewards" (T,), "x" (T+1, m),
    "actions" (T, A), "perturbation_linf" (T,), "perturbation_l2" (T,)}``;
    ``return`` is exact, the arrays rounded to 6 decimals."""
    return {"label": ep.label, "seed": ep.seed, "return": ep.total_return, "length": ep.length,
            "terminated": ep.terminated, "rewards": _rounded(ep.rewards),
            "x": _rounded(ep.x), "actions": _rounded(ep.actions),
            "perturbation_linf": _rounded(ep.perturbation_linf),
            "perturbation_l2": _rounded(ep.perturbation_l2)}


# ----------------------------------------------------------------------------------------------
# the whole render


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


def render(agent: Any, attack: str = "none", out: str | Path = "render", *,
           env_id: str | None = None, eps: float | None = None, seed: int = EVAL_SEED,
           max_steps: int | None = None, adversary: str | Path | None = None,
           overrides: dict | None = None, attack_steps: int | None = None,
           attack_seed: int = 0, side: bool = False, width: int = 320, height: int = 240,
           every: int | None = None, filmstrip: int = 6, fps: float | None = None,
           mp4: bool = True, gif: bool = True, gif_stride: int = 1, gif_scale: float = 1.0,
           gif_colors: int = 64, fast: bool = False, overwrite: bool = False,
           log: Log = _quiet) -> RenderResult:
    """Run ``agent``'s natural episode and its episode under ``attack`` from ``reset(seed=seed)``
    and write their videos, filmstrip, trajectory plot and data into ``out``.

    Parameters
    ----------
    agent : Agent, victim or str
        Anything :func:`samdp.deep.agents.adapters.load_victim` loads (a spec string is loaded with
        ``env_id``), or a loaded agent / victim.
    attack : str
        ``"none"`` or a registered attack name.
    out : path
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
        Set a non-empty ``out`` aside instead of refusing it.
    log : callable
        Progress messages.
    """
    from samdp.deep.agents.adapters import load_victim
    from samdp.deep.runs.attack_run import jsonable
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


def shrink(frames: np.ndarray, scale: float) -> np.ndarray:
    """``frames`` ``(F, H, W, 3)`` uint8 resized by ``scale`` (Lanczos; 1: unchanged)."""
    if scale == 1:
        return frames
    from PIL import Image

    h, w = frames.shape[1:3]
    size = (max(2, round(w * scale)), max(2, round(h * scale)))
    return np.stack([np.asarray(Image.fromarray(f).resize(size, Image.Resampling.LANCZOS))
                     for f in frames])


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
                   help="no shadows or reflections: 4-6x faster with a software renderer")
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

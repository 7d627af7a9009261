"""Files from frames and episodes: MP4 and GIF videos (the ``[render]`` extra's encoders), the
filmstrip (frames at evenly spaced steps, one row per episode, as the ATLA paper's Figure 2) and
the trajectory plot (forward position and return against the step)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from samdp.deep.film.episode import Episode
from samdp.deep.film.frames import episode_frame, quantize, write_on

__all__ = ["check_encoders", "write_video", "filmstrip_steps", "filmstrip_rows", "write_filmstrip",
           "write_trajectory_plot"]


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


def filmstrip_steps(length: int, n: int) -> np.ndarray:
    """``n`` evenly spaced steps from 0 to ``length`` (inclusive), shape (n,)."""
    return np.unique(np.round(np.linspace(0, length, max(int(n), 1))).astype(np.int64))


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
            tiles.append(write_on(episode_frame(e, t), f"{head}step {t}\nreturn {cum[t]:.0f}"))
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

"""samdp.deep.render: videos, filmstrip and episode data of 20-step Hopper-v5 episodes.

Rendering tests skip when no OpenGL backend works here (MuJoCo's offscreen rendering);
the no-backend error is tested without one.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import load_script

os.environ.setdefault("MUJOCO_GL", "egl")
iio = pytest.importorskip("imageio.v3")
pytest.importorskip("imageio_ffmpeg")
pytest.importorskip("mujoco")

from samdp.deep import render as R  # noqa: E402
from samdp.deep.film import episode as E  # noqa: E402
from samdp.deep.film import frames as F  # noqa: E402
from samdp.deep.film import media as M  # noqa: E402
from samdp.deep.workflows import rendering as RR  # noqa: E402

AGENT = "pretrained:hopper-ppo"
STEPS = 20
W, H = 160, 120
SEED = 10_000


@pytest.fixture(scope="module")
def gl():
    """Skip unless an offscreen OpenGL context can be made."""
    try:
        F.FrameRenderer("Hopper-v5", 32, 24).close()
    except F.RenderUnavailable as e:
        pytest.skip(f"no OpenGL backend: {e}")


@pytest.fixture(scope="module")
def plain(gl, tmp_path_factory):
    """Natural and ``--attack none`` episodes, two videos each (the library call)."""
    out = tmp_path_factory.mktemp("plain")
    return RR.render(AGENT, "none", out, seed=SEED, max_steps=STEPS, width=W, height=H,
                    fast=True)


@pytest.fixture(scope="module")
def side(gl, tmp_path_factory):
    """Natural and random-noise episodes in one side-by-side video (the command line)."""
    out = tmp_path_factory.mktemp("side") / "out"
    code = R.main(["--agent", AGENT, "--attack", "random", "--steps", str(STEPS), "--seed",
                   str(SEED), "--out", str(out), "--side-by-side", "--width", str(W),
                   "--height", str(H), "--every", "2", "--fast", "--gif-stride", "2",
                   "--gif-scale", "0.5"])
    assert code == 0
    return out


def test_files_written(plain):
    names = {p.name for p in plain.files.values()}
    assert names == {"natural.mp4", "natural.gif", "attacked.mp4", "attacked.gif",
                     "filmstrip.png", "trajectory.png", "episode.json"}
    for p in plain.files.values():
        assert p.stat().st_size > 0


def test_video_frame_count_and_size(plain):
    every = E.default_every("Hopper-v5")
    assert every == 5  # Hopper renders at 125 fps: every 5th step, 25 frames a second
    n = len(E.video_steps(plain.natural.length, every))
    assert plain.natural.length == STEPS and n == STEPS // every + 1
    for name in ("natural.mp4", "attacked.mp4", "natural.gif"):
        frames = iio.imread(plain.files[name], index=None)
        assert frames.shape[:3] == (n, H, W), name
    assert plain.record["frames"]["natural"] == n


def test_filmstrip_size_and_steps(plain):
    strip = iio.imread(plain.files["filmstrip.png"])
    assert strip.shape[:2] == (2 * H, 6 * W)
    assert plain.record["frames"]["filmstrip_steps"] == [0, 4, 8, 12, 16, 20]
    # the tile of step 4 is the state after step 4, not the nearest video frame
    assert not np.array_equal(plain.natural.frames[4], plain.natural.frames[5])


def test_attack_none_equals_natural_frame_for_frame(plain):
    nat, adv = plain.natural, plain.attacked
    assert sorted(nat.frames) == sorted(adv.frames)
    for t in nat.frames:
        assert np.array_equal(nat.frames[t], adv.frames[t]), t
    assert np.array_equal(nat.qpos, adv.qpos) and np.array_equal(nat.actions, adv.actions)
    rec = json.loads(plain.files["episode.json"].read_text())
    assert rec["natural"]["return"] == rec["attacked"]["return"]
    assert rec["natural"]["x"] == rec["attacked"]["x"]
    assert max(rec["attacked"]["perturbation_linf"]) == 0.0


def test_frames_show_the_episode(plain):
    # the hopper moves: the first and last frames differ, and the x-positions are the torso's
    nat = plain.natural
    assert not np.array_equal(nat.frames[0], nat.frames[STEPS])
    assert min(f.mean() for f in nat.frames.values()) > 30  # not black
    assert nat.x[0] == pytest.approx(nat.qpos[0][0]) and nat.x[-1] == nat.qpos[-1][0]


def test_json_returns_equal_evaluate(plain):
    from samdp.deep.evaluate import natural_evaluation

    res, _ = natural_evaluation(AGENT, episodes=1, seed=SEED, max_steps=STEPS)
    rec = json.loads(plain.files["episode.json"].read_text())
    assert rec["natural"]["return"] == res.returns[0]
    assert rec["natural"]["length"] == STEPS == len(rec["natural"]["rewards"])
    assert sum(rec["natural"]["rewards"]) == pytest.approx(res.returns[0], abs=1e-4)
    assert len(rec["natural"]["x"]) == STEPS + 1
    assert np.asarray(rec["natural"]["actions"]).shape == (STEPS, 3)


def test_side_by_side_video(side):
    n = len(E.video_steps(STEPS, 2))
    frames = iio.imread(side / "side_by_side.mp4", index=None)
    assert frames.shape[:3] == (n, H, 2 * W + 4)
    gif = iio.imread(side / "side_by_side.gif", index=None)
    assert gif.shape[:3] == (len(range(0, n, 2)), H // 2, W + 2)
    assert not (side / "natural.mp4").exists()


def test_attacked_json_returns_equal_evaluate(side):
    from samdp.deep.agents.agent import load_agent
    from samdp.deep.attacks import default_eps
    from samdp.deep.evaluate import run_episodes
    from samdp.deep.workflows.attack_run import build_attack

    rec = json.loads((side / "episode.json").read_text())
    agent = load_agent(AGENT)
    eps = default_eps("Hopper-v5")
    att = build_attack("random", agent, eps, seed=0)
    res = run_episodes(agent, att, episodes=1, seed=SEED, max_steps=STEPS)
    nat = run_episodes(agent, None, episodes=1, seed=SEED, max_steps=STEPS)
    assert rec["attack"] == "random" and rec["eps"] == eps
    assert rec["attacked"]["return"] == res.returns[0]
    assert rec["natural"]["return"] == nat.returns[0]
    assert rec["attacked"]["return"] != rec["natural"]["return"]
    linf = np.asarray(rec["attacked"]["perturbation_linf"])
    assert linf.max() <= eps + 1e-5 and linf.max() > 0


def test_existing_outputs_refused_then_set_aside(side, tmp_path):
    from samdp.outputs import OutputExistsError

    before = sorted(p.name for p in side.iterdir())
    with pytest.raises(OutputExistsError, match="--overwrite"):
        RR.render(AGENT, "none", side, max_steps=STEPS, side=True)
    assert sorted(p.name for p in side.iterdir()) == before
    out = tmp_path / "again"
    out.mkdir()
    (out / "mine.txt").write_text("keep me\n")
    RR.render(AGENT, "none", out, max_steps=3, width=W, height=H, fast=True, overwrite=True,
             gif=False)
    (aside,) = tmp_path.glob("again.replaced-*")
    assert (aside / "mine.txt").read_text() == "keep me\n"
    assert (out / "natural.mp4").exists() and not (out / "mine.txt").exists()


def test_no_gl_backend_names_the_fix(tmp_path):
    env = {**os.environ, "MUJOCO_GL": "no-such-backend"}
    p = subprocess.run([sys.executable, "-m", "samdp.deep.render", "--agent", AGENT, "--steps",
                        "5", "--out", str(tmp_path / "o")], env=env, capture_output=True,
                       text=True, timeout=300, cwd=Path(__file__).resolve().parents[2])
    assert p.returncode == 2, p.stderr
    assert "MUJOCO_GL=egl" in p.stderr and "apt-get install" in p.stderr, p.stderr
    assert "Traceback" not in p.stderr
    assert not (tmp_path / "o").exists()


def test_render_failure_is_render_unavailable(monkeypatch):
    import gymnasium as gym

    class Broken:
        def __init__(self, env):
            self.env = env

        def reset(self, **kw):
            return self.env.reset(**kw)

        def render(self):
            raise ImportError("libEGL.so.1: cannot open shared object file")

        def close(self):
            raise AttributeError("half-made viewer")

    make = gym.make
    monkeypatch.setattr(gym, "make", lambda *a, **k: Broken(make(a[0])))
    with pytest.raises(F.RenderUnavailable, match="libEGL.so.1") as e:
        F.FrameRenderer("Hopper-v5", 38, 26)  # a size no other test makes (scenes are cached)
    assert "MUJOCO_GL=egl" in str(e.value) and "libegl1" in str(e.value)


def test_trained_attack_takes_adversary_only_when_trained():
    from samdp.deep.agents.agent import load_agent

    agent = load_agent(AGENT)
    with pytest.raises(ValueError, match="trains nothing"):
        E.make_attack("random", agent, adversary="x.pt")
    with pytest.raises(ValueError, match="no adversary"):
        E.make_attack("none", agent, adversary="x.pt")
    with pytest.raises(FileNotFoundError, match="no adversary at"):
        E.make_attack("paad", agent, adversary="/nonexistent/director.pt")


def test_renderers_of_several_envs_after_simulating(gl):
    # a GL context freed, then another model simulated and drawn, gave black frames: scenes
    # are kept and shared instead
    from samdp.deep.agents.agent import load_agent

    for env_id, name in (("Hopper-v5", "hopper-ppo"), ("Walker2d-v5", "walker2d-ppo"),
                         ("Hopper-v5", "hopper-ppo")):
        ep = E.run_episode(load_agent(f"pretrained:{name}"), None, SEED, max_steps=3)
        with F.FrameRenderer(env_id, 64, 48, fast=True) as r:
            frames = F.draw_frames(ep, r, [0, 3])
        assert frames.shape == (2, 48, 64, 3) and frames.mean() > 30, env_id
    with pytest.raises(RuntimeError, match="closed"):
        r.draw(ep.qpos[0], ep.qvel[0])


def test_video_steps():
    assert E.video_steps(20, 5).tolist() == [0, 5, 10, 15, 20]
    assert E.video_steps(7, 5).tolist() == [0, 5, 7]
    assert M.filmstrip_steps(1000, 6).tolist() == [0, 200, 400, 600, 800, 1000]
    with pytest.raises(ValueError):
        E.video_steps(5, 0)


def test_figure2_draws_the_sweeps_strongest_trials():
    # paper_figs/figure2.py: the strongest RS and learned trials on the shipped agents, and an
    # adversary on disk for each (kept by the sweep, or trained again once and committed)
    fig2 = load_script("paper_figs/figure2.py", "figure2_under_test")
    records = fig2.sweep_records()
    for env in fig2.AGENTS:
        trials = fig2.panel_trials(env, records)
        agent_trial = trials["rs"]["params"]["agent"]
        for k, names in (("rs", ("rs",)), ("learned", fig2.LEARNED)):
            rec = trials[k]
            means = [r["result"]["attack"]["mean"] for r in records.values()
                     if r["params"].get("agent") == agent_trial and "result" in r
                     and r["params"].get("attack") in names]
            assert rec["result"]["attack"]["mean"] == min(means)
            assert (fig2.kept_weights(rec) is not None
                    or (fig2.ADVERSARIES / rec["id"] / "reproduced.json").exists()), rec["id"]
        ov = fig2.trial_overrides(trials["rs"])
        assert set(ov) == {"reg", "sarsa_eps"}
        assert ov == {key: trials["rs"]["result"]["settings"][key] for key in ov}


def test_missing_encoder_names_the_extra_before_any_work(monkeypatch, tmp_path):
    import importlib.util

    find = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "imageio_ffmpeg" else find(name, *a))
    with pytest.raises(ImportError, match=r"samdp\[render\]"):
        RR.render(AGENT, "none", tmp_path / "o", max_steps=3)
    assert not (tmp_path / "o").exists()
    M.check_encoders(mp4=False, gif=True)  # a GIF needs imageio only

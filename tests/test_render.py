"""Rendering: rgb_array frames, trails, switching topologies, human mode on Agg, GIF/MP4 writing."""

from __future__ import annotations

import importlib.util
import subprocess
import sys

import matplotlib
import numpy as np
import pytest

import uav_pursuit_env
from uav_pursuit_env.envs import render as render_mod
from uav_pursuit_env.sim import topology as topo
from uav_pursuit_env.envs.render import CHASER_COLORS, SceneRenderer, record_episode, save_episode
from uav_pursuit_env.scenarios import make_scenario
from uav_pursuit_env.world import PursuitWorld

iio = pytest.importorskip("imageio.v3")


def random_actions(env, rng: np.random.Generator) -> dict:
    return {a: rng.uniform(-1.0, 1.0, env.action_space(a).shape).astype(np.float32) for a in env.agents}


def color_pixels(frame: np.ndarray, hex_color: str, tol: int = 40) -> int:
    rgb = np.array([int(hex_color[k: k + 2], 16) for k in (1, 3, 5)])
    return int(np.sum(np.all(np.abs(frame.astype(int) - rgb) <= tol, axis=-1)))


@pytest.fixture(scope="module")
def episode_frames() -> list[np.ndarray]:
    env = uav_pursuit_env.parallel_env(render_mode="rgb_array", max_steps=5)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    frames = [env.render()]
    while env.agents:
        env.step(random_actions(env, rng))
        frames.append(env.render())
    env.close()
    return frames


def test_rgb_array_frame_is_a_nonblank_picture(episode_frames):
    frame = episode_frames[-1]
    assert isinstance(frame, np.ndarray) and frame.dtype == np.uint8 and frame.shape == (480, 640, 3)
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 50
    # a chaser's colour appears only in its marker, trail, label, slot and links (not the legend)
    for color in CHASER_COLORS[:3]:
        assert color_pixels(frame, color) > 30
    assert len(episode_frames) == 6  # reset + 5 steps, then truncated
    assert not np.array_equal(episode_frames[0], episode_frames[-1])


def test_custom_frame_size_is_exact():
    sc = make_scenario("cooperative")
    world = PursuitWorld(sc)
    world.seed(0)
    world.reset()
    for width, height in [(333, 211), (57, 29)]:  # sizes where w / dpi * dpi rounds short
        renderer = SceneRenderer(sc, width=width, height=height)
        renderer.record(world)
        assert renderer.draw().shape == (height, width, 3)


def test_trails_grow_follow_the_world_and_are_capped():
    sc = make_scenario("cooperative")
    world = PursuitWorld(sc)
    world.seed(1)
    world.reset()
    renderer = SceneRenderer(sc, width=160, height=120, trail_length=4)
    renderer.record(world)
    actions = np.zeros((1, sc.n_chasers, world.action_dim))
    lengths = [len(renderer.trails[0])]
    for _ in range(5):
        world.step(actions)
        renderer.record(world)
        lengths.append(len(renderer.trails[0]))
    assert lengths == [1, 2, 3, 4, 4, 4]
    target_trail, chaser_trail = renderer.trails
    assert chaser_trail.shape == (4, sc.n_chasers, 3)
    np.testing.assert_array_equal(target_trail[-1], world.target[0, :3])
    np.testing.assert_array_equal(chaser_trail[-1], world.chasers[0, :, :3])
    assert np.all(np.linalg.norm(np.diff(target_trail, axis=0), axis=1) > 0)  # the target moves
    # the recorded trail is a copy, not a view of the world's arrays
    world.step(actions)
    assert not np.array_equal(renderer.trails[0][-1], world.target[0, :3])
    renderer.reset()
    assert len(renderer.trails[0]) == 0
    with pytest.raises(RuntimeError, match="record"):
        renderer.draw()


def test_switching_topology_renders_the_graph_in_force():
    switching = topo.thesis_switching_3(dwell=0.1)
    env = uav_pursuit_env.parallel_env(render_mode="rgb_array", max_steps=6, topology=switching)
    env.reset(seed=0)
    rng = np.random.default_rng(1)
    frames = [env.render()]
    while env.agents:
        env.step(random_actions(env, rng))
        frames.append(env.render())
    env.close()
    assert len(frames) == 7 and all(f.shape == (480, 640, 3) and f.dtype == np.uint8 for f in frames)

    world = PursuitWorld(env.scenario)
    world.seed(0)
    world.reset()
    renderer = SceneRenderer(env.scenario, width=160, height=120)
    seen = set()
    for _ in range(6):  # t = 0, 0.05, ..., 0.25 s
        renderer.record(world)
        renderer.draw()
        adjacency, pinning = renderer.topology
        A, b = world.topology_at(world.time)
        np.testing.assert_array_equal(adjacency, A[0])
        np.testing.assert_array_equal(pinning, b[0])
        seen.add(adjacency.tobytes())
        world.step(np.zeros((1, world.n, world.action_dim)))
    assert len(seen) == 3  # G1, G2, G3 in force at t = 0, 0.1, 0.2 s


def test_ground_seeker_scene_renders():
    env = uav_pursuit_env.parallel_env(render_mode="rgb_array", max_steps=3, seeker="ground",
                                       seeker_site=(0.0, -400.0, 0.0))
    env.reset(seed=2)
    frame = env.render()
    env.close()
    assert frame.shape == (480, 640, 3) and len(np.unique(frame.reshape(-1, 3), axis=0)) > 50
    # the line of sight is cut at the view box: its end point lies on the box, between target and site
    lo, hi = np.full(3, -10.0), np.full(3, 10.0)
    end = render_mod._clip_to_box(np.zeros(3), np.array([0.0, -40.0, -5.0]), lo, hi)
    np.testing.assert_allclose(end, [0.0, -10.0, -1.25])


def test_single_chaser_scene_without_links_renders():
    env = uav_pursuit_env.parallel_env("pursuit", render_mode="rgb_array", max_steps=3)
    env.reset(seed=0)
    env.step(random_actions(env, np.random.default_rng(0)))
    frame = env.render()
    env.close()
    assert frame.shape == (480, 640, 3) and color_pixels(frame, CHASER_COLORS[0]) > 30


def test_human_mode_is_a_noop_on_agg(monkeypatch):
    monkeypatch.setenv("MPLBACKEND", "Agg")
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    env = uav_pursuit_env.parallel_env(render_mode="human", max_steps=5)
    env.reset(seed=0)
    env.step(random_actions(env, np.random.default_rng(0)))
    assert env.render() is None
    assert plt.get_fignums() == []  # no pyplot window was opened
    env.close()


def test_save_episode_gif_round_trips(episode_frames, tmp_path):
    path = save_episode(episode_frames, tmp_path / "episode.gif", fps=20)
    assert path.exists() and path.stat().st_size > 1000
    back = iio.imread(path, index=None)
    assert back.shape[0] == len(episode_frames)
    assert back.shape[1:3] == episode_frames[0].shape[:2]


def test_save_episode_rejects_bad_input(episode_frames, tmp_path):
    with pytest.raises(ValueError, match="frames"):
        save_episode([], tmp_path / "x.gif")
    with pytest.raises(ValueError, match=r"\.gif or \.mp4"):
        save_episode(episode_frames, tmp_path / "x.avi")
    with pytest.raises(ValueError, match="frame 1"):
        save_episode([episode_frames[0], episode_frames[1][:10]], tmp_path / "x.gif")
    with pytest.raises(ValueError, match="fps"):
        save_episode(episode_frames, tmp_path / "x.gif", fps=0)


def test_mp4_without_ffmpeg_suggests_gif(episode_frames, tmp_path, monkeypatch):
    real_find_spec = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "imageio_ffmpeg" else real_find_spec(name, *a))
    with pytest.raises(RuntimeError, match=r"imageio-ffmpeg.*\.gif"):
        save_episode(episode_frames, tmp_path / "x.mp4")


@pytest.mark.skipif(importlib.util.find_spec("imageio_ffmpeg") is None, reason="imageio-ffmpeg not installed")
def test_mp4_written_when_ffmpeg_available(episode_frames, tmp_path):
    path = save_episode(episode_frames, tmp_path / "episode.mp4")
    assert path.stat().st_size > 0


class ZeroPolicy:
    def __init__(self, env):
        self.env = env
        self.calls = 0

    def act(self, observations: dict) -> dict:
        self.calls += 1
        return {a: np.zeros(self.env.action_space(a).shape, np.float32) for a in observations}


def test_record_episode_with_act_policy_and_callable(tmp_path):
    env = uav_pursuit_env.parallel_env(render_mode="rgb_array", max_steps=4)
    policy = ZeroPolicy(env)
    path = record_episode(env, policy, tmp_path / "full.gif", seed=3)
    assert policy.calls == 4
    assert iio.imread(path, index=None).shape[0] == 5  # reset frame + one per step
    rng = np.random.default_rng(0)
    path = record_episode(env, lambda obs: random_actions(env, rng), tmp_path / "short.gif", max_steps=2)
    assert iio.imread(path, index=None).shape[0] == 3
    env.close()
    with pytest.raises(ValueError, match="rgb_array"):
        record_episode(uav_pursuit_env.parallel_env(max_steps=2), policy, tmp_path / "x.gif")
    with pytest.raises(TypeError, match="policy"):
        record_episode(env, object(), tmp_path / "x.gif")


def test_constructor_validates_arguments():
    sc = make_scenario("cooperative")
    with pytest.raises(TypeError, match="scenario"):
        SceneRenderer("cooperative")
    with pytest.raises(ValueError, match="width"):
        SceneRenderer(sc, width=0)
    with pytest.raises(ValueError, match="trail_length"):
        SceneRenderer(sc, trail_length=2.5)
    world = PursuitWorld(make_scenario("cooperative", n_chasers=4))
    with pytest.raises(ValueError, match="world.chasers"):
        SceneRenderer(sc, width=64, height=48).record(world)


def test_an_env_that_never_draws_never_imports_matplotlib():
    """A render mode records every step, but the figure (and matplotlib, about half a second to
    import) waits for the first render(); nor does the package import scipy.stats (about a second).
    In a fresh interpreter, since this one has both imported already."""
    script = (
        "import sys, uav_pursuit_env\n"
        "env = uav_pursuit_env.parallel_env('cooperative', obs_mode='truth', render_mode='rgb_array')\n"
        "obs, _ = env.reset(seed=0)\n"
        "env.step({a: env.action_space(a).sample() for a in env.agents})\n"
        "before = sorted(m for m in ('matplotlib', 'scipy.stats') if m in sys.modules)\n"
        "frame = env.render()\n"
        "print(before, frame.shape, 'matplotlib' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[] (480, 640, 3) True"


def test_rendering_without_matplotlib_says_which_extra_to_install(monkeypatch):
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "matplotlib" else real(name, *a))
    with pytest.raises(ImportError, match=r"uav-pursuit-env\[viz\]"):
        SceneRenderer(make_scenario("cooperative"))

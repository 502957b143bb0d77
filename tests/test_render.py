"""Rendering: frames, speed of a frame, real-time render_fps, pickling, human mode, the vector env's env 0."""

from __future__ import annotations

import pickle
import time

import matplotlib
import numpy as np
import pytest

from hydro_gym.envs import HydroSpeedEnv, HydroSpeedVectorEnv
from hydro_gym.envs.render import EpisodeRenderer

matplotlib.use("Agg", force=True)  # headless: human mode paints an Agg figure, shows and paces nothing


def _run(env, steps, action=0.5):
    for k in range(steps):
        env.step(np.array([action * np.sin(k / 15.0)], np.float32))


def test_frame_shape_dtype_and_content():
    env = HydroSpeedEnv(render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (480, 640, 3) and frame.dtype == np.uint8
    assert frame.flags.c_contiguous
    _run(env, 60)
    later = env.render()
    assert later.std() > 10.0  # not blank
    frame[:] = 0  # a returned frame is a copy, not a view of the canvas
    assert np.array_equal(env.render(), later)


def test_frames_change_as_the_episode_advances_and_restart_on_reset():
    env = HydroSpeedEnv(render_mode="rgb_array")
    env.reset(seed=1)
    first = env.render()
    frames = []
    for _ in range(4):
        _run(env, 25)
        frames.append(env.render())
    for a, b in zip([first, *frames], frames, strict=False):
        assert (a != b).any(axis=2).sum() > 50  # at least 50 pixels moved between frames 25 steps apart
    env.reset(seed=1)
    assert np.array_equal(env.render(), first)  # same episode start: same picture, the old trace gone


def test_frame_time_is_a_few_milliseconds():
    """Regression guard for the reused, blitted figure (a new figure per frame took 150-240 ms).

    The 20 ms target is measured by ``perf/bench_render.py``; here the bound is 60 ms per frame (median of 40)
    so a loaded CI machine does not fail it.
    """
    env = HydroSpeedEnv(render_mode="rgb_array")
    env.reset(seed=0)
    env.render()  # first frame builds the figure and its background
    times = []
    for _ in range(40):
        _run(env, 1)
        t0 = time.perf_counter()
        env.render()
        times.append(time.perf_counter() - t0)
    assert np.median(times) < 0.060


@pytest.mark.parametrize("dt, fps", [(0.005, 200.0), (0.01, 100.0), (0.002, 500.0)])
def test_render_fps_is_one_frame_per_control_period(dt, fps):
    single = HydroSpeedEnv(dt=dt, render_mode="rgb_array")
    vector = HydroSpeedVectorEnv(num_envs=2, dt=dt, render_mode="rgb_array")
    assert single.metadata["render_fps"] == pytest.approx(fps, rel=1e-12) == 1.0 / single.dt
    assert vector.metadata["render_fps"] == pytest.approx(fps, rel=1e-12)
    assert HydroSpeedEnv.metadata["render_fps"] == 200.0  # the class default (dt = 5 ms) is not mutated
    assert HydroSpeedVectorEnv.metadata["render_fps"] == 200.0


def test_record_video_plays_in_real_time(tmp_path):
    pytest.importorskip("moviepy")
    import gymnasium as gym
    from gymnasium.wrappers import RecordVideo

    env = RecordVideo(HydroSpeedEnv(dt=0.01, episode_seconds=0.2, render_mode="rgb_array"), str(tmp_path))
    assert env.frames_per_sec == 100.0
    env.reset(seed=0)
    done = False
    while not done:
        _, _, term, trunc, _ = env.step(np.zeros(1, np.float32))
        done = term or trunc
    env.close()
    assert list(tmp_path.glob("*.mp4")) and isinstance(env, gym.Wrapper)


def test_pickled_env_renders_and_continues_identically():
    env = HydroSpeedEnv(render_mode="rgb_array")
    env.reset(seed=2)
    _run(env, 40)
    env.render()  # the figure exists now and must not be pickled
    clone = pickle.loads(pickle.dumps(env))
    assert np.array_equal(clone.render(), env.render())
    _run(env, 30)
    _run(clone, 30)
    assert np.array_equal(clone.render(), env.render())


def test_axes_grow_for_a_fast_reference_and_reset_with_the_episode():
    env = HydroSpeedEnv(render_mode="rgb_array")
    env.reset(seed=0, options={"reference": 200.0})
    env.render()
    assert env._renderer._painter.limits[0] == 240.0  # 120 rad/s doubled to hold 200 rad/s
    env.reset(seed=0)
    env.render()
    assert env._renderer._painter.limits[0] == 120.0


def test_vector_env_renders_env_0_like_the_single_env():
    vec = HydroSpeedVectorEnv(num_envs=3, render_mode="rgb_array", episode_seconds=0.25)
    single = HydroSpeedEnv(render_mode="rgb_array", episode_seconds=0.25)
    vec.reset(seed=7)
    single.reset(seed=7)
    assert np.array_equal(vec.render(), single.render())
    rng = np.random.default_rng(0)
    for _ in range(50):  # the whole first episode
        a = rng.uniform(-1, 1, (3, 1)).astype(np.float32)
        vec.step(a)
        single.step(a[0])
    assert np.array_equal(vec.render(), single.render())
    vec.step(np.zeros((3, 1), np.float32))  # next-step autoreset: env 0's trace restarts
    assert len(vec._renderer.history.data["time"]) == 1
    vec.close()


def test_vector_env_renders_only_env_0_resets():
    vec = HydroSpeedVectorEnv(num_envs=3, render_mode="rgb_array")
    vec.reset(seed=0)
    vec.step(np.zeros((3, 1), np.float32))
    vec.reset(options={"reset_mask": np.array([False, True, True])})  # env 0 goes on
    assert len(vec._renderer.history.data["time"]) == 2


def test_human_mode_paints_the_same_picture_headless(monkeypatch):
    import hydro_gym.envs.render as render

    sleeps = []
    monkeypatch.setattr(render.time, "sleep", sleeps.append)
    human = HydroSpeedEnv(render_mode="human", dt=0.05, episode_seconds=0.5)
    rgb = HydroSpeedEnv(render_mode="rgb_array", dt=0.05, episode_seconds=0.5)
    for env in (human, rgb):
        env.reset(seed=3)
        for _ in range(10):
            env.step(np.full(1, 0.3, np.float32))
    assert sleeps == []  # no real-time pacing without a window
    assert human.render() is None
    canvas = human._renderer._painter.canvas
    assert np.array_equal(np.asarray(canvas.buffer_rgba())[..., :3], rgb.render())
    import matplotlib.pyplot as plt

    plt.close(human._renderer._painter.fig)  # the user closes the window: the next frame opens a new one
    human.step(np.full(1, 0.3, np.float32))
    human.render()
    assert plt.fignum_exists(human._renderer._painter.fig.number)
    human.close()
    assert human._renderer._painter is None


def test_human_mode_keeps_real_time_with_a_window(monkeypatch):
    """With an interactive backend each step waits until its plant time has passed since the reset."""
    import hydro_gym.envs.render as render

    sleeps = []
    monkeypatch.setattr(render.time, "sleep", sleeps.append)
    renderer = EpisodeRenderer("human", 0.5, 24.0)
    renderer._ensure_painter()
    renderer._interactive = True  # as under TkAgg/QtAgg; the Agg canvas still paints headless
    info = {"time": 0.0, "motor_speed": 0.0, "reference": 50.0, "swash_angle": 0.0, "pressure": 0.0, "voltage": 0.0}
    renderer.reset(info)
    renderer.step({**info, "time": 0.05}, False)
    assert len(sleeps) == 1 and 0.0 < sleeps[0] <= 0.05
    renderer.close()


def test_renderer_rejects_unknown_mode():
    with pytest.raises(ValueError, match="render_mode"):
        EpisodeRenderer("ansi", 2.0, 24.0)

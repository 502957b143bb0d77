"""Time of one ``rgb_array`` frame of HydroSpeed-v0, against one env step in the same run.

Run: ``nice -n 10 python perf/bench_render.py`` (``--episodes 1`` for a quick run).

* ``reused figure``: ``env.render()`` after every step of whole episodes (what ``RecordVideo``
  does), the first frame of the env (it builds the figure and its background) reported apart;
* ``fresh figure``: :func:`hydro_gym.envs.render.to_rgb_array`, a new figure per frame, the way
  every frame was drawn before the renderer reused its figure (the cost ``RecordVideo`` paid);
* ``env step``: ``env.step`` without rendering, same actions.

Target: at most 20 ms per reused-figure frame (issue 12). Prints the load average: other
processes on the machine slow every wall-clock number alike; the CPU time per frame
(``time.process_time``) is printed too, as the figure that does not depend on the load.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))  # run from a checkout

import matplotlib  # noqa: E402

from hydro_gym.envs import HydroSpeedEnv  # noqa: E402
from hydro_gym.envs.render import to_rgb_array  # noqa: E402


def actions(steps: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1.0, 1.0, (steps, 1)).astype(np.float32)


def step_time(episodes: int) -> float:
    env = HydroSpeedEnv()
    a = actions(env.max_episode_steps, 0)
    times = []
    for ep in range(episodes + 1):  # the first episode warms up
        env.reset(seed=ep)
        t0 = time.perf_counter()
        for x in a:
            env.step(x)
        if ep:
            times.append((time.perf_counter() - t0) / len(a))
    return float(np.mean(times))


def frame_times(episodes: int) -> tuple[float, np.ndarray, float]:
    env = HydroSpeedEnv(render_mode="rgb_array")
    a = actions(env.max_episode_steps, 0)
    env.reset(seed=0)
    t0 = time.perf_counter()
    env.render()
    first = time.perf_counter() - t0
    times = []
    cpu = 0.0
    for ep in range(episodes):
        env.reset(seed=ep)
        for x in a:
            env.step(x)
            c0, t0 = time.process_time(), time.perf_counter()
            env.render()
            times.append(time.perf_counter() - t0)
            cpu += time.process_time() - c0
    return first, np.asarray(times), cpu / max(1, len(times))


def fresh_figure_times(frames: int) -> np.ndarray:
    env = HydroSpeedEnv(render_mode="rgb_array")
    a = actions(env.max_episode_steps, 0)
    env.reset(seed=0)
    every = max(1, env.max_episode_steps // frames)
    times = []
    for k, x in enumerate(a):
        env.step(x)
        if k % every == 0:
            t0 = time.perf_counter()
            to_rgb_array(env._history, env.config.episode_seconds, env.config.max_voltage)
            times.append(time.perf_counter() - t0)
    return np.asarray(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=3, help="episodes of 400 frames for the reused figure")
    parser.add_argument("--fresh-frames", type=int, default=20, help="frames drawn on a fresh figure each")
    args = parser.parse_args()

    print(f"python {platform.python_version()}, matplotlib {matplotlib.__version__} ({matplotlib.get_backend()})")
    load = " ".join(f"{x:.2f}" for x in os.getloadavg())
    print(f"load average {load}, {os.cpu_count()} cpus")
    step = step_time(max(1, args.episodes))
    first, reused, cpu = frame_times(args.episodes)
    fresh = fresh_figure_times(args.fresh_frames)
    ms = 1e3
    print(f"env step (no rendering):  {step * 1e6:8.1f} us")
    print(f"first frame (builds the figure): {first * ms:6.1f} ms")
    print(
        f"reused figure, {reused.size} frames: mean {reused.mean() * ms:.2f} ms, "
        f"median {np.median(reused) * ms:.2f} ms, "
        f"p95 {np.percentile(reused, 95) * ms:.2f} ms, max {reused.max() * ms:.1f} ms; "
        f"mean = {reused.mean() / step:.0f} env steps; CPU time {cpu * ms:.2f} ms/frame (independent of the load)"
    )
    print(
        f"fresh figure, {fresh.size} frames: mean {fresh.mean() * ms:.1f} ms, median {np.median(fresh) * ms:.1f} ms "
        f"= {fresh.mean() / step:.0f} env steps; reused/fresh = 1/{fresh.mean() / reused.mean():.0f}"
    )
    verdict = "meets" if reused.mean() <= 0.020 else "MISSES"
    print(f"target <= 20 ms per frame: {verdict} ({reused.mean() * ms:.2f} ms mean)")
    print(
        f"a 2 s episode recorded at render_fps = {HydroSpeedEnv().metadata['render_fps']:.0f}: 400 frames, "
        f"{400 * reused.mean():.1f} s to render, plays 2.0 s"
    )


if __name__ == "__main__":
    main()

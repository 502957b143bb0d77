"""Throughput of HydroSpeed-v0 beside Pendulum-v1, in one process.

Run: ``nice -n 10 python perf/bench_env.py`` (add ``--quick`` for a short run).

* single env: ``gymnasium.make`` (with its default wrappers) for both Pendulum-v1 and
  HydroSpeed-v0, random actions drawn before the timed loop (so both timings are the env
  alone), resets included; target ratio HydroSpeed / Pendulum >= 0.5;
* vector env: ``gymnasium.make_vec("HydroSpeed-v0", num_envs=4096)`` (the native
  HydroSpeedVectorEnv), random actions, autoresets included; target >= 1e6 env-steps/s.

The kernel alone (``hydro_gym.dynamics.integrate_inplace`` on the same batch) is timed too, so
one can see how much of a vector step is the physics. Each figure is the best of ``--repeats``.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time

import gymnasium as gym
import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))  # run from a checkout

import hydro_gym  # noqa: E402
from hydro_gym.dynamics import integrate_inplace  # noqa: E402


def single_env_rate(env_id: str, steps: int, seed: int = 0) -> float:
    env = gym.make(env_id)
    env.action_space.seed(seed)
    actions = [env.action_space.sample() for _ in range(steps)]
    env.reset(seed=seed)
    for a in actions[:100]:  # warm-up (JIT caches, first-call paths)
        env.step(a)
    env.reset(seed=seed)
    t0 = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
    rate = steps / (time.perf_counter() - t0)
    env.close()
    return rate


def vector_env_rate(num_envs: int, steps: int, seed: int = 0) -> tuple[float, float, float, float]:
    """Mean env-steps/s of the vector env and of the kernel alone, and each one's fastest single step."""
    envs = gym.make_vec("HydroSpeed-v0", num_envs=num_envs)
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1.0, 1.0, (steps, num_envs, 1)).astype(np.float32)
    envs.reset(seed=seed)
    for a in actions[:5]:  # warm-up: the threaded kernel compiles on first use
        envs.step(a)
    times = np.empty(steps)
    t0 = time.perf_counter()
    for k, a in enumerate(actions):
        t1 = time.perf_counter()
        envs.step(a)
        times[k] = time.perf_counter() - t1
    env_rate = steps * num_envs / (time.perf_counter() - t0)
    env_peak = num_envs / times.min()
    task = envs.unwrapped._task
    x, u, p = task.x.copy(), task.u.copy(), task.p.copy()
    t0 = time.perf_counter()
    for k in range(steps):
        t1 = time.perf_counter()
        integrate_inplace(x, u, p, task.dt, task.substeps)
        times[k] = time.perf_counter() - t1
    kernel_rate = steps * num_envs / (time.perf_counter() - t0)
    envs.close()
    return env_rate, kernel_rate, env_peak, num_envs / times.min()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20_000, help="single-env steps per repeat")
    ap.add_argument("--vector-steps", type=int, default=200, help="vector steps per repeat")
    ap.add_argument("--num-envs", type=int, default=4096)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="a short run (smoke test)")
    args = ap.parse_args()
    if args.quick:
        args.steps, args.vector_steps, args.repeats = 2000, 20, 1
    print(
        f"hydro_gym {hydro_gym.__version__}, gymnasium {gym.__version__}, numpy {np.__version__}, "
        f"python {platform.python_version()}, {os.cpu_count()} CPUs, load avg {os.getloadavg()[0]:.2f}"
    )
    pend = max(single_env_rate("Pendulum-v1", args.steps) for _ in range(args.repeats))
    hydro = max(single_env_rate("HydroSpeed-v0", args.steps) for _ in range(args.repeats))
    ratio = hydro / pend
    print(f"Pendulum-v1    gymnasium.make : {pend:12,.0f} steps/s")
    print(f"HydroSpeed-v0  gymnasium.make : {hydro:12,.0f} steps/s  (dt = 5 ms, 4 RK4 sub-steps)")
    print(f"ratio HydroSpeed / Pendulum   : {ratio:12.2f}   (target >= 0.5: {'met' if ratio >= 0.5 else 'MISSED'})")
    best = np.zeros(4)
    for _ in range(args.repeats):
        best = np.maximum(best, vector_env_rate(args.num_envs, args.vector_steps))
    best_env, best_kernel, peak_env, peak_kernel = best
    print(
        f"HydroSpeedVectorEnv x{args.num_envs}  : {best_env:12,.0f} env-steps/s"
        f"   (target >= 1,000,000: {'met' if best_env >= 1e6 else 'MISSED'})"
    )
    print(f"  dynamics kernel alone       : {best_kernel:12,.0f} env-steps/s")
    print(f"  fastest single vector step  : {peak_env:12,.0f} env-steps/s (kernel alone: {peak_kernel:,.0f})")
    print("  (means over all steps above; the fastest step is what an idle machine approaches)")


if __name__ == "__main__":
    main()

"""The vector env's kernel threads: serial against threaded, on an idle machine and beside a busy process.

Run: ``python perf/bench_threads.py`` (``--quick`` for a short run). For each condition it times
``HydroSpeedVectorEnv`` steps at ``--envs`` plants (random actions, autoresets included) with the kernel
serial (the default, ``hydro_gym.dynamics.set_threads(1)``) and on every core (``set_threads(cpu_count)``),
and prints env-steps/s and the ratio threaded / serial measured in the same process. "Loaded" starts one
busy-looping process per ``--load`` beside the benchmark, as another job on a shared machine would be.
The default (serial) is chosen so that the ratio "never slower than serial" holds under load.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))  # run from a checkout

from hydro_gym import dynamics  # noqa: E402
from hydro_gym.envs import HydroSpeedVectorEnv  # noqa: E402


def _busy(stop: float) -> None:
    x = 0
    while time.time() < stop:
        x += 1


def rate(n: int, steps: int, threads: int, repeats: int) -> float:
    dynamics.set_threads(threads)
    env = HydroSpeedVectorEnv(num_envs=n)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (steps, n, 1)).astype(np.float32)
    for a in actions[:20]:  # warm-up: compile and first-call paths
        env.step(a)
    best = 0.0
    for _ in range(repeats):
        t0 = time.perf_counter()
        for a in actions:
            env.step(a)
        best = max(best, steps * n / (time.perf_counter() - t0))
    env.close()
    dynamics.set_threads(1)
    return best


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--envs", type=int, default=4096)
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--load", type=int, default=1, help="busy processes in the loaded condition")
    p.add_argument("--quick", action="store_true")
    a = p.parse_args()
    steps, repeats = (50, 2) if a.quick else (a.steps, a.repeats)
    cores = os.cpu_count() or 1
    print(f"{a.envs} envs, {cores} cores; env-steps/s (best of {repeats}), threaded = {cores} threads")
    print(f"{'condition':<22}{'serial':>14}{'threaded':>14}{'threaded / serial':>20}")
    for label, load in (("idle", 0), (f"{a.load} busy process(es)", a.load)):
        procs = [mp.Process(target=_busy, args=(time.time() + 3600,)) for _ in range(load)]
        for pr in procs:
            pr.start()
        try:
            serial = rate(a.envs, steps, 1, repeats)
            threaded = rate(a.envs, steps, cores, repeats)
        finally:
            for pr in procs:
                pr.terminate()
                pr.join()
        print(f"{label:<22}{serial:>14.3e}{threaded:>14.3e}{threaded / serial:>20.2f}")


if __name__ == "__main__":
    main()

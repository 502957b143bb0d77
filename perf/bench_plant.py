"""Plant throughput and integrator accuracy (a benchmark, not a test).

Run from the checkout (under nice on a shared machine)::

    nice -n 10 python perf/bench_plant.py            # full run, ~1 min
    nice -n 10 python perf/bench_plant.py --quick    # shorter timings

Prints:
  * plant RK4 sub-steps per second: one plant through the public ``integrate`` (one env step of
    5 ms = 4 sub-steps per call, i.e. Python overhead included), one plant in one long kernel call,
    and batches of 1, 64 and 4096 plants through ``integrate_inplace`` (the env fast path);
  * the relative max error per state of several sub-steps against a 0.15625 ms reference on two
    standard transients: the 10 V start-up from rest (paper Fig 7) and a 5 N m load step on the stop.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import numba
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hydro_gym import dynamics  # noqa: E402
from hydro_gym.dynamics import DEFAULT_SUBSTEP, STATE_NAMES, integrate, integrate_inplace, substeps_for  # noqa: E402
from hydro_gym.envs.config import TaskConfig  # noqa: E402
from hydro_gym.equilibrium import on_stop  # noqa: E402
from hydro_gym.params import PlantParams  # noqa: E402
from hydro_gym.simulate import simulate  # noqa: E402

ENV_DT = TaskConfig().dt  # the env's control period [s]
SUBSTEPS = substeps_for(ENV_DT)


def _rate(fn, min_time: float) -> float:
    """Calls per second of ``fn`` (after one warm-up call), timed for at least ``min_time`` s."""
    fn()
    n, t0 = 0, time.perf_counter()
    while True:
        fn()
        n += 1
        dt = time.perf_counter() - t0
        if dt >= min_time:
            return n / dt


def throughput(min_time: float) -> None:
    p = PlantParams()
    prow = dynamics.as_param_array(p)
    print(
        f"\n## Throughput (RK4 sub-step {DEFAULT_SUBSTEP * 1e3:g} "
        f"ms, env step {ENV_DT * 1e3:g} ms = {SUBSTEPS} sub-steps)"
    )
    print(f"{'case':58s} {'sub-steps/s':>14s} {'env-steps/s':>14s}")

    x = np.zeros(5)
    u = np.array([10.0, 0.0])
    state = {"x": x}

    def scalar_call() -> None:
        state["x"] = integrate(state["x"], u, p, dt=ENV_DT)

    r = _rate(scalar_call, min_time)
    print(f"{'1 plant, integrate() per env step (public API)':58s} {r * SUBSTEPS:14.3e} {r:14.3e}")

    long_steps = 80_000  # 100 s of plant time in one kernel call

    def scalar_long() -> None:
        integrate(np.zeros(5), u, p, dt=long_steps * DEFAULT_SUBSTEP, substeps=long_steps)

    r = _rate(scalar_long, min_time)
    print(f"{'1 plant, one integrate() call of 80000 sub-steps':58s} {r * long_steps:14.3e} {'':>14s}")

    for b in (1, 64, 4096):
        xb = np.zeros((b, 5))
        ub = np.ascontiguousarray(np.tile(u, (b, 1)))

        def batched(xb: np.ndarray = xb, ub: np.ndarray = ub) -> None:
            integrate_inplace(xb, ub, prow, ENV_DT, SUBSTEPS)

        r = _rate(batched, min_time)
        kernel = "parallel" if b >= dynamics._PARALLEL_MIN_BATCH and dynamics.threads() > 1 else "serial"
        label = f"{b} plants, integrate_inplace ({kernel} kernel)"
        print(f"{label:58s} {r * b * SUBSTEPS:14.3e} {r * b:14.3e}")

    # The shipped parallel dispatcher shares numba's on-disk cache entry with the serial one
    # (same Python function, numba issue #6845): report which code it actually runs, and time a
    # fresh, uncached parallel compile for comparison.
    b = 4096
    xb = np.zeros((b, 5))
    ub = np.ascontiguousarray(np.tile(u, (b, 1)))
    fresh = numba.njit(nogil=True, parallel=True)(dynamics._integrate_kernel)
    fresh(xb, ub, prow, DEFAULT_SUBSTEP, SUBSTEPS)
    for label, kern in (
        ("4096 plants, serial kernel", dynamics._integrate_serial),
        ("4096 plants, shipped parallel kernel", dynamics._integrate_parallel),
        ("4096 plants, freshly compiled parallel kernel (no cache)", fresh),
    ):
        for threads in (1, numba.config.NUMBA_NUM_THREADS):
            numba.set_num_threads(threads)

            def run(kern=kern) -> None:
                kern(xb, ub, prow, DEFAULT_SUBSTEP, SUBSTEPS)

            r = _rate(run, min_time)
            lab = f"{label}, {threads} thr"
            print(f"{lab:58s} {r * b * SUBSTEPS:14.3e} {r * b:14.3e}")
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    hits = sum(dynamics._integrate_parallel.stats.cache_hits.values())
    print(f"(shipped parallel kernel loaded from numba's cache: {bool(hits)}; if True it may be the serial code)")


def _errors(traj: np.ndarray, ref: np.ndarray) -> np.ndarray:
    scale = np.max(np.abs(ref), axis=0)
    return np.max(np.abs(traj - ref), axis=0) / np.where(scale > 0, scale, 1.0)


def accuracy() -> None:
    p = PlantParams()
    h_ref = DEFAULT_SUBSTEP / 8  # 0.15625 ms
    hs = (2.5e-3, 1.25e-3, 0.625e-3, 0.3125e-3)
    print("\n## Accuracy: relative max error per state vs a 0.15625 ms reference (max |x - x_ref| / max |x_ref|)")

    def startup(h: float, p: PlantParams = p) -> np.ndarray:
        r = simulate(10.0, 0.0, 1.0, p, dt=ENV_DT, substep=h)
        return np.column_stack([r[n] for n in STATE_NAMES])

    def load_step(h: float, p: PlantParams = p) -> np.ndarray:
        r = simulate(10.0, 5.0, 0.5, p, dt=ENV_DT, substep=h, x0=on_stop(p, 10.0))
        return np.column_stack([r[n] for n in STATE_NAMES])

    def reversal(h: float, p: PlantParams = p) -> np.ndarray:
        r = simulate(lambda t: 24.0 if t < 0.5 else -24.0, 0.0, 1.0, p, dt=ENV_DT, substep=h)
        return np.column_stack([r[n] for n in STATE_NAMES])

    cases = [
        ("10 V start-up from rest, 1 s (Fig 7; stick, breakaway and stop-impact events)", startup, p),
        ("10 V start-up from rest, 1 s, beta = 5 GPa, w_rp = 250 rad/s", startup, None),
        ("+24 V then -24 V at 0.5 s, 1 s (full reversal)", reversal, p),
        ("5 N m load step on the stop, 0.5 s (smooth: motor slipping, swashplate held)", load_step, p),
    ]
    header = " ".join(f"{n:>12s}" for n in STATE_NAMES)
    for title, fn, params in cases:
        if params is None:
            from dataclasses import replace

            params = replace(p, bulk_modulus_pa=5e9, pump_speed_rad_s=250.0)
        ref = fn(h_ref, params)
        print(f"\n{title}")
        print(f"{'sub-step':>10s} {header}")
        for h in hs:
            e = _errors(fn(h, params), ref)
            mark = "  <- default" if h == DEFAULT_SUBSTEP else ""
            print(f"{h * 1e3:8.4f}ms " + " ".join(f"{v:12.2e}" for v in e) + mark)
        e = _errors(ref, fn(h_ref / 4, params))
        print(f"{'ref vs /4':>10s} " + " ".join(f"{v:12.2e}" for v in e) + "  (the 0.15625 ms reference vs 0.039 ms)")
        if fn is startup:
            late = _errors(fn(DEFAULT_SUBSTEP, params)[100:], ref[100:])  # t >= 0.5 s
            print(f"{'t>=0.5s':>10s} " + " ".join(f"{v:12.2e}" for v in late) + "  (default, after the impact)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="shorter timing windows")
    args = ap.parse_args()
    print("# hydro_gym plant benchmark")
    print(
        f"python {platform.python_version()}, numpy {np.__version__}, numba {numba.__version__}, "
        f"{os.cpu_count()} CPUs, numba threads {numba.config.NUMBA_NUM_THREADS}, "
        f"load average {os.getloadavg()[0]:.2f} (shared machine: timings are indicative)"
    )
    throughput(0.3 if args.quick else 1.5)
    accuracy()


if __name__ == "__main__":
    main()

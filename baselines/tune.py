"""Automatic tuning of the cascade PID (:class:`baselines.pid.CascadePID`) on the batched plant.

Run ``python -m baselines.tune`` (options: ``--help``) to reproduce ``baselines/tuned_gains.json``
(nominal plant);
``python -m baselines.tune --plants box --popsize 8 --maxiter 30 --speed-deadband 1.25 --out
baselines/tuned_gains_robust.json`` for the gains tuned over the env's randomisation box with load pulses and a
1.25 rad/s dead band on the speed error (``tuned_pid_robust``), and the same without the dead band and with
``--friction-compensation 1.0 --out baselines/tuned_gains_fc.json`` for ``tuned_pid_fc``.

Why the robust cascade has a dead band: without friction compensation, the box-tuned cascade's integrators walk
the swashplate through stick-slip around its stick band. The gains tuned without it (until 0.9.0, commit
``8da6325``) hunted on 45 % of 100 design plants' ideal steps (peak-to-peak about 5 % of the set value, the
report's limit-cycle flag) and on 57 % with the ``delayed`` suite's untold two steps. Tuned with the dead band,
0 % and 1 %, the overshoot 16 -> 4.7 %, the load pulses recovered 0.65 -> 0.92, at the same step ITAE (1.63 ->
1.65); ``docs/HISTORY.md``, "The robust PID's hunting".
``baselines/tuned_gains_corners.json`` (``--plants robust``: the nominal plant and the box's four
corners) is the earlier robust tuning, kept for comparison: under a 5 N m pulse it falls into a
sustained 0-140 rad/s limit cycle on some interior plants of the box, which the corners do not show.

What is tuned
    Eight values, searched in log10 space within :data:`BOUNDS`: the six gains ``speed_kp,
    speed_ki, speed_kd, angle_kp, angle_ki, angle_kd``, the speed-derivative filter ``speed_tf``
    and the set-value prefilter ``reference_tf`` of :class:`~baselines.pid.CascadePID`; the
    angle-derivative filter stays at ``angle_tf = 5 ms`` and both feedforwards are on.

The loop it is tuned in
    The env's loop, without the env's Python overhead: control period ``dt = 5 ms``, voltage
    clipped to +-24 V, drive current limit 3 A, RK4 at 1.25 ms, through
    :func:`hydro_gym.simulate.simulate` on a batch of ``candidates x plants x scenarios``
    (``tests/test_pid.py`` checks that this loop and the env agree).

Scenarios (:data:`SCENARIOS`)
    Each is 3 s: from rest, the set value steps to ``r1`` at 0 s and to ``r2`` at 1.5 s, with a
    load torque ``T_L`` from 1.5 s: ten set-value steps, up and down, in both directions of
    rotation and one reversal, (80 -> 20), (30 -> 70), (-80 -> -20), (-30 -> -70), (60 -> -60)
    rad/s without load; and two load steps of +3 N m at +-50 rad/s (one opposing, one
    overrunning the motor), so that disturbance rejection counts too.

Plants
    ``--plants nominal`` (default): the paper's plant. ``--plants robust``: the nominal plant and
    the four corners of the env's randomisation box (pump speed 150 / 250 rad/s x bulk modulus
    1 / 5 GPa), so the gains also hold on the plants the RL agents train on. ``--plants box``: the
    nominal plant and a 4 x 4 grid over the box, with the scenarios plus four 5 N m load pulses
    (:data:`LOAD_PULSES`) and a limit-cycle term (:data:`W_LC`): the corner-tuned gains
    limit-cycle under a load pulse on interior plants, which the corners alone do not show.

Cost (:func:`cascade_cost`), minimised, in s^2
    ``J = mean over plants, scenarios and both steps of [ITAE / |A| + W_OS * overshoot]``, where
    for each step of size ``A`` at ``t_s`` over its 1.5 s window ``ITAE = int (t - t_s)|r - w_m| dt``
    (:func:`hydro_gym.metrics.itae`), ``overshoot`` is in % of ``|A|``
    (:func:`hydro_gym.metrics.step_response_metrics`), for a load step ``A`` is the set value
    and the overshoot is not counted, and ``W_OS = 2e-4 s^2`` per %: 10 %
    overshoot costs as much as the ITAE of a first-order lag of time constant 45 ms. A
    non-finite run costs ``1e3``.

Optimiser and budget
    :func:`scipy.optimize.differential_evolution`, ``vectorized=True`` (each generation is one
    batched simulation), Latin-hypercube initialisation, ``popsize`` 15 (120 candidates a
    generation for 8 values), ``maxiter`` 40 generations, no polishing, ``seed`` 0: a fixed
    budget of 41 x 120 = 4920 candidates, each run on 7 scenarios (x 5 plants for ``robust``).
    The wall time is printed and written to the JSON (38 s nominal on two idle cores; 162 s
    nominal and 237 s robust when the cores were shared with other jobs).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import scipy
import scipy.optimize

from baselines.pid import CascadeGains, CascadePID, tuned_options
from hydro_gym import metrics
from hydro_gym.dynamics import coefficients
from hydro_gym.envs.config import TaskConfig
from hydro_gym.params import PlantParams
from hydro_gym.simulate import simulate

__all__ = [
    "SCENARIOS",
    "LOAD_PULSES",
    "BOUNDS",
    "W_OS",
    "cascade_cost",
    "tune",
    "load_tuned_gains",
    "load_tuned_controller",
    "tuned_pid_robust",
    "tuned_pid_fc",
    "GAINS_PATH",
    "main",
]

GAINS_PATH = Path(__file__).with_name("tuned_gains.json")
#: (r1 [rad/s], r2 [rad/s], T_L [N m]): set value r1 from 0 s, r2 and the load T_L from SEGMENT s.
SCENARIOS: tuple[tuple[float, float, float], ...] = (
    (80.0, 20.0, 0.0),
    (30.0, 70.0, 0.0),
    (-80.0, -20.0, 0.0),
    (-30.0, -70.0, 0.0),
    (60.0, -60.0, 0.0),
    (50.0, 50.0, 3.0),
    (-50.0, -50.0, 3.0),
)
#: Load pulses of the box tuning: (r [rad/s], r, T_L [N m] opposing the motion, pulse length [s]).
#: A pulse of the paper's 5 N m for 0.5 s at four speeds: the PID must ride it out and come back.
LOAD_PULSES: tuple[tuple[float, float, float, float], ...] = (
    (50.0, 50.0, 5.0, 0.5),
    (-50.0, -50.0, -5.0, 0.5),
    (30.0, 30.0, 5.0, 0.5),
    (-70.0, -70.0, -5.0, 0.5),
)
SEGMENT = 1.5  # s, length of each step's window
W_LC = 1.0  # s^2 per unit of the speed's peak-to-peak / |r| over a window's last 0.5 s (limit cycles)
LC_WINDOW = 0.5  # s
W_OS = 2e-4  # s^2 per % of overshoot
FAIL_COST = 1e3
TUNED = ("speed_kp", "speed_ki", "speed_kd", "angle_kp", "angle_ki", "angle_kd", "speed_tf", "reference_tf")
#: log10 bounds of the tuned gains (units on CascadeGains).
BOUNDS: dict[str, tuple[float, float]] = {
    "speed_kp": (-5.0, -1.0),
    "speed_ki": (-4.0, 0.0),
    "speed_kd": (-7.0, -3.0),
    "angle_kp": (0.0, 3.0),
    "angle_ki": (-1.0, 4.0),
    "angle_kd": (-3.0, 1.0),
    "speed_tf": (-3.0, -1.3),
    "reference_tf": (-3.0, -1.0),
}
FIXED = {"angle_tf": 0.005}
#: the task the shipped gains are tuned for (the env's defaults): its period, its voltage and current limits and
#: its box; the tuner's design point, not a default of any controller (those take their task)
_ENV = TaskConfig()
DT = _ENV.dt
MAX_VOLTAGE = _ENV.max_voltage
MAX_CURRENT = _ENV.max_current


def plant_rows(which: str = "robust", base: PlantParams | None = None) -> tuple[list[str], npt.NDArray[np.float64]]:
    """Names and coefficient rows of the tuning plants (current limit ``MAX_CURRENT``)."""
    nominal = replace(base or PlantParams(), max_current_a=MAX_CURRENT)
    plants = {"nominal": nominal}
    if which == "robust":
        for w in _ENV.pump_speed_range:  # the four corners of the env's randomisation box
            for beta in _ENV.bulk_modulus_range:
                plants[f"pump{w:g}_beta{beta / 1e9:g}GPa"] = replace(nominal, pump_speed_rad_s=w, bulk_modulus_pa=beta)
    elif which == "box":
        # a 4 x 4 grid spanning the box (its corners included): the interior is where the
        # corner-tuned gains limit-cycle under a load pulse
        for w in np.linspace(*_ENV.pump_speed_range, 4):
            for beta in np.linspace(*_ENV.bulk_modulus_range, 4):
                name = f"pump{w:.4g}_beta{beta / 1e9:.3g}GPa"
                plants[name] = replace(nominal, pump_speed_rad_s=float(w), bulk_modulus_pa=float(beta))
    elif which != "nominal":
        raise ValueError(f"plants must be 'nominal', 'robust' or 'box', got {which!r}")
    return list(plants), np.stack([coefficients(p) for p in plants.values()])


def _gains_from_log(x: npt.NDArray[np.float64]) -> CascadeGains:
    """CascadeGains with arrays, from log10 gains of shape (6, S)."""
    vals = {name: 10.0 ** x[j] for j, name in enumerate(TUNED)}
    return CascadeGains(**vals, **{k: np.full(x.shape[1], v) for k, v in FIXED.items()})


def cascade_cost(
    gains: CascadeGains,
    n_candidates: int,
    plants: npt.NDArray[np.float64],
    scenarios: tuple[tuple[float, ...], ...] = SCENARIOS,
    *,
    return_parts: bool = False,
    limit_cycle_weight: float = 0.0,
    friction_compensation: float = 0.0,
    speed_deadband: float = 0.0,
) -> Any:
    """The tuning cost of ``n_candidates`` gain sets (arrays of length ``n_candidates`` in ``gains``).

    Every candidate runs every scenario on every plant in one batch, ordered
    ``(candidate, plant, scenario)``. A scenario ``(r1, r2, T_L)`` holds the load from ``SEGMENT``
    to the end; ``(r1, r2, T_L, width)`` applies it as a pulse of ``width`` seconds. With
    ``limit_cycle_weight`` each window also costs that weight times the speed's peak-to-peak over
    its last ``LC_WINDOW`` seconds relative to its set value (a sustained oscillation).
    Returns the cost per candidate, shape ``(n_candidates,)``;
    with ``return_parts`` also ``(itae_over_a, overshoot)`` of shape ``(n_candidates, plants, scenarios, 2)``.
    """
    n_p, n_s = plants.shape[0], len(scenarios)
    per = n_p * n_s
    batch = n_candidates * per
    tiled = CascadeGains(**{k: np.repeat(np.asarray(v, float), per) for k, v in gains.to_arrays().items()})
    controller = CascadePID(
        tiled,
        dt=DT,
        max_voltage=MAX_VOLTAGE,
        friction_compensation=friction_compensation,
        speed_deadband=speed_deadband,
    )
    rows = np.tile(np.repeat(plants, n_s, axis=0), (n_candidates, 1))
    r = np.array([(*sc[:3], sc[3] if len(sc) > 3 else np.inf) for sc in scenarios], dtype=np.float64)
    r1 = np.tile(r[:, 0], n_candidates * n_p)
    r2 = np.tile(r[:, 1], n_candidates * n_p)
    load2 = np.tile(r[:, 2], n_candidates * n_p)
    load_off = SEGMENT + np.tile(r[:, 3], n_candidates * n_p)
    no_load = np.zeros(batch)

    def reference(t: float) -> npt.NDArray[np.float64]:
        return r1 if t < SEGMENT - 1e-9 else r2

    def load(t: float) -> npt.NDArray[np.float64]:
        return no_load if t < SEGMENT - 1e-9 else np.where(t < load_off - 1e-9, load2, 0.0)

    run = simulate(controller, load, 2 * SEGMENT, rows, reference=reference, max_voltage=MAX_VOLTAGE, batch=batch)
    t = run["time"]
    w = run["motor_speed"]
    itae = np.empty((batch, 2))
    over = np.empty((batch, 2))
    lc = np.zeros((batch, 2))
    for seg, (t0, start, target) in enumerate(((0.0, np.zeros(batch), r1), (SEGMENT, r1, r2))):
        mask = (t >= t0 - 1e-9) & (t <= t0 + SEGMENT + 1e-9)
        tw = t[mask] - t0
        ww = w[mask]
        amp = target - start
        # A load step at a constant set value is scored against the set value itself, without overshoot.
        regulation = amp == 0.0
        amp = np.where(regulation, target, amp)
        itae[:, seg] = metrics.itae(tw, target[None, :] - ww, 0.0) / np.abs(amp)
        over[:, seg] = np.where(regulation, 0.0, metrics.overshoot_pct(ww, target - amp, target))
        if limit_cycle_weight:
            late = tw >= SEGMENT - LC_WINDOW - 1e-9
            p2p = np.max(ww[late], axis=0) - np.min(ww[late], axis=0)
            lc[:, seg] = limit_cycle_weight * p2p / np.maximum(np.abs(target), 1.0)
    parts = itae + W_OS * over + lc
    bad = ~np.all(np.isfinite(w), axis=0)
    parts[bad] = FAIL_COST
    cost = parts.reshape(n_candidates, per * 2).mean(axis=1)
    cost = np.where(np.isfinite(cost), cost, FAIL_COST)
    if return_parts:
        return cost, itae.reshape(n_candidates, n_p, n_s, 2), over.reshape(n_candidates, n_p, n_s, 2)
    return cost


def tune(
    *,
    plants: str = "nominal",
    popsize: int = 15,
    maxiter: int = 40,
    seed: int = 0,
    verbose: bool = True,
    friction_compensation: float = 0.0,
    speed_deadband: float = 0.0,
) -> dict[str, Any]:
    """Run differential evolution and return the result record (gains, cost, budget, wall time)."""
    names, rows = plant_rows(plants)
    box = plants == "box"
    scenarios = SCENARIOS + LOAD_PULSES if box else SCENARIOS
    lc_weight = W_LC if box else 0.0
    bounds = [BOUNDS[k] for k in TUNED]
    history: list[float] = []
    n_evals = 0

    def objective(x: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        nonlocal n_evals
        x2 = np.atleast_2d(x.T).T if x.ndim == 1 else x
        n_evals += x2.shape[1]
        return cascade_cost(
            _gains_from_log(x2),
            x2.shape[1],
            rows,
            scenarios,
            limit_cycle_weight=lc_weight,
            friction_compensation=friction_compensation,
            speed_deadband=speed_deadband,
        )

    def callback(intermediate_result: scipy.optimize.OptimizeResult) -> None:
        history.append(float(intermediate_result.fun))
        if verbose:
            print(
                f"  generation {len(history):3d}: best cost {intermediate_result.fun:.6g} s^2  ({n_evals} candidates)"
            )

    t0 = time.perf_counter()
    result = scipy.optimize.differential_evolution(
        objective,
        bounds,
        popsize=popsize,
        maxiter=maxiter,
        seed=seed,
        init="latinhypercube",
        polish=False,
        vectorized=True,
        updating="deferred",
        tol=0.0,
        callback=callback,
    )
    wall = time.perf_counter() - t0
    best = {k: float(10.0 ** result.x[j]) for j, k in enumerate(TUNED)}
    best.update(FIXED)
    return {
        "gains": best,
        "cost_s2": float(result.fun),
        "cost_definition": "mean over plants, scenarios and steps of ITAE/|A| + W_OS * overshoot[%]"
        + (" + W_LC * peak-to-peak/|r| over each window's last 0.5 s" if box else ""),
        "w_os_s2_per_percent": W_OS,
        "w_lc_s2": lc_weight,
        "scenarios_r1_r2_rad_s_load_nm": [list(s) for s in scenarios],
        "segment_s": SEGMENT,
        "friction_compensation": friction_compensation,
        "speed_deadband_rad_s": speed_deadband,
        "plants": names,
        "dt_s": DT,
        "max_voltage_v": MAX_VOLTAGE,
        "max_current_a": MAX_CURRENT,
        "optimizer": "scipy.optimize.differential_evolution(vectorized, latin-hypercube init, no polish)",
        "popsize": popsize,
        "maxiter": maxiter,
        "seed": seed,
        "candidates_evaluated": int(n_evals),
        "generation_best_cost": history,
        "wall_time_s": round(wall, 2),
        "scipy_version": scipy.__version__,
        "numpy_version": np.__version__,
    }


def write_json_atomic(record: dict[str, Any], path: Path) -> None:
    """Write ``record`` to ``path`` via a temporary file and :func:`os.replace`."""
    path = Path(path)
    tmp = path.with_suffix(path.suffix + f".tmp{os.getpid()}")
    tmp.write_text(json.dumps(record, indent=2) + "\n")
    os.replace(tmp, path)


def load_tuned_gains(path: Path | str = GAINS_PATH) -> CascadeGains:
    """The gains saved by :func:`main`."""
    return CascadeGains.from_dict(json.loads(Path(path).read_text())["gains"])


def load_tuned_controller(path: Path | str, *, dt: float, max_voltage: float, **kwargs: Any) -> CascadePID:
    """A :class:`CascadePID` with the gains *and* the options (friction compensation, speed dead band) they were
    tuned with, at period ``dt`` [s] and voltage scale ``max_voltage`` [V]."""
    record = json.loads(Path(path).read_text())
    gains = CascadeGains.from_dict(record["gains"])
    return CascadePID(gains, dt=dt, max_voltage=max_voltage, **{**tuned_options(record), **kwargs})


def _tuned_for_env(name: str, cfg: TaskConfig) -> CascadePID:
    record = json.loads(GAINS_PATH.with_name(name).read_text())
    return CascadePID.for_env(cfg, CascadeGains.from_dict(record["gains"]), **tuned_options(record))


def tuned_pid_robust(cfg: TaskConfig, seed: int = 0) -> CascadePID:
    """The report's ``tuned_pid_robust`` row: the box-tuned gains (no friction compensation, a speed dead band)
    for ``cfg``."""
    return _tuned_for_env("tuned_gains_robust.json", cfg)


def tuned_pid_fc(cfg: TaskConfig, seed: int = 0) -> CascadePID:
    """The report's ``tuned_pid_fc`` row: the box-tuned gains with their friction compensation, for ``cfg``."""
    return _tuned_for_env("tuned_gains_fc.json", cfg)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Command line: tune and write the gains file."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument(
        "--plants",
        choices=("nominal", "robust", "box"),
        default="nominal",
        help="nominal plant; + the box's 4 corners; or a 4x4 grid over the box with load pulses (box)",
    )
    ap.add_argument("--popsize", type=int, default=15, help="DE population multiplier (x 8 tuned values)")
    ap.add_argument("--maxiter", type=int, default=40, help="DE generations after the initial one")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--friction-compensation",
        type=float,
        default=0.0,
        help="tune with the swashplate breakaway feedforward on (fraction of R Tc_sw / Kt; 0: off)",
    )
    ap.add_argument(
        "--speed-deadband",
        type=float,
        default=0.0,
        help="tune with the speed PID acting on the speed error less this [rad/s] (0: the error itself)",
    )
    ap.add_argument("--out", type=Path, default=GAINS_PATH)
    args = ap.parse_args(argv)
    print(
        f"tuning the cascade PID: plants={args.plants}, popsize={args.popsize}, "
        f"maxiter={args.maxiter}, seed={args.seed}"
    )
    record = tune(
        plants=args.plants,
        popsize=args.popsize,
        maxiter=args.maxiter,
        seed=args.seed,
        friction_compensation=args.friction_compensation,
        speed_deadband=args.speed_deadband,
    )
    write_json_atomic(record, args.out)
    print(
        f"best cost {record['cost_s2']:.6g} s^2 after {record['candidates_evaluated']} candidates "
        f"in {record['wall_time_s']:.1f} s"
    )
    for k, v in record["gains"].items():
        print(f"  {k:9s} = {v:.6g}")
    print(f"wrote {args.out}")
    return record


if __name__ == "__main__":
    main()

"""The MPC's filter under noise: its scores for each process-noise scale on noisy design plants.

The numbers of docs/ESTIMATOR.md, "The MPC's filter while it moves":

    python docs/mpc_filter_scan.py --plants 40 --scales 1 10            # the shipped form: 10x where a plant moves
    python docs/mpc_filter_scan.py --plants 40 --scales 7 10 12 --every-plant
    python docs/mpc_filter_scan.py --plants 20 --variant oracle --scales 1 10
    python docs/mpc_filter_scan.py --plants 20 --conditions quantum --scales 1 10   # sensors no suite has

Each line: the scale, ITAE, mean overshoot [%], ``rms_error_settled`` [rad/s], ``rms_action_change`` and the share of
limit cycles of the MPC on ``report.design_eval``'s noisy suite (the report's ``noisy`` built from the design seed,
disjoint from the report's plants). A scale sets ``MPCConfig.estimator_process_scale`` (the plants that do not hold
a voltage; 1 on those that hold); with ``--every-plant`` it multiplies ``baselines.estimator.PROCESS_STD`` instead,
so every plant's filter has it all the time. ``--conditions`` runs the same episodes through other sensors:
``sensors`` (the suite's, :data:`hydro_gym.envs.config.SENSORS`), ``real_drive`` (every condition of
:data:`~hydro_gym.envs.config.REAL_DRIVE`, told), ``quantum`` (the encoder's quantum alone) or ``noise2x`` (SENSORS with
every noise doubled).
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

import baselines.estimator as estimator
from baselines import mpc
from hydro_gym.benchmark.scoring import aggregate, run_suite, score
from hydro_gym.benchmark.suites import build_suites
from hydro_gym.conditions import Conditions
from hydro_gym.envs.config import REAL_DRIVE, SENSORS
from report.design_eval import DESIGN_LOAD_SEED, DESIGN_SEED

KEYS = ("itae", "overshoot_pct", "rms_error_settled", "rms_action_change", "limit_cycle")
_NOISES = ("speed_noise", "swash_speed_noise", "angle_noise", "pressure_noise", "current_noise")
#: The sensors of ``--conditions``.
CONDITIONS = {
    "sensors": SENSORS,
    "real_drive": REAL_DRIVE,
    "quantum": Conditions(speed_quantum=SENSORS.speed_quantum),
    "noise2x": dataclasses.replace(SENSORS, **{k: 2.0 * getattr(SENSORS, k) for k in _NOISES}),
}


def main() -> None:
    """Print one line per scale."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plants", type=int, default=40, help="noisy design plants (default 40)")
    ap.add_argument("--scales", type=float, nargs="+", default=[1.0, 10.0])
    ap.add_argument("--variant", default="adaptive", choices=mpc.VARIANTS)
    ap.add_argument("--every-plant", action="store_true", help="scale PROCESS_STD itself, on every plant")
    ap.add_argument(
        "--conditions", default="sensors", choices=sorted(CONDITIONS), help="the sensors (default: sensors)"
    )
    a = ap.parse_args()
    if a.plants < 1 or any(not np.isfinite(s) or s <= 0.0 for s in a.scales):
        ap.error("--plants must be >= 1 and every --scales value a finite number > 0")
    sizes = {k: 0 for k in ("heldout", "load", "delayed", "drift", "tracking", "out_of_box", "sine", "real_drive")}
    suite = build_suites({**sizes, "noisy": a.plants}, heldout_seed=DESIGN_SEED, load_seed=DESIGN_LOAD_SEED)["noisy"]
    suite = dataclasses.replace(suite, env_kwargs={**suite.env_kwargs, "conditions": CONDITIONS[a.conditions]})
    base = estimator.PROCESS_STD.copy()
    print("| scale | ITAE | overshoot % | rms_error_settled | rms_action_change | limit cycles |")
    print("|---|---|---|---|---|---|")
    for s in a.scales:
        tuning = mpc.default_tuning(a.variant)
        if a.every_plant:
            estimator.PROCESS_STD = base * s
            tuning = dataclasses.replace(tuning, estimator_process_scale=1.0)
        else:
            estimator.PROCESS_STD = base
            tuning = dataclasses.replace(tuning, estimator_process_scale=s)
        ctrl = mpc.SampledMPC(suite.controller_config, variant=a.variant, seed=0, tuning=tuning)
        rows = [score(x, suite, i) for i, x in enumerate(run_suite(ctrl, suite))]
        m = aggregate([rows])["metrics"]
        print(f"| {s:g} | " + " | ".join(f"{m[k]:.3g}" for k in KEYS) + " |", flush=True)
    estimator.PROCESS_STD = base


if __name__ == "__main__":
    main()

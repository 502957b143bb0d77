"""The sampled MPC on design plants under one tuning: the numbers of docs/MPC.md and docs/ESTIMATOR.md (0.9.2).

    python docs/mpc_noise_scan.py --suite noisy --plants 120                         # the shipped tuning
    python docs/mpc_noise_scan.py --suite noisy --plants 120 --prior-scale 0.1        # the identifier's prior 0.32x
    python docs/mpc_noise_scan.py --suite out_of_box --sensors --plants 40            # out of the box, noisy sensors
    python docs/mpc_noise_scan.py --suite noisy --plants 40 --set '{"peak_overshoot_weight": 6000}'
    python docs/mpc_noise_scan.py --suite noisy --plants 40 --decompose               # where rms_error_settled lies

One line: the suite, the changes, ITAE, median ITAE, ``rms_error_settled`` (mean, median), mean overshoot [%],
``rms_action_change`` and the share of limit cycles, on ``report.design_eval``'s plants (the report's suites built
from the design seeds, disjoint from the report's). ``--sensors`` runs the suite through
:data:`hydro_gym.envs.config.SENSORS` (told to the controller), as ``noisy`` does for the held-out plants.
``--set`` replaces :class:`baselines.mpc_tuning.MPCConfig` fields (JSON; lists become tuples); ``--prior-scale``
multiplies the identifier's prior covariance (two half-widths of the box: 1 keeps it), ``--noise-scale`` its
residual noise, ``--walk-scale`` its parameter random walk, ``--iterations`` sets its Gauss-Newton iterations.
``--decompose`` adds the mean ``rms_error_settled`` with the errors of the first 0.5 s after the first entry into the
2 % band set to zero, and with every other error set to zero (each over the whole scored window).
"""

from __future__ import annotations

import argparse
import dataclasses
import json

import numpy as np

from baselines import mpc
from hydro_gym.benchmark.scoring import run_suite, score
from hydro_gym.envs.config import SENSORS
from report.design_eval import design_suites

SUITES = ("heldout", "noisy", "out_of_box", "real_drive", "delayed", "drift", "sine", "tracking", "load")


def _decompose(series: list[dict[str, np.ndarray]]) -> tuple[float, float]:
    """Mean ``rms_error_settled``, the first 100 steps (0.5 s) after the first 2 % band entry zeroed, and the rest.

    Both over the whole window from that entry: with those steps zeroed, and with every later step zeroed.
    """
    rest, head = [], []
    for s in series:
        e = np.asarray(s["reference"]) - np.asarray(s["motor_speed"])
        inside = np.flatnonzero(np.abs(e) <= 0.02 * np.abs(np.asarray(s["reference"])))
        e2 = e[inside[0] if inside.size else 0 :] ** 2
        rest.append(np.sqrt(e2[100:].sum() / e2.size))
        head.append(np.sqrt(e2[:100].sum() / e2.size))
    return float(np.mean(rest)), float(np.mean(head))


def main() -> None:
    """Print one line for the tuning given."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--suite", default="noisy", choices=SUITES)
    ap.add_argument("--plants", type=int, default=40, help="design plants (default 40)")
    ap.add_argument("--variant", default="adaptive", choices=mpc.VARIANTS)
    ap.add_argument("--sensors", action="store_true", help="run the suite through SENSORS, told")
    ap.add_argument("--set", default="{}", help="MPCConfig fields to replace, as JSON")
    ap.add_argument("--prior-scale", type=float, default=1.0, help="times the identifier's prior covariance")
    ap.add_argument("--noise-scale", type=float, default=1.0, help="times the identifier's residual noise")
    ap.add_argument("--walk-scale", type=float, default=1.0, help="times the identifier's parameter random walk")
    ap.add_argument("--iterations", type=int, default=None, help="the identifier's Gauss-Newton iterations")
    ap.add_argument("--decompose", action="store_true")
    a = ap.parse_args()
    scales = (a.prior_scale, a.noise_scale, a.walk_scale)
    if a.plants < 1 or not all(np.isfinite(s) and s > 0.0 for s in scales):
        ap.error("--plants must be >= 1 and every scale a finite number > 0")
    if a.iterations is not None and a.iterations < 1:
        ap.error(f"--iterations must be >= 1, got {a.iterations}")
    try:
        changes = {k: tuple(v) if isinstance(v, list) else v for k, v in json.loads(a.set).items()}
        tuning = dataclasses.replace(mpc.default_tuning(a.variant), **changes)
    except (json.JSONDecodeError, TypeError, AttributeError) as exc:
        ap.error(f"--set must be a JSON object of MPCConfig fields: {exc}")
    sizes = dict.fromkeys(SUITES, 0)
    sizes[a.suite] = a.plants
    suite = design_suites(sizes)[a.suite]
    if a.sensors:
        suite = dataclasses.replace(suite, env_kwargs={**suite.env_kwargs, "conditions": SENSORS}, told=None)
    ctrl = mpc.SampledMPC(suite.controller_config, variant=a.variant, seed=0, tuning=tuning)
    ident = ctrl.ident
    ident.cov0 = ident.cov0 * a.prior_scale
    ident.noise = ident.noise * a.noise_scale
    ident._WALK = ident._WALK * a.walk_scale
    if a.iterations is not None:
        ident.iterations = a.iterations
    ident.resize(ident.n)
    series = run_suite(ctrl, suite)
    rows = [score(x, suite, i) for i, x in enumerate(series)]

    def col(k: str) -> np.ndarray:
        return np.array([m.get(k, np.nan) for m in rows], dtype=float)

    itae, rms, lc = col("itae"), col("rms_error_settled"), col("limit_cycle")
    what = " ".join(f"{k}={v}" for k, v in vars(a).items() if k not in ("suite", "plants", "decompose"))
    line = (
        f"{a.suite}{' +SENSORS' if a.sensors else ''} {a.plants} plants [{what}]: ITAE {itae.mean():.3f} "
        f"(median {np.median(itae):.3f}), rms_error_settled {rms.mean():.3f} (median {np.median(rms):.3f}), "
        f"overshoot {np.nanmean(col('overshoot_pct')):.2f} %, "
        f"rms_action_change {np.nanmean(col('rms_action_change')):.4f}"
    )
    if np.isfinite(lc).any():
        line += f", limit cycles {np.nanmean(lc):.3f}"
    if a.decompose:
        rest, head = _decompose(series)
        line += f"; with the first 0.5 s after the band zeroed {rest:.3f}, with the rest zeroed {head:.3f}"
    print(line, flush=True)


if __name__ == "__main__":
    main()

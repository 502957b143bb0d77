"""Tuned cascade PID against the paper's controllers, through the env, on the nominal plant.

Run ``python -m baselines.compare`` (``--help`` for options). Setup: ``HydroSpeed-v0`` with
``max_voltage=24 V``, ``max_current=3 A``, ``dt=5 ms``, ``domain_randomization=False``,
``episode_seconds=3``; from rest, set value 80 rad/s, no load (``reset`` options). A second table
adds a +3 N m load from 1.5 s to 2.0 s at the same set value. Every controller goes through
:func:`hydro_gym.controllers.evaluate`, the loop the RL agents are scored with. Contenders: the
paper's cascade (with our inner-gain choice, and with Fig 12's inner gains), the tuned cascade's
structure with its speed loop switched off (feedforward and angle loop only: what the feedback
adds), the tuned cascade (``baselines/tuned_gains.json``) and, if present, the cascade tuned over
the randomisation box (``baselines/tuned_gains_robust.json``).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

import hydro_gym
from baselines.paper import PaperCascade
from baselines.pid import CascadeGains, CascadePID
from baselines.tune import GAINS_PATH, load_tuned_gains
from hydro_gym.controllers import evaluate
from hydro_gym.envs import TaskConfig, make

#: Gains tuned over the env's randomisation box (``python -m baselines.tune --plants robust --out ...``).
ROBUST_GAINS_PATH = GAINS_PATH.with_name("tuned_gains_robust.json")

__all__ = ["ENV_KWARGS", "controllers", "compare", "main"]

#: The env's defaults (24 V, 3 A, 5 ms from TaskConfig), the nominal plant, 3 s episodes.
ENV_KWARGS: dict[str, Any] = {"domain_randomization": False, "episode_seconds": 3.0}
COLUMNS = (
    "itae",
    "overshoot_pct",
    "rise_time_s",
    "settling_time_s",
    "iae",
    "steady_state_error",
    "rms_voltage",
    "peak_current",
    "peak_pressure",
)
LOAD_COLUMNS = ("max_dip", "recovery_time_s")


def controllers(gains_path: Path = GAINS_PATH) -> dict[str, Any]:
    """The contenders, keyed by name."""
    cfg = TaskConfig.from_kwargs(ENV_KWARGS)  # built for the env they run on
    dt, vmax = cfg.dt, cfg.max_voltage
    out: dict[str, Any] = {
        "paper_cascade (Kp=0.1,KI=1 | inner 5,0)": PaperCascade(dt=dt, max_voltage=vmax),
        "paper_cascade (Kp=0.1,KI=1 | inner 10,1)": PaperCascade(inner_gains=(10.0, 1.0), dt=dt, max_voltage=vmax),
    }
    ff_only = CascadeGains(speed_kp=0.0, speed_ki=0.0, speed_kd=0.0)
    out["feedforward + angle loop only"] = CascadePID(ff_only, dt=dt, max_voltage=vmax)
    out["tuned_cascade"] = CascadePID(load_tuned_gains(gains_path), dt=dt, max_voltage=vmax)
    if ROBUST_GAINS_PATH.exists():
        out["tuned_cascade_robust"] = CascadePID(load_tuned_gains(ROBUST_GAINS_PATH), dt=dt, max_voltage=vmax)
    return out


def compare(
    reference: float = 80.0,
    load: float = 3.0,
    gains_path: Path = GAINS_PATH,
    plot: Path | None = None,
    plant_model: str | None = None,
) -> dict[str, dict[str, float]]:
    """Metrics of every contender on the step and on the load step; prints the table, optionally plots the steps.

    ``plant_model="listing"`` runs them on the paper's Appendix II model (``docs/MODEL.md``).
    """
    env = make(**ENV_KWARGS, **({} if plant_model is None else {"plant_model": plant_model}))
    t_load, t_load_end = 1.5, 2.0
    results: dict[str, dict[str, float]] = {}
    series: dict[str, dict] = {}
    for name, ctrl in controllers(gains_path).items():
        series[name], step = evaluate(
            env, ctrl, seed=0, options={"reference": reference, "load_torque": 0.0, "initial_state": [0.0] * 5}
        )

        def pulse(t: float) -> float:
            return load if t_load <= t < t_load_end else 0.0

        _, dist = evaluate(
            env,
            ctrl,
            seed=0,
            options={"reference": reference, "load_torque": pulse, "initial_state": [0.0] * 5},
            load_on=t_load,
            load_end=ENV_KWARGS["episode_seconds"],
        )
        results[name] = {**step, **{f"load_{k}": dist[k] for k in LOAD_COLUMNS}}
    env.close()
    if plot is not None:
        _plot(series, reference, plot)
    width = max(len(n) for n in results)
    print(f"HydroSpeed-v0 (hydro_gym {hydro_gym.__version__}), {ENV_KWARGS}; from rest to {reference:g} rad/s;")
    print(f"load: +{load:g} N m from {t_load} s to {t_load_end} s at the same set value (separate episode).")
    head = [
        "ITAE[rad s]",
        "OS[%]",
        "rise[s]",
        "settle[s]",
        "IAE[rad]",
        "ess[rad/s]",
        "Vrms[V]",
        "Ipk[A]",
        "Ppk[MPa]",
        "dip[rad/s]",
        "recov[s]",
    ]
    print(f"{'controller':{width}s} " + " ".join(f"{h:>11s}" for h in head))
    for name, m in results.items():
        vals = [m[c] for c in COLUMNS] + [m[f"load_{c}"] for c in LOAD_COLUMNS]
        vals[8] = vals[8] / 1e6
        print(f"{name:{width}s} " + " ".join(f"{v:11.4g}" for v in vals))
    return results


def _plot(series: dict[str, dict], reference: float, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(7.5, 6.5), sharex=True)
    for name, s in series.items():
        axes[0].plot(s["time"], s["motor_speed"], lw=0.8, label=name)
        axes[1].plot(s["time"], s["voltage"], lw=0.8)
        axes[2].plot(s["time"], s["current"], lw=0.8)
    axes[0].axhline(reference, color="k", ls="--", lw=0.7)
    axes[0].set_ylim(-20, 2.0 * reference)
    axes[0].set_title("hydraulic-motor speed [rad/s]", fontsize=8, loc="left")
    axes[1].set_title("voltage [V]", fontsize=8, loc="left")
    axes[2].set_title("current [A]", fontsize=8, loc="left")
    axes[0].legend(fontsize=6, loc="upper right")
    axes[-1].set_xlabel("time [s]", fontsize=8)
    axes[-1].set_xlim(0.0, 1.0)
    fig.suptitle(f"HydroSpeed-v0, nominal plant, 0 -> {reference:g} rad/s (first second of 3 s)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def main(argv: list[str] | None = None) -> dict[str, dict[str, float]]:
    """Command line."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--reference", type=float, default=80.0, help="set value [rad/s]")
    ap.add_argument("--load", type=float, default=3.0, help="load pulse [N m]")
    ap.add_argument("--gains", type=Path, default=GAINS_PATH)
    ap.add_argument("--json", type=Path, default=None, help="also write the metrics here")
    ap.add_argument("--plot", type=Path, default=None, help="also plot the step responses (PNG)")
    ap.add_argument(
        "--plant-model", choices=("equations", "listing"), default=None, help="the plant (default: the equations)"
    )
    args = ap.parse_args(argv)
    results = compare(args.reference, args.load, args.gains, args.plot, args.plant_model)
    tuned = results["tuned_cascade"]
    paper = results["paper_cascade (Kp=0.1,KI=1 | inner 5,0)"]
    better = tuned["itae"] < paper["itae"] and tuned["overshoot_pct"] < paper["overshoot_pct"]
    print(f"tuned beats the paper's cascade on ITAE and overshoot: {better}")
    if args.json is not None:
        clean = {
            n: {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in m.items()}
            for n, m in results.items()
        }
        args.json.write_text(json.dumps(clean, indent=2) + "\n")
    return results


if __name__ == "__main__":
    main()

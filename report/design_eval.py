"""Score controllers on *design* plants: the plants every RL design choice in agents/README.md was made on.

    python -m report.design_eval runs/my_run tuned_pid_fc --plants 40 --load-plants 20
    python -m report.design_eval runs/my_run --plants 40 --load-plants 20 --real 40   # + the real drive's suites
    python -m report.design_eval runs/my_run --moving 20    # + tracking, sine, out_of_box on design seeds

The report's held-out plants (``hydro_gym.benchmark.suites.HELDOUT_SEED``, ``LOAD_SEED``) must stay unseen by
every choice of reward, hyperparameter or budget, so the agents were compared here instead: the
benchmark's ``nominal``, ``heldout`` and ``load`` suites built from other seeds
(``DESIGN_SEED``, ``DESIGN_LOAD_SEED``; training uses env seeds below 100 000). One markdown row per
controller: nominal ITAE; random-plant ITAE, overshoot (mean and worst), settled fraction and
``rms_action_change``; the load
scenario's recovered fraction and limit-cycle fraction. With ``--real N``, also the real drive's suites on design
plants: ``noisy`` and ``delayed`` on N random plants, ``drift`` and ``real_drive`` on N / 2 load plants (ITAE,
``rms_error_settled``,
``rms_action_change``, limit-cycle fraction). With ``--moving N``, ``tracking``, ``sine`` and ``out_of_box`` on N
plants each, drawn from design seeds of their own (``DESIGN_TRACKING_SEED`` and so on).
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

import numpy as np
import torch

from hydro_gym.benchmark.scoring import run_suite, score
from hydro_gym.benchmark.suites import build_suites
from report.registry import load_controller

DESIGN_SEED = 31_000_000
DESIGN_LOAD_SEED = 32_000_000
DESIGN_TRACKING_SEED = 33_000_000
DESIGN_OUT_OF_BOX_SEED = 34_000_000
DESIGN_SINE_SEED = 35_000_000

__all__ = [
    "DESIGN_SEED", "DESIGN_LOAD_SEED", "DESIGN_TRACKING_SEED", "DESIGN_OUT_OF_BOX_SEED", "DESIGN_SINE_SEED",
    "WINDOWS", "MOVING_SUITES", "design_suites", "design_scores", "itae_windows", "main",
]  # fmt: skip

#: Edges [s] of the time windows of :func:`itae_windows`.
WINDOWS = (0.0, 0.1, 0.2, 0.5, 1.0, 2.0)


#: The real drive's suites of ``--real``, which draw their plants from the design seeds.
REAL_SUITES = ("noisy", "delayed", "drift", "real_drive")
#: The suites of ``--moving``, on design seeds of their own: moving set values and plants outside the box.
MOVING_SUITES = ("tracking", "sine", "out_of_box")


def design_suites(sizes: dict[str, int]) -> dict[str, Any]:
    """:func:`hydro_gym.benchmark.suites.build_suites` of ``sizes`` on the design seeds (never the report's plants)."""
    return build_suites(
        sizes,
        heldout_seed=DESIGN_SEED,
        load_seed=DESIGN_LOAD_SEED,
        tracking_seed=DESIGN_TRACKING_SEED,
        out_of_box_seed=DESIGN_OUT_OF_BOX_SEED,
        sine_seed=DESIGN_SINE_SEED,
    )


def design_scores(
    controller: Any, n_plants: int = 40, n_load_plants: int = 20, n_real: int = 0, n_moving: int = 0
) -> dict[str, float]:
    """The design metrics of one controller (means over the design plants).

    ``n_real`` > 0 adds :data:`REAL_SUITES` (``noisy`` and ``delayed`` on ``n_real`` random plants, ``drift`` and
    ``real_drive`` on ``n_real // 2`` load plants), keyed ``"noisy.rms_error_settled"`` and so on; ``n_moving`` > 0
    adds :data:`MOVING_SUITES` on ``n_moving`` plants each.
    """
    if n_real < 0 or n_moving < 0:
        raise ValueError(f"n_real and n_moving must be >= 0, got {n_real}, {n_moving}")
    sizes = {"heldout": n_plants, "load": n_load_plants, "tracking": n_moving, "out_of_box": n_moving}
    sizes.update({"noisy": n_real, "delayed": n_real, "drift": n_real // 2, "real_drive": n_real // 2})
    sizes["sine"] = n_moving
    scenarios = design_suites(sizes)
    out: dict[str, float] = {}
    for name in ("nominal", "heldout", "load", *REAL_SUITES, *MOVING_SUITES):
        if name not in scenarios:
            continue
        sc = scenarios[name]
        rows = [score(x, sc, i) for i, x in enumerate(run_suite(controller, sc))]
        keys = ("itae", "overshoot_pct", "settled", "rms_action_change", "recovered", "limit_cycle")
        for key in (*keys, "rms_error_settled") if name in (*REAL_SUITES, "sine") else keys:
            vals = [r[key] for r in rows if key in r]
            if vals:
                out[f"{name}.{key}"] = float(np.mean(vals))
        if name == "heldout":
            out[f"{name}.worst_overshoot_pct"] = float(np.max([r["overshoot_pct"] for r in rows]))
    return out


def itae_windows(controller: Any, n_plants: int = 40) -> dict[str, float]:
    """Where the ITAE accrues on the design random plants, and how the episodes end (means over plants).

    ``"a-b"``: ``sum t |e| dt`` over ``a <= t < b`` [rad s] for the edges of :data:`WINDOWS` (the last window
    takes the episode's end); their sum is close to, not exactly, the report's ITAE (a rectangle rule over the
    logged steps). ``end_error``: ``|e|`` over the last 0.2 s [rad/s]; ``end_offset``: ``|mean e|`` over the
    last 0.5 s (a constant offset) and ``end_dv``: the mean ``|dV|`` a step there [V] (dither).
    """
    sizes = {"heldout": n_plants, "load": 0, "tracking": 0, "out_of_box": 0}
    sc = build_suites(sizes, heldout_seed=DESIGN_SEED, load_seed=DESIGN_LOAD_SEED)["heldout"]
    keys = [f"{a:g}-{b:g}" for a, b in zip(WINDOWS[:-1], WINDOWS[1:], strict=True)]
    acc = dict.fromkeys([*keys, "end_error", "end_offset", "end_dv"], 0.0)
    series = run_suite(controller, sc)
    for s in series:
        t = np.asarray(s["time"], dtype=float)
        e = np.asarray(s["reference"], dtype=float) - np.asarray(s["motor_speed"], dtype=float)
        v = np.asarray(s["voltage"], dtype=float)
        dt = t[1] - t[0]
        for k, a, b in zip(keys, WINDOWS[:-1], WINDOWS[1:], strict=True):
            m = (t >= a) & ((t < b) if b < WINDOWS[-1] else np.ones_like(t, dtype=bool))
            acc[k] += float(np.sum(t[m] * np.abs(e[m])) * dt)
        n_end, n_off = max(1, round(0.2 / dt)), max(2, round(0.5 / dt))
        acc["end_error"] += float(np.mean(np.abs(e[-n_end:])))
        acc["end_offset"] += float(abs(np.mean(e[-n_off:])))
        acc["end_dv"] += float(np.mean(np.abs(np.diff(v[-n_off:]))))
    return {k: v / len(series) for k, v in acc.items()}


def main(argv: list[str] | None = None) -> int:
    """Print the table; exit code 2 with a one-line error for a controller that cannot be loaded."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("controllers", nargs="+", help="agent folders / model zips, or registered names")
    parser.add_argument("--plants", type=int, default=40, help="design random plants (default 40)")
    parser.add_argument("--load-plants", type=int, default=20, help="design load-pulse plants (default 20; 0: skip)")
    parser.add_argument(
        "--real",
        type=int,
        default=0,
        metavar="N",
        help="also the real drive's suites on design plants: noisy and delayed on N plants, drift and real_drive on "
        "N/2 (default 0)",
    )
    parser.add_argument(
        "--moving",
        type=int,
        default=0,
        metavar="N",
        help="also tracking, sine and out_of_box on N design plants each (default 0)",
    )
    parser.add_argument(
        "--windows",
        action="store_true",
        help="instead: where the ITAE accrues over time, and the end's offset / dither",
    )
    a = parser.parse_args(argv)
    if a.real < 0:
        parser.error(f"argument --real: must be >= 0, got {a.real}")
    if a.moving < 0:
        parser.error(f"argument --moving: must be >= 0, got {a.moving}")
    torch.set_num_threads(1)
    if a.windows:
        keys = [f"{x:g}-{y:g}" for x, y in zip(WINDOWS[:-1], WINDOWS[1:], strict=True)]
        header = ("| controller | " + " | ".join(f"{k} s" for k in keys) + " | total | abs(e) last 0.2 s | "
                  "abs(offset) last 0.5 s | abs(dV)/step last 0.5 s |")  # fmt: skip
        n_cols = len(keys) + 5

        def row(ctrl: Any) -> list[str]:
            w = itae_windows(ctrl, a.plants)
            cells = [f"{w[k]:.3f}" for k in keys] + [f"{sum(w[k] for k in keys):.3f}"]
            return cells + [f"{w['end_error']:.3f}", f"{w['end_offset']:.3f}", f"{w['end_dv']:.3f}"]
    else:
        header = ("| controller | nominal ITAE | random ITAE | random OS % | worst OS % | random settled | rms du | "
                  "load recovered | load limit cycle |")  # fmt: skip
        n_cols = 9
        if a.real:
            header += (
                " noisy ITAE | noisy rms err | noisy rms du | noisy lc | delayed ITAE | delayed lc | drift ITAE |"
                " real_drive ITAE | real_drive recovered | real_drive lc |"
            )
            n_cols += 10
        if a.moving:
            header += " tracking ITAE | sine ITAE | sine rms err | out_of_box ITAE |"
            n_cols += 4

        def row(ctrl: Any) -> list[str]:
            m = design_scores(ctrl, a.plants, a.load_plants, a.real, a.moving)
            real = [
                f"{m['noisy.itae']:.3f}", f"{m['noisy.rms_error_settled']:.3f}",
                f"{m['noisy.rms_action_change']:.4f}", f"{m['noisy.limit_cycle']:.2f}",
                f"{m['delayed.itae']:.3f}", f"{m['delayed.limit_cycle']:.2f}", f"{m['drift.itae']:.3f}",
                f"{m['real_drive.itae']:.3f}", f"{m['real_drive.recovered']:.2f}", f"{m['real_drive.limit_cycle']:.2f}",
            ] if a.real else []  # fmt: skip
            moving = [
                f"{m['tracking.itae']:.3f}", f"{m['sine.itae']:.3f}", f"{m['sine.rms_error_settled']:.3f}",
                f"{m['out_of_box.itae']:.3f}",
            ] if a.moving else []  # fmt: skip
            return [
                f"{m['nominal.itae']:.3f}", f"{m['heldout.itae']:.3f}",
                f"{m['heldout.overshoot_pct']:.2f}", f"{m['heldout.worst_overshoot_pct']:.1f}",
                f"{m['heldout.settled']:.2f}", f"{m['heldout.rms_action_change']:.4f}",
                f"{m.get('load.recovered', float('nan')):.2f}",
                f"{m.get('load.limit_cycle', float('nan')):.2f}",
                *real,
                *moving,
            ]  # fmt: skip

    print(header)
    print("|---" * n_cols + "|")
    for name in a.controllers:
        try:
            ctrl = load_controller(name)
        except ValueError as exc:
            print(f"design_eval: error: {exc}", file=sys.stderr)
            return 2
        print(f"| {name} | " + " | ".join(row(ctrl)) + " |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

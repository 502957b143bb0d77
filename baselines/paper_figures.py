"""Regenerate the simulated figures of Humaidi & Olewi (2009) and check the paper's claims about them.

Run ``python -m baselines.paper_figures`` (``--help`` for options). It simulates every figure
under three readings of the paper's plant (:data:`PLANTS`): (a) the default equations with the
listing's values, (b) the same with Table 1's DC-motor damping ``B_d = 1.43`` N m s/rad, (c) the
Appendix II listing's own model (``PlantParams(model="listing")``). It writes
``docs/figures/figNN.png`` for Figs 7, 8, 12-18, the three plants side by side (the paper's five
panels: (a) DC-motor current, (b) swashplate speed, (c) hydraulic-motor speed, (d) swashplate
angle, (e) pump pressure, the lettering the paper's text uses), ``docs/figures/paper_figures.json``
with every extracted number per plant, and ``docs/PAPER_FIGURES.md``, which gives each of the
paper's claims a verdict under each plant, and prints the numbers.

``--cascade-table`` prints only the paper's cascade (Fig 15) under the three plants: the motor
speed's mean, std and max over 5-10 s (the numbers ``docs/PAPER_FIGURES.md`` quotes for Fig 15).

The paper's setup: 10 s, no voltage limit and no current limit (``PlantParams`` default
``max_current_a = inf``), the nominal plant of the listing with eqs (9)-(10) as printed
(``odd_reversal=False``), the Fig 9 load profile (+5 N m from
2 to 3 s, -5 N m from 6 to 7 s) for Figs 8 and 16, pump speed 250 rad/s for Fig 17 and bulk
modulus 5 GPa for Fig 18. Simulink integrated the paper's continuous controllers with a
variable step; here they run at a 1 ms control period (RK4 at 1 ms), fine against the plant's
fastest closed-loop motion. The controllers and the choices where the paper is silent are in
:mod:`baselines.paper`.
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import hydro_gym  # noqa: E402
from baselines.paper import (
    CASCADE_INNER_GAINS,
    CASCADE_SPEED_GAINS,
    INNER_GAIN_SETS,
    PAPER_STEP,
    OpenLoop,
    PaperCascade,
    PaperInnerLoop,
    fig9_load,
)  # noqa: E402
from baselines.pid import PhysicalController  # noqa: E402
from hydro_gym.params import PlantParams  # noqa: E402
from hydro_gym.simulate import simulate  # noqa: E402

__all__ = ["PLANTS", "fig9_load", "run_figures", "cascade_table", "main"]

ROOT = Path(__file__).resolve().parents[1]
FIG_DIR = ROOT / "docs" / "figures"
DOC = ROOT / "docs" / "PAPER_FIGURES.md"
DURATION = 10.0
DT = 1e-3
#: the paper's ideal source: no voltage limit (the figures run in :func:`hydro_gym.simulate.simulate`, unclipped)
MAX_VOLTAGE = math.inf


#: The three readings of the paper's plant, all with eqs (9)-(10) as printed (``odd_reversal=False``;
#: the listing's model has no other form). Keys name the plant in the JSON and the doc.
_EQUATIONS = PlantParams(odd_reversal=False)
PLANTS: dict[str, PlantParams] = {
    "default": _EQUATIONS,
    "table1_bd": replace(_EQUATIONS, motor_viscous_nm_s_per_rad=1.43),
    "listing": replace(_EQUATIONS, model="listing"),
}
PLANT_LABELS = {
    "default": "(a) default: eqs (26)-(30), listing values (B_d = 1.43e-3)",
    "table1_bd": "(b) Table 1's B_d = 1.43 N m s/rad",
    "listing": "(c) the Appendix II listing's model",
}


def _run(controller: PhysicalController, params: PlantParams, reference: float = 0.0, load: Any = 0.0) -> dict:
    out = simulate(controller, load, DURATION, params, reference=reference, dt=DT, max_voltage=MAX_VOLTAGE)
    run = {k: (v if v.ndim == 1 else v[:, 0]) for k, v in out.items()}
    if params.model == "listing":
        # What the paper plotted: the s-function's outputs (flag==3, sys=[x1,...,x5]) are the
        # variables its flag==1 branch sets to x2=0 while the plate is held on the stop; its speed
        # *state* keeps integrating there (docs/MODEL.md), kept here as "swash_speed_state".
        stop = params.swash_stop_rad
        th, i = run["swash_angle"], run["current"]
        held = ((th >= stop) & (i > 0.0)) | ((th <= -stop) & (i < 0.0))
        run["swash_speed_state"] = run["swash_speed"]
        run["swash_speed"] = np.where(held, 0.0, run["swash_speed"])
    return run


def _plot(runs: dict[str, dict], path: Path, title: str) -> None:
    """One column per plant (:data:`PLANTS`), the paper's five panels in rows."""
    fig, axes = plt.subplots(5, len(runs), figsize=(4.2 * len(runs), 9.0), sharex=True, squeeze=False)
    for col, (plant, run) in enumerate(runs.items()):
        t = run["time"]
        panels = [
            ("(a) DC-motor current [A]", run["current"]),
            ("(b) swashplate speed [rad/s]", run["swash_speed"]),
            ("(c) hydraulic-motor speed [rad/s]", run["motor_speed"]),
            ("(d) swashplate angle [deg]", np.degrees(run["swash_angle"])),
            ("(e) pump pressure [MPa]", run["pressure"] / 1e6),
        ]
        for row, (label, y) in enumerate(panels):
            ax = axes[row, col]
            # No anti-aliasing: the limit cycles of Figs 15-18 would otherwise make 250 kB PNGs.
            ax.plot(t, y, lw=0.7, antialiased=False)
            ax.set_title(label if row else f"{PLANT_LABELS.get(plant, plant)}\n{label}", fontsize=8, loc="left", pad=2)
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.3)
        if np.any(run["reference"] != 0.0):
            axes[2, col].plot(t, run["reference"], "k--", lw=0.7, label="set value")
            axes[2, col].legend(fontsize=7, loc="lower right")
        axes[-1, col].set_xlabel("time [s]", fontsize=8)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=72)
    plt.close(fig)


def _settling(t: np.ndarray, y: np.ndarray, band: float = 0.02) -> float:
    """Time after which ``y`` stays within ``band`` of its final value (NaN if never)."""
    final = y[-1]
    tol = band * max(abs(final), 1e-12)
    outside = np.nonzero(np.abs(y - final) > tol)[0]
    if outside.size == 0:
        return 0.0
    if outside[-1] >= y.size - 2:
        return math.nan
    return float(t[outside[-1] + 1])


def _zigzag(y: np.ndarray, eps: float = 1e-9) -> float:
    """Fraction of samples at which ``y``'s increments reverse (chattering: near 1; a smooth curve: near 0)."""
    d = np.diff(y)
    d = d[np.abs(d) > eps]
    if d.size < 2:
        return 0.0
    return float(np.mean(np.sign(d[1:]) != np.sign(d[:-1])))


def _sign_changes(y: np.ndarray, eps: float = 1e-9) -> int:
    s = np.sign(np.where(np.abs(y) > eps, y, 0.0))
    s = s[s != 0]
    return int(np.sum(s[1:] != s[:-1]))


def _extrema(y: np.ndarray, rel: float = 0.01) -> int:
    """Number of local extrema of ``y`` whose swing exceeds ``rel`` of its range (oscillation count)."""
    d = np.diff(y)
    thresh = rel * (np.max(y) - np.min(y) + 1e-300)
    count, last, direction = 0, y[0], 0
    for v in y[1:]:
        if direction >= 0 and v < last - thresh:
            count += direction > 0
            direction, last = -1, v
        elif direction <= 0 and v > last + thresh:
            count += direction < 0
            direction, last = 1, v
        elif (direction >= 0 and v > last) or (direction <= 0 and v < last):
            last = v
    _ = d
    return int(count)


def _tail(run: dict, key: str, t_from: float = 5.0) -> np.ndarray:
    return run[key][run["time"] >= t_from]


def _dominant_frequency(run: dict, key: str, t_from: float = 5.0) -> float:
    y = _tail(run, key, t_from)
    y = y - y.mean()
    if np.allclose(y, 0.0):
        return 0.0
    spec = np.abs(np.fft.rfft(y * np.hanning(y.size)))
    freqs = np.fft.rfftfreq(y.size, DT)
    return float(freqs[1 + int(np.argmax(spec[1:]))])


def _osc(run: dict, key: str, t_from: float = 5.0) -> dict[str, float]:
    y = _tail(run, key, t_from)
    return {"std": float(np.std(y)), "p2p": float(np.ptp(y)), "freq_hz": _dominant_frequency(run, key, t_from)}


def run_figures(
    cascade_reference: float = PAPER_STEP, nominal: PlantParams = _EQUATIONS
) -> tuple[dict[str, dict], dict[str, Any]]:
    """Simulate every figure on the plant ``nominal``; return the runs and the extracted numbers."""
    # The paper's equations as printed (odd_reversal=False): identical to the default plant while
    # theta, P >= 0 (Figs 7-14), and the paper's own model when the cascade's limit cycle reverses them.
    runs: dict[str, dict] = {}
    runs["fig07"] = _run(OpenLoop(PAPER_STEP, dt=DT, max_voltage=MAX_VOLTAGE), nominal)
    runs["fig08"] = _run(OpenLoop(PAPER_STEP, dt=DT, max_voltage=MAX_VOLTAGE), nominal, load=fig9_load)
    for fig, (kp, ki) in INNER_GAIN_SETS.items():
        runs[fig] = _run(PaperInnerLoop(kp, ki, PAPER_STEP, dt=DT, max_voltage=MAX_VOLTAGE), nominal)
    runs["fig15"] = _run(PaperCascade(dt=DT, max_voltage=MAX_VOLTAGE), nominal, cascade_reference)
    runs["fig16"] = _run(PaperCascade(dt=DT, max_voltage=MAX_VOLTAGE), nominal, cascade_reference, fig9_load)
    runs["fig17"] = _run(
        PaperCascade(dt=DT, max_voltage=MAX_VOLTAGE), replace(nominal, pump_speed_rad_s=250.0), cascade_reference
    )
    runs["fig18"] = _run(
        PaperCascade(dt=DT, max_voltage=MAX_VOLTAGE), replace(nominal, bulk_modulus_pa=5.0e9), cascade_reference
    )
    # The degree reading of the angle (not plotted): does it change the conclusions?
    deg = 180.0 / math.pi
    runs["deg_fig12"] = _run(
        PaperInnerLoop(10.0, 1.0, PAPER_STEP, dt=DT, max_voltage=MAX_VOLTAGE, angle_scale=deg), nominal
    )
    runs["deg_fig15"] = _run(PaperCascade(dt=DT, max_voltage=MAX_VOLTAGE, angle_scale=deg), nominal, cascade_reference)

    n: dict[str, Any] = {}
    f7, f8 = runs["fig07"], runs["fig08"]
    t = f7["time"]
    stop = nominal.swash_stop_rad
    i_stop = int(np.argmax(f7["swash_angle"] >= stop - 1e-12))
    n["fig07"] = {
        "swash_speed_sign_changes_before_stop": _sign_changes(f7["swash_speed"][:i_stop]),
        "swash_speed_zigzag_before_stop": _zigzag(f7["swash_speed"][:i_stop]),
        "current_at_1s_A": float(f7["current"][t.searchsorted(1.0)]),
        "current_final_A": float(f7["current"][-1]),
        "current_settling_2pct_s": _settling(t, f7["current"]),
        "swash_stop_reached_s": float(t[i_stop]),
        "swash_speed_sign_changes": _sign_changes(f7["swash_speed"]),
        "swash_speed_max_after_stop": float(np.max(np.abs(f7["swash_speed"][i_stop:]))),
        "motor_speed_final_rad_s": float(f7["motor_speed"][-1]),
        "pressure_final_MPa": float(f7["pressure"][-1] / 1e6),
        "pressure_peak_MPa": float(np.max(f7["pressure"]) / 1e6),
        "pressure_peak_overshoot_pct": float(100 * (np.max(f7["pressure"]) / f7["pressure"][-1] - 1)),
        "pressure_peak_time_s": float(t[int(np.argmax(f7["pressure"]))]),
        "motor_speed_overshoot_pct": float(100 * (np.max(f7["motor_speed"]) / f7["motor_speed"][-1] - 1)),
        "motor_speed_extrema": _extrema(f7["motor_speed"]),
        "angle_settling_2pct_s": _settling(t, f7["swash_angle"]),
        "motor_speed_settling_2pct_s": _settling(t, f7["motor_speed"]),
        "pressure_settling_2pct_s": _settling(t, f7["pressure"]),
    }
    if "swash_speed_state" in f7:
        n["fig07"]["swash_speed_state_at_10s"] = float(f7["swash_speed_state"][-1])
    win = ((t >= 2.0) & (t < 3.5)) | ((t >= 6.0) & (t < 7.5))
    n["fig08"] = {
        "max_current_change_A": float(np.max(np.abs(f8["current"] - f7["current"]))),
        "max_angle_change_deg": float(np.degrees(np.max(np.abs(f8["swash_angle"] - f7["swash_angle"])))),
        "max_swash_speed_change": float(np.max(np.abs(f8["swash_speed"] - f7["swash_speed"]))),
        "speed_dip_at_2s_rad_s": float(f7["motor_speed"][-1] - np.min(f8["motor_speed"][(t >= 2) & (t < 3.5)])),
        "speed_rise_at_6s_rad_s": float(np.max(f8["motor_speed"][(t >= 6) & (t < 7.5)]) - f7["motor_speed"][-1]),
        "pressure_change_max_MPa": float(np.max(np.abs(f8["pressure"] - f7["pressure"])[win]) / 1e6),
    }
    for fig in INNER_GAIN_SETS:
        r = runs[fig]
        late = t >= 5.0
        slope = float(np.polyfit(t[late], r["current"][late], 1)[0])
        n[fig] = {
            "gains_kp_ki": INNER_GAIN_SETS[fig],
            "current_at_1s_A": float(r["current"][t.searchsorted(1.0)]),
            "current_at_10s_A": float(r["current"][-1]),
            "current_slope_5_10s_A_per_s": slope,
            "swash_stop_reached_s": float(t[int(np.argmax(r["swash_angle"] >= stop - 1e-12))]),
            "angle_settling_2pct_s": _settling(t, r["swash_angle"]),
            "motor_speed_settling_2pct_s": _settling(t, r["motor_speed"]),
            "motor_speed_peak_rad_s": float(np.max(r["motor_speed"])),
            "motor_speed_overshoot_pct": float(100 * (np.max(r["motor_speed"]) / r["motor_speed"][-1] - 1)),
            "motor_speed_extrema": _extrema(r["motor_speed"]),
            "pressure_peak_MPa": float(np.max(r["pressure"]) / 1e6),
            "pressure_min_MPa": float(np.min(r["pressure"]) / 1e6),
            "pressure_extrema": _extrema(r["pressure"]),
        }
    for fig in ("fig15", "fig16", "fig17", "fig18"):
        r = runs[fig]
        n[fig] = {
            "speed_reference_rad_s": cascade_reference,
            "motor_speed_tail": _osc(r, "motor_speed"),
            "pressure_tail_MPa": {k: (v / 1e6 if k != "freq_hz" else v) for k, v in _osc(r, "pressure").items()},
            "swash_speed_tail": _osc(r, "swash_speed"),
            "swash_angle_at_stop_fraction": float(np.mean(np.abs(_tail(r, "swash_angle")) >= stop - 1e-9)),
            "swash_speed_sign_changes_per_s": _sign_changes(_tail(r, "swash_speed")) / 5.0,
            "current_peak_A": float(np.max(np.abs(r["current"]))),
            "motor_speed_mean_tail_rad_s": float(np.mean(_tail(r, "motor_speed"))),
            "motor_speed_max_rad_s": float(np.max(r["motor_speed"])),
        }
        if "swash_speed_state" in r:
            n[fig]["swash_speed_state_min"] = float(np.min(r["swash_speed_state"]))
    d12, d15 = runs["deg_fig12"], runs["deg_fig15"]
    late = t >= 5.0
    n["degree_reading"] = {
        "fig12_current_slope_5_10s_A_per_s": float(np.polyfit(t[late], d12["current"][late], 1)[0]),
        "fig12_angle_final_deg": float(np.degrees(d12["swash_angle"][-1])),
        "fig15_motor_speed_tail": _osc(d15, "motor_speed"),
        "fig15_swash_angle_at_stop_fraction": float(np.mean(np.abs(_tail(d15, "swash_angle")) >= stop - 1e-9)),
    }
    p = nominal
    n["constants"] = {
        "electrical_time_constant_ms": 1e3 * p.electrical_time_constant,
        "shaft_time_constant_ms": 1e3
        * p.shaft_inertia
        / (p.barrel_torque_s2_nm_per_rad if p.model == "listing" else p.shaft_damping),
        "hydraulic_natural_frequency_rad_s": p.hydraulic_natural_frequency,
        "hydraulic_natural_frequency_5GPa_rad_s": replace(p, bulk_modulus_pa=5.0e9).hydraulic_natural_frequency,
        "flow_gain_ratio_250": 250.0 / p.pump_speed_rad_s,
        "speed_loop_gain_rad": CASCADE_SPEED_GAINS[0] * p.flow_coefficient / p.motor_displacement_m3_per_rad,
        "speed_loop_gain_deg": CASCADE_SPEED_GAINS[0]
        * p.flow_coefficient
        / p.motor_displacement_m3_per_rad
        * math.pi
        / 180.0,
        "windup_current_slope_per_unit_ki_A_per_s": (PAPER_STEP - stop) / p.resistance_ohm,
        "current_on_stop_10V_A": PAPER_STEP / p.resistance_ohm,
        "swash_damping_used_nm_s_per_rad": p.barrel_torque_s2_nm_per_rad if p.model == "listing" else p.shaft_damping,
    }
    f15, f16 = runs["fig15"], runs["fig16"]
    n["fig16"]["max_angle_change_vs_fig15_deg"] = float(
        np.degrees(np.max(np.abs(f16["swash_angle"] - f15["swash_angle"])))
    )
    n["fig16"]["first_angle_change_s"] = float(
        t[int(np.argmax(np.abs(f16["swash_angle"] - f15["swash_angle"]) > 1e-6))]
    )
    return runs, n


TITLES = {
    "fig07": "Fig 7: open loop, 10 V step, no load",
    "fig08": "Fig 8: open loop, 10 V step, Fig 9 load (+5 N m 2-3 s, -5 N m 6-7 s)",
    "fig12": "Fig 12: inner loop only, PI on angle, Kp=10, KI=1 (reference 10 rad)",
    "fig13": "Fig 13: inner loop only, PI on angle, Kp=5, KI=0 (reference 10 rad)",
    "fig14": "Fig 14: inner loop only, PI on angle, Kp=5, KI=10 (reference 10 rad)",
    "fig15": "Fig 15: both loops, speed PID Kp=0.1, KI=1, Kd=0; inner Kp={}, KI={}",
    "fig16": "Fig 16: both loops with the Fig 9 load",
    "fig17": "Fig 17: both loops, pump speed 250 rad/s",
    "fig18": "Fig 18: both loops, bulk modulus 5 GPa",
}


def _f(x: float, nd: int = 3) -> str:
    return "NaN" if isinstance(x, float) and math.isnan(x) else f"{x:.{nd}g}"


def _both(a: bool, b: bool) -> bool | None:
    """True if both hold, False if neither, None (partly) otherwise."""
    return True if a and b else (False if not (a or b) else None)


def _claims(n: dict[str, Any]) -> list[tuple[str, str, str, str, str]]:
    """(figure, paper's claim, our number, verdict, why) rows; verdicts are computed from the numbers."""
    f7, f8 = n["fig07"], n["fig08"]
    c, dg = n["constants"], n["degree_reading"]
    rows = []

    def verdict(ok: bool | None) -> str:
        return {True: "reproduced", False: "not reproduced", None: "partly"}[ok]

    value_ok = abs(f7["current_at_1s_A"] - 2.0) < 0.1
    slow = f7["current_settling_2pct_s"] > 0.5
    rows.append(
        (
            "7a",
            "DC-motor current settles at 2 A one second later",
            f"{_f(f7['current_at_1s_A'], 4)} A at 1 s; within 2 % of its final {_f(f7['current_final_A'], 4)} A "
            f"after {_f(f7['current_settling_2pct_s'])} s",
            verdict(True if value_ok and slow else (None if value_ok else False)),
            f"the value is E/R = {_f(c['current_on_stop_10V_A'])} A on the stop (no back-EMF there); ours settles "
            "in tens of ms, not about 1 s: with the listing's B_d = 1.43e-3 the electrical "
            f"({_f(c['electrical_time_constant_ms'], 2)} ms) and shaft ({_f(c['shaft_time_constant_ms'], 2)} ms) "
            "time constants "
            "are short and the plate reaches the stop quickly (Table 1's B_d = 1.43 would slow the plate; "
            "MODEL.md discrepancy 8)",
        )
    )
    rows.append(
        (
            "7b",
            "swashplate speed suffers chattering at the beginning, then falls to zero as the angle reaches 15 deg",
            f"before the stop the swash speed's increments reverse at "
            f"{_f(100 * f7['swash_speed_zigzag_before_stop'], 2)} % of the 1 ms samples "
            f"({f7['swash_speed_sign_changes_before_stop']} sign changes); "
            f"stop reached at "
            f"{_f(f7['swash_stop_reached_s'])} s; max |w_sw| after it {_f(f7['swash_speed_max_after_stop'])} rad/s",
            # chattering: the increments reverse at a quarter of the samples or more
            verdict(_both(f7["swash_speed_zigzag_before_stop"] >= 0.25, f7["swash_speed_max_after_stop"] == 0.0)),
            "falls to zero on the stop: yes. Chattering: no, by design: it is the explicit sgn(w_sw) "
            "integration artefact that Karnopp stick-slip removes (MODEL.md, stick-slip and discrepancy 17)",
        )
    )
    rows.append(
        (
            "7c-e",
            "monotonic, well-behaved motor speed, swash angle and pressure; speed and pressure follow "
            "the envelope of the angle",
            f"angle / speed / pressure settle (2 %) after {_f(f7['angle_settling_2pct_s'])} / "
            f"{_f(f7['motor_speed_settling_2pct_s'])} / {_f(f7['pressure_settling_2pct_s'])} s; "
            f"speed overshoot {_f(f7['motor_speed_overshoot_pct'])} %, {f7['motor_speed_extrema']} speed extrema",
            verdict(f7["motor_speed_overshoot_pct"] < 1.0 or None),
            "the angle rises to the stop in tens of ms; speed and pressure follow it through the lightly "
            f"damped hydraulic mode (sqrt(beta Dm^2/(Vt Jm)) = {_f(c['hydraulic_natural_frequency_rad_s'])} rad/s), "
            "so the speed is not strictly "
            "monotonic but settles within a fraction of a second",
        )
    )
    rows.append(
        (
            "7e",
            "pressure shows a peak overshoot near the settling time",
            f"peak {_f(f7['pressure_peak_MPa'])} MPa at {_f(f7['pressure_peak_time_s'])} s, "
            f"{_f(f7['pressure_peak_overshoot_pct'])} % over the final {_f(f7['pressure_final_MPa'])} MPa",
            verdict(f7["pressure_peak_overshoot_pct"] > 1.0),
            "the pressure accelerates the motor's inertia first",
        )
    )
    rows.append(
        (
            "8",
            "the load affects only motor speed and pressure; current and swashplate angle do not change",
            f"max change vs Fig 7: current {_f(f8['max_current_change_A'])} A, angle "
            f"{_f(f8['max_angle_change_deg'])} deg, swash speed {_f(f8['max_swash_speed_change'])} rad/s; speed "
            f"dip {_f(f8['speed_dip_at_2s_rad_s'])} rad/s at 2 s, rise {_f(f8['speed_rise_at_6s_rad_s'])} rad/s at "
            f"6 s, pressure change up to {_f(f8['pressure_change_max_MPa'])} MPa",
            verdict(f8["max_current_change_A"] < 1e-9 and f8["max_angle_change_deg"] < 1e-9),
            "on the stop the plate is held by the stop, so neither the pressure torque nor the load "
            "reaches the DC motor",
        )
    )
    f12, f13, f14 = n["fig12"], n["fig13"], n["fig14"]
    rows.append(
        (
            "12-14",
            "settling time much decreased compared with the open loop",
            f"motor speed settles (2 %) after {_f(f12['motor_speed_settling_2pct_s'])} / "
            f"{_f(f13['motor_speed_settling_2pct_s'])} / {_f(f14['motor_speed_settling_2pct_s'])} s "
            f"(open loop {_f(f7['motor_speed_settling_2pct_s'])} s); plate on the stop after "
            f"{_f(f12['swash_stop_reached_s'])} / {_f(f13['swash_stop_reached_s'])} / "
            f"{_f(f14['swash_stop_reached_s'])} s (open loop {_f(f7['swash_stop_reached_s'])} s)",
            verdict(
                _both(
                    max(f12["swash_stop_reached_s"], f13["swash_stop_reached_s"], f14["swash_stop_reached_s"])
                    < f7["swash_stop_reached_s"],
                    max(
                        f12["motor_speed_settling_2pct_s"],
                        f13["motor_speed_settling_2pct_s"],
                        f14["motor_speed_settling_2pct_s"],
                    )
                    < f7["motor_speed_settling_2pct_s"],
                )
            ),
            "the plate is faster (the PI's first output is Kp (10 - 0) = 50-100 V, 5-10x the open-loop 10 V), "
            "but the sharper flow step rings the hydraulic mode longer, so speed and pressure settle later",
        )
    )
    rows.append(
        (
            "12c/e-14c/e",
            "the inner loop makes motor speed and pressure oscillatory",
            f"speed overshoot {_f(f12['motor_speed_overshoot_pct'])} / {_f(f13['motor_speed_overshoot_pct'])} / "
            f"{_f(f14['motor_speed_overshoot_pct'])} % (open loop {_f(f7['motor_speed_overshoot_pct'])} %); pressure "
            f"swings {_f(f12['pressure_min_MPa'])} to {_f(f12['pressure_peak_MPa'])} MPa (Fig 12)",
            verdict(
                min(
                    f12["motor_speed_overshoot_pct"], f13["motor_speed_overshoot_pct"], f14["motor_speed_overshoot_pct"]
                )
                > f7["motor_speed_overshoot_pct"] + 5.0
            ),
            "the plate slams onto the stop within ms, a flow step that rings the hydraulic mode",
        )
    )
    rows.append(
        (
            "12d-14d",
            "a perfect response of the swashplate angle",
            f"angle settles (2 %) after {_f(f12['angle_settling_2pct_s'])} / {_f(f13['angle_settling_2pct_s'])} / "
            f"{_f(f14['angle_settling_2pct_s'])} s, on the stop (open loop {_f(f7['angle_settling_2pct_s'])} s)",
            verdict(
                max(f12["angle_settling_2pct_s"], f13["angle_settling_2pct_s"], f14["angle_settling_2pct_s"])
                < f7["angle_settling_2pct_s"]
            ),
            "it goes straight to the stop (its reference, 10 rad, is beyond it)",
        )
    )
    rows.append(
        (
            "12 vs 13",
            "a larger Kp gives more oscillatory motor speed and pressure",
            f"Kp=10: speed peak {_f(f12['motor_speed_peak_rad_s'])} rad/s, pressure peak "
            f"{_f(f12['pressure_peak_MPa'])} MPa; Kp=5: {_f(f13['motor_speed_peak_rad_s'])} rad/s, "
            f"{_f(f13['pressure_peak_MPa'])} MPa",
            verdict(
                f12["pressure_peak_MPa"] > f13["pressure_peak_MPa"]
                and f12["motor_speed_peak_rad_s"] > f13["motor_speed_peak_rad_s"]
            ),
            "a faster plate gives a sharper flow step; the difference is small because both gain sets "
            "drive the plate to the stop in a few ms",
        )
    )
    rows.append(
        (
            "12a, 14a",
            "the integral term drives the current without bound (KI > 0), the plate saturated",
            f"current slope over 5-10 s: {_f(f12['current_slope_5_10s_A_per_s'])} A/s (KI=1), "
            f"{_f(f14['current_slope_5_10s_A_per_s'])} A/s (KI=10), {_f(f13['current_slope_5_10s_A_per_s'])} "
            f"A/s (KI=0); current at 10 s {_f(f12['current_at_10s_A'])} / {_f(f14['current_at_10s_A'])} / "
            f"{_f(f13['current_at_10s_A'])} A",
            verdict(
                f12["current_slope_5_10s_A_per_s"] > 0.5
                and f14["current_slope_5_10s_A_per_s"] > 5.0
                and abs(f13["current_slope_5_10s_A_per_s"]) < 1e-3
            ),
            "the angle error stays at 10 - 0.2618 rad on the stop, so E = Kp e + KI e t grows by KI 9.74 V/s "
            f"and i = E/R by KI x {_f(c['windup_current_slope_per_unit_ki_A_per_s'])} A/s (no back-EMF on the "
            f"stop); KI = 0 holds {_f(f13['current_at_10s_A'])} A. Degree reading: the reference (10 deg) lies "
            f"inside the stop, the plate settles at {_f(dg['fig12_angle_final_deg'])} deg and the current slope is "
            f"{_f(dg['fig12_current_slope_5_10s_A_per_s'])} A/s: no wind-up, against the paper's text",
        )
    )
    f15, f16, f17, f18 = n["fig15"], n["fig16"], n["fig17"], n["fig18"]
    rows.append(
        (
            "15",
            "large noise and chattering in all responses, worst in the swashplate speed",
            f"over 5-10 s: motor speed std {_f(f15['motor_speed_tail']['std'])} rad/s at "
            f"{_f(f15['motor_speed_tail']['freq_hz'])} Hz (mean {_f(f15['motor_speed_mean_tail_rad_s'])} for a "
            f"set value of {_f(f15['speed_reference_rad_s'])}), swash speed std "
            f"{_f(f15['swash_speed_tail']['std'])} rad/s with {_f(f15['swash_speed_sign_changes_per_s'])} sign "
            f"changes/s, plate on a stop {_f(100 * f15['swash_angle_at_stop_fraction'])} % of the time",
            verdict(
                _both(
                    f15["swash_speed_sign_changes_per_s"] > 20.0,
                    f15["motor_speed_tail"]["std"] > 0.01 * f15["speed_reference_rad_s"],
                )
            ),
            "we get a sustained oscillation, not noise: the speed loop's Kp = 0.1 rad per rad/s gives a loop "
            f"gain of about 0.1 x Kp_flow/Dm = {_f(c['speed_loop_gain_rad'])} through the lightly damped hydraulic "
            "mode, so the cascade "
            "is unstable in the small and the stops bound a bang-bang limit cycle (same with the angle in "
            f"degrees: loop gain {_f(c['speed_loop_gain_deg'])}, motor speed std "
            f"{_f(dg['fig15_motor_speed_tail']['std'])} rad/s at {_f(dg['fig15_motor_speed_tail']['freq_hz'])} Hz, "
            f"plate on a stop {_f(100 * dg['fig15_swash_angle_at_stop_fraction'])} % of the time). "
            "It is chattering of a real kind, "
            "not the numerical sgn artefact",
        )
    )
    rows.append(
        (
            "15",
            "a great improvement in motor speed and pressure compared with the inner loop only",
            f"motor speed over 5-10 s: mean {_f(f15['motor_speed_mean_tail_rad_s'], 4)}, std "
            f"{_f(f15['motor_speed_tail']['std'])} rad/s for a set value of {_f(f15['speed_reference_rad_s'])} "
            f"(max {_f(f15['motor_speed_max_rad_s'])}); pressure std {_f(f15['pressure_tail_MPa']['std'])} MPa "
            f"(inner loop alone: the speed is uncontrolled, {_f(f13['motor_speed_peak_rad_s'])} rad/s peak)",
            verdict(
                abs(f15["motor_speed_mean_tail_rad_s"] - f15["speed_reference_rad_s"])
                < 0.02 * f15["speed_reference_rad_s"]
                and f15["motor_speed_tail"]["std"] < 0.05 * f15["speed_reference_rad_s"]
            ),
            "the paper's cascade limit-cycles in our model (above); see baselines/compare.py for a cascade "
            "that does improve speed and pressure (tuned gains, feedforward, anti-windup)",
        )
    )
    rows.append(
        (
            "16",
            "the outer loop makes the load changes appear in the swashplate angle",
            f"max angle change vs Fig 15 {_f(f16['max_angle_change_vs_fig15_deg'])} deg, first at "
            f"{_f(f16['first_angle_change_s'])} s (the load starts at 2 s)",
            verdict(f16["max_angle_change_vs_fig15_deg"] > 0.1 and f16["first_angle_change_s"] >= 2.0),
            "the speed error now reaches the plate; inside a limit cycle the 'change' is mostly a phase shift",
        )
    )
    rows.append(
        (
            "17",
            "pump speed 250 rad/s increases the fluctuations at steady state",
            f"motor speed std {_f(f17['motor_speed_tail']['std'])} vs {_f(f15['motor_speed_tail']['std'])} rad/s "
            f"(Fig 15), pressure std {_f(f17['pressure_tail_MPa']['std'])} vs "
            f"{_f(f15['pressure_tail_MPa']['std'])} MPa",
            verdict(
                # a fluctuation must exist (1e-3 of the set value, 1 kPa) before it can increase
                f17["motor_speed_tail"]["std"]
                > max(f15["motor_speed_tail"]["std"], 1e-3 * f15["speed_reference_rad_s"])
                and f17["pressure_tail_MPa"]["std"] > max(f15["pressure_tail_MPa"]["std"], 1e-3)
            ),
            f"a faster pump raises the flow gain Kp_flow (x {_f(c['flow_gain_ratio_250'])}) and so the loop gain and "
            "the limit cycle's "
            "flow amplitude",
        )
    )
    rows.append(
        (
            "18",
            "bulk modulus 5 GPa increases the frequency of the fluctuations (stiffer oil)",
            f"dominant frequency of the pressure {_f(f18['pressure_tail_MPa']['freq_hz'])} Hz vs "
            f"{_f(f15['pressure_tail_MPa']['freq_hz'])} Hz (Fig 15); swash speed std "
            f"{_f(f18['swash_speed_tail']['std'])} vs {_f(f15['swash_speed_tail']['std'])} rad/s",
            verdict(
                # a frequency is only defined for a fluctuation of at least 1 kPa in both runs
                min(f18["pressure_tail_MPa"]["std"], f15["pressure_tail_MPa"]["std"]) > 1e-3
                and f18["pressure_tail_MPa"]["freq_hz"] > f15["pressure_tail_MPa"]["freq_hz"]
            ),
            "the hydraulic mode sqrt(beta Dm^2/(Vt Jm)) scales with sqrt(beta): "
            f"{_f(c['hydraulic_natural_frequency_rad_s'])} -> {_f(c['hydraulic_natural_frequency_5GPa_rad_s'])} rad/s",
        )
    )
    return rows


def _write_doc(ns: dict[str, dict[str, Any]], ab: dict[str, Any], cascade_reference: float, command: str) -> None:
    """Write docs/PAPER_FIGURES.md from the numbers of every plant in :data:`PLANTS` and the ablation."""
    rows = {plant: _claims(n) for plant, n in ns.items()}
    plants = list(ns)
    first = rows[plants[0]]
    score = {plant: sum(r[3] == "reproduced" for r in rows[plant]) for plant in plants}
    partly = {plant: sum(r[3] == "partly" for r in rows[plant]) for plant in plants}
    best = max(plants, key=lambda k: (score[k], partly[k]))
    cas = {plant: ns[plant]["fig15"] for plant in plants}
    lines = [
        "# The paper's figures, regenerated under three readings of its plant",
        "",
        "Generated by `" + command + "` (hydro_gym " + hydro_gym.__version__ + "); do not edit by hand. Every number",
        "below is extracted by that script from the simulation (also in `docs/figures/paper_figures.json`,",
        "keyed by plant).",
        "",
        "The paper's text (eqs 26-30), its Table 1 and its Appendix II listing disagree (`docs/MODEL.md`,",
        '"Discrepancies"). Every figure is simulated under three plants, all with eqs (9)-(10) as printed:',
        "",
        "* **(a) default**: `PlantParams(odd_reversal=False)`, the text's equations with the listing's values",
        "  (`B_d = 1.43e-3` N m s/rad), Karnopp stick-slip and an inelastic stop: the benchmark's plant;",
        "* **(b) Table 1's B_d**: the same with `motor_viscous_nm_s_per_rad=1.43`, Table 1's DC-motor damping;",
        '* **(c) listing**: `PlantParams(model="listing")`, the Appendix II s-function as printed (`S2` damps',
        "  the swashplate speed, flow linear in the angle, the motor's Coulomb friction on the swashplate,",
        "  explicit `sgn`, a stop decided by the current's sign; `docs/MODEL.md`, \"The listing's model\"). Its",
        "  swashplate speed is plotted as the s-function's output (0 while the plate is held on the stop,",
        "  as its `flag==3` returns); its speed state winds up there (Fig 7: "
        + (
            f"{_f(ns['listing']['fig07']['swash_speed_state_at_10s'])} rad/s at 10 s, held on the stop since "
            f"{_f(ns['listing']['fig07']['swash_stop_reached_s'])} s)."
            if "listing" in ns
            else "n/a)."
        ),
        "",
        "Setup (the paper's): 10 s, no voltage limit and no current limit, Fig 9's load profile (+5 N m",
        "from 2 to 3 s, -5 N m from 6 to 7 s) for Figs 8 and 16, pump speed 250 rad/s for Fig 17, bulk",
        "modulus 5 GPa for Fig 18; the controllers of `baselines/paper.py` at a 1 ms control period.",
        "",
        "Choices where the paper is silent (see `baselines/paper.py`):",
        "",
        "* the angle error is in **radians** (the listing's unit; the degree reading was tried too and is",
        "  reported under Figs 12a and 15 of the default plant);",
        "* the inner loop alone (Figs 12-14) tracks the paper's step of height 10, read as **10 rad**, beyond",
        "  the 15 deg stop, which is what lets its integral wind up as the paper describes;",
        f"* in the cascade the speed PID's output is the angle reference [rad], the inner gains are Fig 13's "
        f"**Kp={CASCADE_INNER_GAINS[0]:g}, KI={CASCADE_INNER_GAINS[1]:g}** (the outer loop has the integral action),",
        f"  and the speed set value is the step of height 10, read as **{cascade_reference:g} rad/s**.",
        "",
        "Panels, with the paper's lettering: (a) DC-motor current, (b) swashplate speed, (c) hydraulic-motor",
        "speed, (d) swashplate angle, (e) pump pressure.",
        "",
        "## Claims: the verdict under each plant",
        "",
        "| Fig | The paper says | " + " | ".join(PLANT_LABELS[p] for p in plants) + " |",
        "|---|---|" + "---|" * len(plants),
    ]
    for k, row in enumerate(first):
        cells = [f"**{rows[p][k][3]}**" for p in plants]
        lines.append(f"| {row[0]} | {row[1]} | " + " | ".join(cells) + " |")
    lines += [
        "| | **reproduced / partly** | "
        + " | ".join(f"**{score[p]} / {partly[p]}** of {len(first)}" for p in plants)
        + " |",
        "",
        f"**Which plant reproduces the paper best:** {PLANT_LABELS[best]}, with {score[best]} of {len(first)} claims",
        f"reproduced and {partly[best]} partly. The paper's cascade (Fig 15) under each plant, motor speed over",
        "5-10 s for the set value "
        + f"{cascade_reference:g} rad/s: "
        + "; ".join(
            f"{PLANT_LABELS[p].split(':')[0]} mean {_f(cas[p]['motor_speed_mean_tail_rad_s'], 4)}, std "
            f"{_f(cas[p]['motor_speed_tail']['std'])}, max {_f(cas[p]['motor_speed_max_rad_s'])} rad/s"
            for p in plants
        )
        + ".",
        "Why, from the variants of `ablation()` (numbers in the JSON under `ablation`): the open loop's slowness",
        "comes from the listing putting the motor's Coulomb friction on the swashplate: `-(sgn(w_sw) + sgn(w_m)) Tsc`",
        f"with `Tsc` = {_f(ab['tsc_nm'])} N m: with both speeds positive `2 Tsc` exceeds the DC motor's torque at",
        f"10 V on the stop (`Kt E/R` = {_f(ab['motor_torque_10v_nm'])} N m), so once the motor turns the plate creeps",
        "(and chatters) until the pressure torque `Kp1 P` frees it: Fig 7's stop is reached after "
        f"{_f(ab['listing']['fig07_stop_reached_s'])} s,",
        f"{_f(ab['listing_without_tmc']['fig07_stop_reached_s'])} s without `Tmc`, "
        f"{_f(ns[plants[0]]['fig07']['swash_stop_reached_s'])} s under (a). The cascade's stability comes from the",
        "listing's damping row: the equations with `B_d + B_sw = S2` = 2.36 N m s/rad give Fig 15 a motor speed std of "
        f"{_f(ab['equations_with_s2_damping']['fig15_motor_speed_std'])}",
        f"(max {_f(ab['equations_with_s2_damping']['fig15_motor_speed_max'])}) rad/s, the listing without `Tmc` "
        f"{_f(ab['listing_without_tmc']['fig15_motor_speed_std'])} rad/s; Table 1's `B_d` (B = 1.71) is",
        "almost as heavy and nearly as stable, the listing's values (B = 0.28) limit-cycle.",
        'What no plant reproduces is Fig 15\'s "large noise and chattering" *together with* the improvement: under',
        "the equations the cascade limit-cycles (noise, no improvement); under the listing it settles (improvement,",
        "no noise at a 1 ms control period with RK4; the paper's chattering is most likely its variable-step",
        "solver against the explicit `sgn` and the current-decided stop).",
        "",
    ]
    for p in plants:
        lines += [f"## Details: {PLANT_LABELS[p]}", ""]
        if p == plants[0]:
            lines += ["| Fig | The paper says | Our model gives | Verdict | Why |", "|---|---|---|---|---|"]
            for row in rows[p]:
                fig, claim, ours, verdict, why = (cell.replace("|", "\\|") for cell in row)
                lines.append(f"| {fig} | {claim} | {ours} | **{verdict}** | {why} |")
        else:
            lines += [
                "(The *why* of the default plant's table applies where the verdicts agree; the numbers:)",
                "",
                "| Fig | The paper says | This plant gives | Verdict |",
                "|---|---|---|---|",
            ]
            for row in rows[p]:
                fig, claim, ours, verdict, _ = (cell.replace("|", "\\|") for cell in row)
                lines.append(f"| {fig} | {claim} | {ours} | **{verdict}** |")
        lines.append("")
    lines += ["## Figures", "", "Columns: " + "; ".join(PLANT_LABELS[p] for p in plants) + ".", ""]
    for key, title in TITLES.items():
        lines += [f"### {title.format(*CASCADE_INNER_GAINS)}", "", f"![{key}](figures/{key}.png)", ""]
    lines += [
        "## Reading the differences",
        "",
        "* **Chattering (Figs 7b, 15).** In the paper it comes from integrating `sgn(w)` Coulomb friction",
        "  explicitly: the speed crosses zero every step. The default plant uses Karnopp stick-slip, so",
        "  its open-loop plate never chatters, and its cascade's oscillation in Figs 15-18 is a genuine",
        "  limit cycle of the closed loop, not this artefact. The listing's model keeps the explicit `sgn`;",
        "  it chatters while its plate creeps to the stop (Fig 7b, as in the paper), and where the plate",
        "  is held by friction off the stop its sampled speed reads a small RK4 offset (`docs/MODEL.md`).",
        "* **Speed of the open-loop response (Fig 7).** With the equations the plate reaches the stop in",
        "  tens of milliseconds ((a), (b)); the paper's plots settle in about a second, which the listing's",
        "  `S2` damping reproduces ((c)).",
        "* **The listing's stop** decides saturation by the sign of the current and lets the speed state wind",
        "  up against the stop (`docs/MODEL.md`, discrepancy 4); the default's is an inelastic stop decided by",
        "  the net torque. All three hold the plate on the stop in Figs 7-8 and 12-14.",
        "",
        "## A cascade that works",
        "",
        "`python -m baselines.compare --plot docs/figures/compare_80.png` runs the paper's cascade and the tuned",
        "cascade of `baselines/pid.py` (gains from `python -m baselines.tune`) through `HydroSpeed-v0` at 24 V,",
        "3 A and 5 ms and prints the metrics table (ITAE, overshoot, settling, load dip, effort).",
        "",
        "![compare](figures/compare_80.png)",
        "",
    ]
    DOC.write_text("\n".join(lines))


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, float) and math.isnan(x):
        return None
    return x


def ablation(cascade_reference: float = PAPER_STEP) -> dict[str, dict[str, float]]:
    """Which of the listing's differences does what: Fig 7's stop time and Fig 15's motor speed per variant.

    Variants: the listing; the listing without the motor's Coulomb friction (``Tmc = 0``: its
    ``sgn(w_m) Tmc`` on the swashplate removed); the equations with ``B_d + B_sw = S2`` (only the
    listing's damping).
    """
    variants = {
        "listing": PLANTS["listing"],
        "listing_without_tmc": replace(PLANTS["listing"], motor_friction_nm=0.0),
        "equations_with_s2_damping": replace(
            _EQUATIONS,
            motor_viscous_nm_s_per_rad=_EQUATIONS.barrel_torque_s2_nm_per_rad - _EQUATIONS.swash_viscous_nm_s_per_rad,
        ),
    }
    out = {}
    for name, params in variants.items():
        r = _run(OpenLoop(PAPER_STEP, dt=DT, max_voltage=MAX_VOLTAGE), params)
        i_stop = int(np.argmax(r["swash_angle"] >= params.swash_stop_rad - 1e-12))
        c = _run(PaperCascade(dt=DT, max_voltage=MAX_VOLTAGE), params, cascade_reference)
        tail = _tail(c, "motor_speed")
        out[name] = {
            "fig07_stop_reached_s": float(r["time"][i_stop]),
            "fig15_motor_speed_mean": float(tail.mean()),
            "fig15_motor_speed_std": float(tail.std()),
            "fig15_motor_speed_max": float(np.max(c["motor_speed"])),
        }
    return out


def cascade_table(cascade_reference: float = PAPER_STEP) -> dict[str, dict[str, float]]:
    """The paper's cascade (Fig 15) under each plant: motor speed mean, std (5-10 s) and max [rad/s]."""
    out = {}
    for plant, params in PLANTS.items():
        r = _run(PaperCascade(dt=DT, max_voltage=MAX_VOLTAGE), params, cascade_reference)
        tail = _tail(r, "motor_speed")
        out[plant] = {"mean": float(tail.mean()), "std": float(tail.std()), "max": float(np.max(r["motor_speed"]))}
    return out


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Command line: simulate, plot, print the numbers, write the doc."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cascade-reference", type=float, default=PAPER_STEP, help="speed set value of Figs 15-18 [rad/s]")
    ap.add_argument("--out", type=Path, default=FIG_DIR)
    ap.add_argument("--no-doc", action="store_true", help="do not rewrite docs/PAPER_FIGURES.md")
    ap.add_argument(
        "--cascade-table", action="store_true", help="print only Fig 15's motor speed under each plant (no files)"
    )
    args = ap.parse_args(argv)
    if args.cascade_table:
        table = cascade_table(args.cascade_reference)
        print(f"Paper's cascade, set value {args.cascade_reference:g} rad/s, motor speed over 5-10 s [rad/s]")
        print("| plant | mean | std | max |\n|---|---|---|---|")
        for plant, v in table.items():
            print(f"| {PLANT_LABELS[plant]} | {v['mean']:.4g} | {v['std']:.3g} | {v['max']:.4g} |")
        return {"cascade_table": table}
    args.out.mkdir(parents=True, exist_ok=True)
    runs: dict[str, dict[str, dict]] = {}
    numbers: dict[str, dict[str, Any]] = {}
    for plant, params in PLANTS.items():
        runs[plant], numbers[plant] = run_figures(args.cascade_reference, params)
    for key, title in TITLES.items():
        _plot(
            {plant: runs[plant][key] for plant in PLANTS}, args.out / f"{key}.png", title.format(*CASCADE_INNER_GAINS)
        )
    ab: dict[str, Any] = {
        **ablation(args.cascade_reference),
        "motor_torque_10v_nm": PLANTS["listing"].torque_constant_nm_per_a
        * PAPER_STEP
        / PLANTS["listing"].resistance_ohm,
        "tsc_nm": PLANTS["listing"].shaft_coulomb + PLANTS["listing"].motor_friction_nm,
    }
    meta = {"plants": {plant: params.to_dict() for plant, params in PLANTS.items()}, "ablation": ab}
    (args.out / "paper_figures.json").write_text(json.dumps(_jsonable({**meta, **numbers}), indent=2) + "\n")
    for plant in PLANTS:
        print(f"=== {PLANT_LABELS[plant]}")
        for key, vals in numbers[plant].items():
            print(f"{key}:")
            for k, v in vals.items():
                print(f"  {k}: {v}")
    print()
    for plant in PLANTS:
        print(f"=== {PLANT_LABELS[plant]}")
        for fig, claim, ours, verdict, _why in _claims(numbers[plant]):
            print(f"[{verdict:>14s}] Fig {fig}: {claim}\n                 ours: {ours}")
    if not args.no_doc:
        cmd = "python -m baselines.paper_figures"
        if args.cascade_reference != PAPER_STEP:
            cmd += f" --cascade-reference {args.cascade_reference:g}"
        _write_doc(numbers, ab, args.cascade_reference, cmd)
        print(f"wrote {DOC}")
    print(f"wrote {len(TITLES)} figures to {args.out}")
    return numbers


if __name__ == "__main__":
    main()

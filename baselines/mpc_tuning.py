"""The sampled MPC's tuning: :class:`MPCConfig` (candidate families, cost weights, robust scoring) and the
variants' departures from it (:data:`VARIANT_TUNING`, :func:`default_tuning`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["MPCConfig", "VARIANT_TUNING", "default_tuning"]


@dataclass(frozen=True)
class MPCConfig:
    """Tuning of :class:`SampledMPC` (the plant limits and period come from the TaskConfig)."""

    horizon: int = 30  # control steps (30 x 5 ms = 0.15 s)
    bang_steps: tuple[int, ...] = (1, 2, 3, 4, 6, 8)  # full-stroke burst lengths [steps]
    brake_steps: tuple[int, ...] = (0, 1, 2)  # full reverse steps after a burst
    pulse_amplitudes: tuple[float, ...] = tuple(np.geomspace(0.3, 10.0, 14).tolist())  # V beyond the hold
    two_step_pulse_max: float = 3.0  # V; two-step pulses only up to this amplitude
    law_gains: tuple[float, ...] = (100.0, 250.0)  # angle-law gains [V/rad]
    flat_rise_s: tuple[float, ...] = (0.015, 0.02, 0.025, 0.03, 0.04, 0.055, 0.075)  # flat-trajectory rise times
    flat_lead_s: tuple[float, ...] = (0.0, 0.005, 0.01, 0.015)  # the angle target leads the speed trajectory [s]
    ramp_steps: tuple[int, ...] = (2, 3, 4, 6, 8, 11, 15, 20)  # target-ramp durations [steps]
    ramp_overshoot: tuple[float, ...] = (0.01, 0.03)  # rad beyond the reference angle
    ramp_overshoot_steps: tuple[int, ...] = (2, 4, 6, 8)
    friction_comp_rad: float = 1e-3  # angle error at which the law's Coulomb compensation is full
    law_damping_s: float = 0.004  # derivative time of the angle law [s]
    terminal_weight_steps: float = 400.0  # the steady error after the horizon counts this many steps ...
    terminal_window_s: float = 0.2  # ... within this time of a reference change; after it (a disturbance) ...
    late_terminal_weight_steps: float = 60.0  # ... this many (a fresh load estimate makes the target angle uncertain)
    settled_terminal_weight_steps: float = 1500.0  # the same for a settled plant (within fine_band, plate at rest)
    terminal_ring_steps: float = 10.0  # the pressure/inertia mode's final amplitude counts this many steps
    time_weight_floor_s: float = 0.2  # errors weigh max(t, floor): ITAE's time weight, floored
    overshoot_weight: float = 10.0  # extra weight of overshoot over |e|
    overshoot_sq_weight: float = 5.0  # weight of overshoot^2 [per rad/s], against tall peaks
    swash_speed_weight: float = 2.0  # terminal |w_sw| [per rad/s], in rad/s of speed error
    action_change_weight: float = 0.02  # per (delta action)^2, in rad/s of speed error
    posicast_shares: tuple[float, ...] = (0.5,)  # share of the angle step taken at once
    posicast_steps: tuple[int, ...] = (2, 3, 4, 5, 6, 7, 8, 9, 10)  # delay of the rest [steps]
    coast_levels: tuple[float, ...] = (24.0, 12.0)  # V toward the reference: bursts followed by holding (coasting)
    coast_steps: tuple[int, ...] = (1, 2, 3, 4, 6)
    coast_brake_level: float = 24.0  # V of the braking steps after a coasting burst
    robust_z: float = 1.0  # while the pump speed is uncertain, score plans at the estimate -+ z sd (0: off)
    robust_sd: float = 2.0  # rad/s: pump-speed sd above which a plant is scored robustly
    robust_jump_z: float = 1.0  # the spread is also at least this times the recent jump of the estimate (0: off)
    robust_jump_decay: float = 0.5  # per decision: the memory of the estimate's last jump
    # without declared noise, the jump's spread only until the plant first settles after an approach in its episode: a
    # jump after that is the plant changing (a prime mover that sags under a load and recovers), not an identification
    # finding its way
    robust_jump_until_settled: bool = True
    robust_still_share: float = 0.1  # until the motor covers this share of the step, spread >= half the box
    robust_known_spread: float = 0.0  # rad/s: a known pump speed's first moves scored robust to -+ this (0: off)
    robust_box_margin: float | None = 0.0  # hypotheses within the pump-speed box widened by this share (None: anywhere)
    model_substeps: int | None = None  # RK4 sub-steps of the prediction model (None: the env's)
    settled_ramp_steps: tuple[int, ...] = (2, 4, 8, 15)  # target ramps of the settled set [steps]
    settled_pulse_min: float = 1.1  # V: one-step pulses of the settled set from this amplitude
    fine_band: float = 0.5  # rad/s: within this of the reference, with the plate at rest, search doublets (0: never)
    doublet_amplitudes: tuple[float, ...] = (1.6, 2.0, 2.6, 3.4)  # V beyond the hold, first step
    doublet_ratios: tuple[float, ...] = (0.8, 0.95, 1.1)  # counter-pulse / pulse
    peak_overshoot_weight: float = 2000.0  # per rad/s by which a plan raises the episode's overshoot peak
    peak_tolerance: float = 0.005  # share of |reference|: overshoot up to this is free of the peak term
    lazy_skips: int = 9  # settled plants that held: at most this many decisions in a row hold without a search
    lazy_speed_tol: float = 1e-3  # rad/s: ... while the speed stays within this of where the last search held it
    preview_friction_lead_s_per_rad: float = 100.0  # known moving reference: Coulomb compensation full at 0.01 rad/s
    preview_terminal_weight_steps: float = 2.0  # known moving reference: the final angle's error counts this many
    preview_lead_gain_scale: float = 0.1  # the led plans' law gains, times the templates'
    preview_jump: float = 1.0  # rad/s per step: a known reference moving more than this in one step jumps (a step)
    # declared sensor noise or quantum only (cfg.conditions): a settled plant holds one voltage instead of
    # re-deciding on the estimate's wander, until the mean of the raw speed measurements since says it is off
    noise_hold: bool = True  # hold a settled plant's voltage under declared sensor noise (False: re-decide each step)
    noise_hold_band: float = 0.5  # rad/s: a plant whose estimate is within this of the set value, plate at rest ...
    noise_hold_swash_sd: float = 2.0  # ... its plate's estimated speed within this many of that estimate's sd ...
    noise_hold_entry_steps: int = 1  # ... for this many decisions, its plan's first step the law, starts to hold
    noise_break_band: float = 3.0  # rad/s: a held plant whose estimate leaves the set value by this searches again
    noise_drift_z: float = 2.0  # ... or whose mean measured speed since is off by this many of the mean's sd ...
    noise_drift_steps: int = 100  # ... (the mean over the hold's first this many measurements, then exponential) ...
    noise_drift_floor: float = 0.1  # ... and by at least this [rad/s]
    # the state estimator's process noise on the plants that do not hold a voltage, times baselines.estimator's
    # PROCESS_STD (declared noise only; a held plant's plate is stuck and the filter keeps 1x): the MPC's pulses drive
    # the hydraulic mode hard, and its one-step model error there is far above a gentle loop's. At 1x the filter
    # trusted its model through the transient and lagged the ringing speed by up to 20 rad/s (the oracle, with the
    # true plant). On 40 noisy design plants (adaptive; ITAE / overshoot % / rms_error_settled / limit cycles):
    # 1x 0.83 / 18.9 / 1.12 / 5 %; 10x on every plant 0.50 / 6.5 / 0.74 / 2.5 % (7x 0.64 / 8.2 / 0.99, 12x 0.62 / 8.8 /
    # 0.93); 10x on the plants that do not hold 0.52 / 8.6 / 0.86 / 0 %, with fewer limit cycles on untested sensors
    # (docs/ESTIMATOR.md, "The MPC's filter")
    estimator_process_scale: float = 10.0


#: Per-variant departures from :class:`MPCConfig`'s defaults (chosen on the design plants, docs/MPC.md):
#: the oracle takes a heavier peak term, and scores its first moves (before the motor has covered a tenth
#: of the step) robust to a -+25 rad/s pump-speed error it does not have: the cost's short horizon
#: otherwise buys fast, ringing rises (design plants: ITAE 0.0226 -> 0.0214, worst overshoot 5.2 -> 3.4 %).
VARIANT_TUNING: dict[str, dict[str, Any]] = {"oracle": {"peak_overshoot_weight": 3000.0, "robust_known_spread": 25.0}}


def default_tuning(variant: str) -> MPCConfig:
    """The default :class:`MPCConfig` of a variant (``MPCConfig()`` plus :data:`VARIANT_TUNING`)."""
    return MPCConfig(**VARIANT_TUNING.get(variant, {}))

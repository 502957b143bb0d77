"""Episode draws of HydroSpeed-v0: plants, references, load pulses, starting states, reset options.

:func:`draw_episodes` turns uniform draws from the env's ``np_random`` into per-episode plants
(pump speed, bulk modulus), references, load pulses and starting states, and applies the
``reset(options=...)`` overrides. Every episode consumes the same 16 numbers whatever the
options, so episode k of a batch sees the same numbers as a batch of one seeded alike.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from hydro_gym.conditions import episode_keys
from hydro_gym.dynamics import State, coefficient_rows
from hydro_gym.envs.config import TaskConfig, check_finite
from hydro_gym.envs.spec import (
    ANGLE_SCALE,
    CURRENT_SCALE,
    OBS_BOUND,
    PRESSURE_SCALE,
    SPEED_SCALE,
    STATE_SIGNALS,
    SWASH_SPEED_SCALE,
)
from hydro_gym.equilibrium import operating_point

__all__ = ["Episodes", "RESET_OPTIONS", "draw_episodes", "Profile", "MOTION_STEPS", "MOTION_RAMP", "MOTION_SINE"]

FloatArray = npt.NDArray[np.float64]
Profile = Callable[[float], float]

#: Keys accepted by ``reset(options=...)``.
RESET_OPTIONS = ("reference", "load_torque", "initial_state", "pump_speed", "bulk_modulus")

# Columns of the uniform draw matrix: every episode consumes exactly _N_DRAWS numbers, whatever
# the options, so episode k of a batch sees the same numbers as a batch of one seeded alike.
_D_PUMP, _D_BETA, _D_REF, _D_REF_SIGN, _D_MOVING, _D_W0, _D_W0_SIGN = range(7)
_D_CHANGE, _D_T_CHANGE, _D_REF2, _D_REF2_SIGN = range(7, 11)
_D_LOAD, _D_LOAD_MAG, _D_LOAD_SIGN, _D_T_ON, _D_WIDTH = range(11, 16)
_N_DRAWS = 16
# Drawn only when the task asks for moving references (so every other task draws exactly the 16 numbers it always
# drew): the reference's motion (moving?, ramp or sine, the ramp's duration, the sine's amplitude, frequency and
# phase). Column 16 is drawn and not used: it held the barrel torque of an experiment that lost (docs/HISTORY.md,
# "Moving set values and a drawn barrel torque"), and the shipped agents trained on this layout.
_D_MOTION, _D_MOTION_KIND, _D_RAMP_T, _D_SINE_AMP, _D_SINE_FREQ, _D_SINE_PHASE = range(17, 23)
_N_DRAWS_EXTENDED = 23

#: Kinds of reference motion (``Episodes.motion``): the drawn steps, a ramp, a sine.
MOTION_STEPS, MOTION_RAMP, MOTION_SINE = 0, 1, 2
# A ramp from the starting speed to the reference lasts U(0.2, 1.5) s; a sine's amplitude is U(0.05, 0.4) of
# the largest reference, its frequency U(0.1, 1) Hz, its centre the drawn reference kept so that the sine stays
# within [0, high] of ``reference_range`` in magnitude, on the reference's side of zero.
_RAMP_SECONDS = (0.2, 1.5)
_SINE_AMP_FRACTION = (0.05, 0.4)
_SINE_FREQ_HZ = (0.1, 1.0)

# Load pulses are shaped like the paper's Fig 9 (a rectangular +-5 N m pulse lasting a tenth of
# the run): magnitude, start and width as fractions of max_load_torque and episode_seconds.
_LOAD_MAG_FRACTION = (0.2, 1.0)
_LOAD_START_FRACTION = (0.2, 0.6)
_LOAD_WIDTH_FRACTION = (0.1, 0.3)
_CHANGE_TIME_FRACTION = (0.3, 0.7)


@dataclass
class Episodes:
    """Per-episode draws for a batch of ``n`` episodes (SI units)."""

    pump_speed: FloatArray  # rad/s
    bulk_modulus: FloatArray  # Pa
    ref0: FloatArray  # rad/s, reference before the change
    ref1: FloatArray  # rad/s, reference after the change
    t_change: FloatArray  # s, inf: no change
    load_amp: FloatArray  # N m, pulse height (0: no pulse)
    t_on: FloatArray  # s
    t_off: FloatArray  # s
    x0: FloatArray  # (n, 5) initial state
    prev_action: FloatArray  # normalised action that holds x0 (0 from rest)
    reference_fn: Profile | None  # a callable reference for all n episodes, overrides ref0/ref1
    load_fn: Profile | None  # a callable load for all n episodes, overrides the pulse
    rows: FloatArray  # (n, N_COEF) kernel coefficients of each episode's plant
    key: npt.NDArray[np.uint64] | None = None  # the conditions' per-episode key (None: no conditions)
    motion: npt.NDArray[np.int8] | None = None  # MOTION_* per episode (None: steps only)
    ramp_from: FloatArray | None = None  # rad/s, a ramp's start (the starting speed)
    ramp_seconds: FloatArray | None = None  # s, a ramp's duration
    sine_amp: FloatArray | None = None  # rad/s, a sine's amplitude about ref0
    sine_omega: FloatArray | None = None  # rad/s, a sine's angular frequency
    sine_phase: FloatArray | None = None  # rad


def _as_profile(name: str, value: Any) -> tuple[float | None, Profile | None]:
    """A constant or callable option; callables are checked at t = 0."""
    if callable(value):
        v0 = value(0.0)
        check_finite(f"options[{name!r}](0.0)", v0)
        return None, value
    return check_finite(f"options[{name!r}]", value), None


def draw_episodes(rng: np.random.Generator, cfg: TaskConfig, n: int, options: Mapping[str, Any] | None) -> Episodes:
    """Draw ``n`` episodes from ``rng`` and apply the ``reset`` options (which win over draws).

    Draws (each episode consumes the same 16 uniform numbers, whatever is used):

    * pump speed and bulk modulus uniform over their ranges (or fixed, or nominal without
      domain randomisation);
    * reference magnitude uniform over ``reference_range`` with a random sign;
    * with ``moving_start_prob`` a settled start at a random signed speed from the same range;
    * with ``reference_change_prob`` a new reference (random magnitude and sign) at a time
      uniform in [0.3, 0.7] of the episode;
    * with ``moving_reference_prob`` (default 0) a moving reference instead of the steps: half of them a ramp
      from the starting speed to the drawn reference over U(0.2, 1.5) s, half a sine about it (amplitude
      U(0.05, 0.4) of the largest reference, frequency U(0.1, 1) Hz, random phase);
    * with ``load_prob`` a rectangular load pulse (paper Fig 9) of random sign, magnitude
      uniform in [0.2, 1] ``max_load_torque``, start in [0.2, 0.6] and width in [0.1, 0.3] of
      the episode.

    A task with moving references consumes 23 numbers per episode (the 16, then 7).
    """
    if options is not None and not isinstance(options, Mapping):
        raise TypeError(
            f"reset options must be a mapping (dict) of {list(RESET_OPTIONS)}, got {type(options).__name__}"
        )
    opts = dict(options or {})
    unknown = sorted(set(opts) - set(RESET_OPTIONS))
    if unknown:
        raise ValueError(f"unknown reset option(s) {unknown}; known: {list(RESET_OPTIONS)}")
    u = rng.random((n, _N_DRAWS_EXTENDED if cfg.moving_reference_prob > 0.0 else _N_DRAWS))
    base = cfg.base_params
    T = cfg.episode_seconds

    def span(col: int, lo: float, hi: float) -> FloatArray:
        return _span(u, col, lo, hi)

    def sign(col: int) -> FloatArray:
        return np.where(u[:, col] < 0.5, -1.0, 1.0)

    def fixed_or_drawn(key: str, fixed: float | None, rng_range: tuple[float, float], nominal: float, col: int):
        if key in opts:
            return np.full(n, check_finite(f"options[{key!r}]", opts[key], positive=True))
        if fixed is not None:
            return np.full(n, fixed)
        if cfg.domain_randomization:
            return span(col, *rng_range)
        return np.full(n, nominal)

    pump = fixed_or_drawn("pump_speed", cfg.pump_speed, cfg.pump_speed_range, base.pump_speed_rad_s, _D_PUMP)
    beta = fixed_or_drawn("bulk_modulus", cfg.bulk_modulus, cfg.bulk_modulus_range, base.bulk_modulus_pa, _D_BETA)

    r_lo, r_hi = cfg.reference_range
    ref0 = sign(_D_REF_SIGN) * span(_D_REF, r_lo, r_hi)
    change = u[:, _D_CHANGE] < cfg.reference_change_prob
    ref1 = np.where(change, sign(_D_REF2_SIGN) * span(_D_REF2, r_lo, r_hi), ref0)
    t_change = np.where(change, span(_D_T_CHANGE, *(f * T for f in _CHANGE_TIME_FRACTION)), np.inf)
    reference_fn: Profile | None = None
    if "reference" in opts:
        const, fn = _as_profile("reference", opts["reference"])
        if fn is None:
            ref0 = ref1 = np.full(n, const)
            t_change = np.full(n, np.inf)
        else:
            reference_fn = fn

    pulse = u[:, _D_LOAD] < float(cfg.load_prob or 0.0)  # resolved by TaskConfig: never None here
    load_amp = np.where(
        pulse, sign(_D_LOAD_SIGN) * span(_D_LOAD_MAG, *(f * cfg.max_load_torque for f in _LOAD_MAG_FRACTION)), 0.0
    )
    t_on = np.where(pulse, span(_D_T_ON, *(f * T for f in _LOAD_START_FRACTION)), np.inf)
    t_off = t_on + span(_D_WIDTH, *(f * T for f in _LOAD_WIDTH_FRACTION))
    load_fn: Profile | None = None
    load0 = np.where(t_on <= 0.0, load_amp, 0.0)
    if "load_torque" in opts:
        const, fn = _as_profile("load_torque", opts["load_torque"])
        if fn is None:
            load_amp = np.full(n, const)
            t_on = np.full(n, -np.inf)
            t_off = np.full(n, np.inf)
            load0 = load_amp
        else:
            load_fn = fn
            load0 = np.full(n, float(fn(0.0)))

    rows = coefficient_rows(base, pump, beta)
    if "initial_state" in opts:
        x0 = np.array(opts["initial_state"], dtype=np.float64)
        if x0.shape != (State.SIZE,) or not np.all(np.isfinite(x0)):
            raise ValueError(
                "options['initial_state'] must be 5 finite SI values [i, w_sw, theta, P, w_m], "
                f"got {opts['initial_state']!r}"
            )
        _check_initial_state(x0, base.swash_stop_rad)
        x0 = np.repeat(x0[None, :], n, axis=0)
        prev_action = np.zeros(n)
    else:
        moving = u[:, _D_MOVING] < cfg.moving_start_prob
        w0 = np.where(moving, sign(_D_W0_SIGN) * span(_D_W0, r_lo, r_hi), 0.0)
        x0, e0 = operating_point(rows, w0, load0)
        prev_action = np.clip(e0 / cfg.max_voltage, -1.0, 1.0)
    key = episode_keys(u) if cfg.conditions.active else None
    ep = Episodes(
        pump, beta, ref0, ref1, t_change, load_amp, t_on, t_off, x0, prev_action, reference_fn, load_fn, rows, key
    )
    if cfg.moving_reference_prob > 0.0 and "reference" not in opts:
        _draw_motion(ep, u, cfg)
    return ep


def _span(u: FloatArray, col: int, lo: float, hi: float) -> FloatArray:
    """Column ``col`` of the uniform draws ``u`` mapped onto ``[lo, hi]``."""
    return lo + (hi - lo) * u[:, col]


def _draw_motion(ep: Episodes, u: FloatArray, cfg: TaskConfig) -> None:
    """Turn the episodes drawn moving into ramps and sines (their step change dropped); see :func:`draw_episodes`."""
    moving = u[:, _D_MOTION] < cfg.moving_reference_prob
    kind = np.where(moving, np.where(u[:, _D_MOTION_KIND] < 0.5, MOTION_RAMP, MOTION_SINE), MOTION_STEPS)
    r_hi = cfg.reference_range[1]
    amp = _span(u, _D_SINE_AMP, *(f * r_hi for f in _SINE_AMP_FRACTION))
    centre = np.sign(ep.ref0) * np.clip(np.abs(ep.ref0), amp, np.maximum(amp, r_hi - amp))
    sine = kind == MOTION_SINE
    ep.ref0 = np.where(sine, centre, ep.ref0)
    ep.ref1 = np.where(moving, ep.ref0, ep.ref1)
    ep.t_change = np.where(moving, np.inf, ep.t_change)
    ep.motion = kind.astype(np.int8)
    ep.ramp_from = ep.x0[:, State.MOTOR_SPEED].copy()
    ep.ramp_seconds = np.where(kind == MOTION_RAMP, _span(u, _D_RAMP_T, *_RAMP_SECONDS), 1.0)
    ep.sine_amp = np.where(sine, amp, 0.0)
    ep.sine_omega = 2.0 * np.pi * _span(u, _D_SINE_FREQ, *_SINE_FREQ_HZ)
    ep.sine_phase = 2.0 * np.pi * u[:, _D_SINE_PHASE]


#: The observation box of each state signal [SI]: beyond it the observation clips and says nothing more.
_STATE_BOX = {
    "current": (OBS_BOUND * CURRENT_SCALE, "A"),
    "swash_speed": (OBS_BOUND * SWASH_SPEED_SCALE, "rad/s"),
    "swash_angle": (OBS_BOUND * ANGLE_SCALE, "rad"),
    "pressure": (OBS_BOUND * PRESSURE_SCALE, "Pa"),
    "motor_speed": (OBS_BOUND * SPEED_SCALE, "rad/s"),
}


def _check_initial_state(x0: FloatArray, stop: float) -> None:
    """``ValueError`` naming the signal of ``initial_state`` beyond the swashplate stop or the observation box."""
    angle = float(x0[State.SWASH_ANGLE])
    if abs(angle) > stop:
        raise ValueError(
            f"options['initial_state'] swash_angle = {angle!r} rad is beyond the swashplate stop +-{stop:.6g} rad"
        )
    for k, name in enumerate(STATE_SIGNALS):
        bound, unit = _STATE_BOX[name]
        if abs(float(x0[k])) > bound:
            raise ValueError(
                f"options['initial_state'] {name} = {float(x0[k])!r} {unit} is outside the observation box "
                f"+-{bound:.6g} {unit}"
            )

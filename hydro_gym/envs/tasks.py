"""Tasks of HydroSpeed-v0: configuration, episode draws, reference and load profiles, reward.

Everything that both :class:`~hydro_gym.envs.hydro_speed.HydroSpeedEnv` and
:class:`~hydro_gym.envs.vector.HydroSpeedVectorEnv` need is written here once, over a leading
batch axis: the single env is a batch of one (stepped by :meth:`TaskBatch.step_single`, the same
formulas in float arithmetic). The physics is not here: the plant is advanced only by
:func:`hydro_gym.dynamics.integrate_inplace`, and the torques of the settled start come from
:func:`hydro_gym.dynamics.drive_torques`.

* :class:`TaskConfig` validates the env keywords (one place for every ``ValueError``).
* :func:`draw_episodes` turns uniform draws from the env's ``np_random`` into per-episode
  plants (pump speed, bulk modulus), references, load pulses and starting states, and applies
  the ``reset(options=...)`` overrides.
* :func:`reward` is the per-step reward, a pure function.
* :class:`TaskBatch` holds the state of a batch of episodes and steps it; the env classes only
  hold spaces, randomness and rendering.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from hydro_gym.dynamics import DEFAULT_SUBSTEP, Input, State, drive_torques, integrate_inplace
from hydro_gym.envs.spec import (
    ANGLE_SCALE,
    CURRENT_SCALE,
    INTEGRAL_SCALE,
    OBS_BOUND,
    OBS_SIZE,
    PRESSURE_SCALE,
    SPEED_SCALE,
    SWASH_SPEED_SCALE,
    Obs,
)
from hydro_gym.params import N_PARAMS, P, PlantParams

__all__ = [
    "TaskConfig",
    "Episodes",
    "TaskBatch",
    "RESET_OPTIONS",
    "INFO_KEYS",
    "draw_episodes",
    "param_rows",
    "settled_state",
    "reward",
    "reward_bound",
]

FloatArray = npt.NDArray[np.float64]
Profile = Callable[[float], float]

#: Keys accepted by ``reset(options=...)``.
RESET_OPTIONS = ("reference", "load_torque", "initial_state", "pump_speed", "bulk_modulus")
#: Keys of the ``info`` dict (SI units).
INFO_KEYS = (
    "current",
    "swash_speed",
    "swash_angle",
    "pressure",
    "motor_speed",
    "reference",
    "voltage",
    "load_torque",
    "time",
    "pump_speed",
    "bulk_modulus",
)

assert INFO_KEYS[: State.SIZE] == ("current", "swash_speed", "swash_angle", "pressure", "motor_speed")
assert INFO_KEYS[5:8] == ("reference", "voltage", "load_torque") and (Input.VOLTAGE, Input.LOAD_TORQUE) == (0, 1)

# Columns of the uniform draw matrix: every episode consumes exactly _N_DRAWS numbers, whatever
# the options, so episode k of a batch sees the same numbers as a batch of one seeded alike.
_D_PUMP, _D_BETA, _D_REF, _D_REF_SIGN, _D_MOVING, _D_W0, _D_W0_SIGN = range(7)
_D_CHANGE, _D_T_CHANGE, _D_REF2, _D_REF2_SIGN = range(7, 11)
_D_LOAD, _D_LOAD_MAG, _D_LOAD_SIGN, _D_T_ON, _D_WIDTH = range(11, 16)
_N_DRAWS = 16

# Load pulses are shaped like the paper's Fig 9 (a rectangular +-5 N m pulse lasting a tenth of
# the run): magnitude, start and width as fractions of max_load_torque and episode_seconds.
_LOAD_MAG_FRACTION = (0.2, 1.0)
_LOAD_START_FRACTION = (0.2, 0.6)
_LOAD_WIDTH_FRACTION = (0.1, 0.3)
_CHANGE_TIME_FRACTION = (0.3, 0.7)

# observation columns 2..6 are state entries divided by their scales
_OBS_STATE_COLS = np.array([State.MOTOR_SPEED, State.SWASH_ANGLE, State.SWASH_SPEED, State.PRESSURE, State.CURRENT])
_OBS_INV_SCALE = 1.0 / np.array(
    [
        SPEED_SCALE,
        SPEED_SCALE,
        SPEED_SCALE,
        ANGLE_SCALE,
        SWASH_SPEED_SCALE,
        PRESSURE_SCALE,
        CURRENT_SCALE,
        INTEGRAL_SCALE,
        1.0,
    ]
)
_OBS_INV_LIST = _OBS_INV_SCALE.tolist()
_NEVER = 2**62  # a step index no episode reaches (exact in float64)
_INTEGRAL_BOUND = OBS_BOUND * INTEGRAL_SCALE  # rad; the integral saturates where its observation clips


def _range(name: str, value: Any, *, allow_zero_low: bool = False) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a (low, high) pair of numbers, got {value!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if lo < 0.0 or (lo == 0.0 and not allow_zero_low) or hi < lo:
        bound = "0 <=" if allow_zero_low else "0 <"
        raise ValueError(f"{name} must satisfy {bound} low <= high, got {value!r}")
    return lo, hi


def _finite(
    name: str, value: Any, *, positive: bool = False, non_negative: bool = False, inf_ok: bool = False
) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    v = float(value)
    if math.isnan(v) or (math.isinf(v) and not inf_ok):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if positive and not v > 0.0:
        raise ValueError(f"{name} must be positive, got {value!r}")
    if non_negative and not v >= 0.0:
        raise ValueError(f"{name} must be non-negative, got {value!r}")
    return v


@dataclass(frozen=True)
class TaskConfig:
    """The keywords of HydroSpeed-v0, validated; every bad value raises ``ValueError``.

    See :class:`~hydro_gym.envs.hydro_speed.HydroSpeedEnv` for the meaning of each field.
    """

    max_voltage: float = 24.0  # V, action +-1 maps to +-max_voltage
    max_current: float = 3.0  # A, drive current limit (inf: the paper's ideal source)
    dt: float = 0.005  # s, control period
    episode_seconds: float = 2.0  # s, truncation time
    domain_randomization: bool = True
    pump_speed_range: tuple[float, float] = (150.0, 250.0)  # rad/s
    bulk_modulus_range: tuple[float, float] = (1.0e9, 5.0e9)  # Pa
    pump_speed: float | None = None  # rad/s, fixes the pump speed
    bulk_modulus: float | None = None  # Pa, fixes the bulk modulus
    params: PlantParams | None = None  # base plant (the paper's listing by default)
    reference_range: tuple[float, float] = (20.0, 80.0)  # rad/s, |reference|
    moving_start_prob: float = 0.3  # probability of a settled start at a random speed
    reference_change_prob: float = 0.5  # probability of one mid-episode reference change
    load_prob: float = 0.5  # probability of one load-torque pulse
    max_load_torque: float = 5.0  # N m, largest pulse magnitude
    w_error: float = 1.0  # weight of |e| / SPEED_SCALE
    w_overshoot: float = 1.0  # extra weight of the overshoot / SPEED_SCALE
    w_action: float = 0.01  # weight of a^2
    w_action_change: float = 0.01  # weight of (a - a_prev)^2

    def __post_init__(self) -> None:
        """Validate and normalise every field."""
        s = object.__setattr__
        s(self, "max_voltage", _finite("max_voltage", self.max_voltage, positive=True))
        s(self, "max_current", _finite("max_current", self.max_current, positive=True, inf_ok=True))
        s(self, "dt", _finite("dt", self.dt, positive=True))
        s(self, "episode_seconds", _finite("episode_seconds", self.episode_seconds, positive=True))
        if self.episode_seconds < self.dt * (1.0 - 1e-9):
            raise ValueError(f"episode_seconds ({self.episode_seconds}) must be at least dt ({self.dt})")
        if not isinstance(self.domain_randomization, (bool, np.bool_)):
            raise ValueError(f"domain_randomization must be a bool, got {self.domain_randomization!r}")
        s(self, "domain_randomization", bool(self.domain_randomization))
        s(self, "pump_speed_range", _range("pump_speed_range", self.pump_speed_range))
        s(self, "bulk_modulus_range", _range("bulk_modulus_range", self.bulk_modulus_range))
        if self.pump_speed is not None:
            s(self, "pump_speed", _finite("pump_speed", self.pump_speed, positive=True))
        if self.bulk_modulus is not None:
            s(self, "bulk_modulus", _finite("bulk_modulus", self.bulk_modulus, positive=True))
        if self.params is not None and not isinstance(self.params, PlantParams):
            raise ValueError(f"params must be a hydro_gym.PlantParams, got {type(self.params).__name__}")
        s(self, "reference_range", _range("reference_range", self.reference_range, allow_zero_low=True))
        for name in ("moving_start_prob", "reference_change_prob", "load_prob"):
            v = _finite(name, getattr(self, name))
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"{name} must lie in [0, 1], got {v!r}")
            s(self, name, v)
        s(self, "max_load_torque", _finite("max_load_torque", self.max_load_torque, non_negative=True))
        for name in ("w_error", "w_overshoot", "w_action", "w_action_change"):
            s(self, name, _finite(name, getattr(self, name), non_negative=True))

    @property
    def base_params(self) -> PlantParams:
        """The base plant with the drive current limit applied."""
        cached: PlantParams | None = self.__dict__.get("_base_params")
        if cached is None:
            base = PlantParams() if self.params is None else self.params
            cached = dataclasses.replace(base, max_current_a=self.max_current)
            object.__setattr__(self, "_base_params", cached)  # a cache, not a field
        return cached

    @property
    def substeps(self) -> int:
        """RK4 sub-steps per control period, ``ceil(dt / DEFAULT_SUBSTEP)``."""
        return max(1, math.ceil(self.dt / DEFAULT_SUBSTEP - 1e-9))

    @property
    def n_steps(self) -> int:
        """Control steps per episode, ``ceil(episode_seconds / dt)``."""
        return max(1, math.ceil(self.episode_seconds / self.dt - 1e-9))

    @property
    def reward_bound(self) -> float:
        """Largest possible per-step penalty; rewards lie in ``[-reward_bound, 0]``."""
        return reward_bound(self.w_error, self.w_overshoot, self.w_action, self.w_action_change)

    @classmethod
    def from_kwargs(cls, kwargs: Mapping[str, Any]) -> TaskConfig:
        """Build from env keywords; an unknown keyword raises ``ValueError`` listing the known ones."""
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(kwargs) - known)
        if unknown:
            raise ValueError(f"unknown HydroSpeed-v0 keyword(s) {unknown}; known: {sorted(known)}")
        return cls(**kwargs)


def reward_bound(w_error: float, w_overshoot: float, w_action: float, w_action_change: float) -> float:
    """Largest per-step penalty: 2 w_err + 2 w_over + w_u + 4 w_du."""
    return 2.0 * w_error + 2.0 * w_overshoot + w_action + 4.0 * w_action_change


class _ScalarOps:
    """Python-float stand-ins for the NumPy ufuncs used by :func:`reward` (a batch of one).

    For one plant, a NumPy call costs about 0.4 us against 0.03 us for float arithmetic, so the
    single env evaluates the same formula on floats; IEEE arithmetic in the same order gives the
    same bits (``tests/test_vector_env.py`` checks single env against vector env exactly).
    """

    minimum = staticmethod(min)
    maximum = staticmethod(max)
    absolute = staticmethod(abs)


SCALAR_OPS: Any = _ScalarOps
NUMPY_OPS: Any = np


def reward(error: Any, direction: Any, action: Any, prev_action: Any, cfg: TaskConfig, ops: Any = NUMPY_OPS) -> Any:
    """Reward r = -(w_err min(|e|/S, 2) + w_over min(max(0, -d e)/S, 2) + w_u a^2 + w_du (a - a_prev)^2).

    ``e`` is the speed error [rad/s] against the reference held over the step, ``d`` in
    {-1, 0, 1} the direction of travel (sign of the last reference change, or of reference minus
    speed at the start of the episode), so ``-d e > 0`` is overshoot: speed beyond the reference.
    ``S`` is ``SPEED_SCALE``; actions are the clipped normalised actions in [-1, 1]. Arrays
    (``ops=NUMPY_OPS``) or floats (``ops=SCALAR_OPS``).
    """
    cap = 2.0 * SPEED_SCALE
    # min(max(-d e, 0), cap) = -max(min(d e, 0), -cap): overshoot is d e < 0
    over = ops.maximum(ops.minimum(direction * error, 0.0), -cap)
    du = action - prev_action
    return (
        (-cfg.w_error / SPEED_SCALE) * ops.minimum(ops.absolute(error), cap)
        + (cfg.w_overshoot / SPEED_SCALE) * over
        - cfg.w_action * (action * action)
        - cfg.w_action_change * (du * du)
    )


def param_rows(cfg: TaskConfig, pump_speed: FloatArray, bulk_modulus: FloatArray) -> FloatArray:
    """Kernel coefficient rows ``(n, N_PARAMS)`` of the base plant with these pump speeds and moduli.

    Equal to ``replace(base, pump_speed_rad_s=w, bulk_modulus_pa=b).to_array()`` (the flow
    coefficient Kp of eq 25 is proportional to the pump speed), without building a dataclass
    per episode.
    """
    base = cfg.base_params
    rows = np.repeat(base.to_array()[None, :], pump_speed.shape[0], axis=0)
    rows[:, P.KFLOW] = base.flow_coefficient * (pump_speed / base.pump_speed_rad_s)
    rows[:, P.BETA] = bulk_modulus
    return rows


def settled_state(rows: FloatArray, speed: FloatArray, load_torque: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Equilibrium ``(x, E)`` of the plant at motor speed ``speed`` [rad/s] under a load [N m].

    The torques come from :func:`hydro_gym.dynamics.drive_torques` (the physics is not
    restated here), using that they are affine in the pressure (motor shaft, eq 30) and in
    the current (swashplate shaft, eq 27): the motor slips at ``w`` when its non-Coulomb torque
    equals ``Tmc sgn(w)``; the flow balance of eq (29) gives ``tan(theta) = (Dm w + Ct P) / Kp``;
    the swashplate rests when its net torque is zero (inside its stick band), which fixes the
    current, and eq (26) the holding voltage ``E = R i``. Angles are clipped to the stop and
    currents to the drive limit (callers keep speeds inside the reachable envelope, where
    neither clip acts). ``speed == 0`` gives rest.
    """
    w = np.asarray(speed, dtype=np.float64)
    tl = np.asarray(load_torque, dtype=np.float64)
    n = w.shape[0]
    x = np.zeros((n, State.SIZE))
    x[:, State.MOTOR_SPEED] = w
    u = np.stack([np.zeros(n), tl], axis=1)
    t_m0 = drive_torques(x, u, rows)[:, 1]  # motor torque at P = 0
    pressure = (rows[:, P.TMC] * np.sign(w) - t_m0) / rows[:, P.DM]
    theta = np.arctan((rows[:, P.DM] * w + rows[:, P.CT] * pressure) / rows[:, P.KFLOW])
    x[:, State.PRESSURE] = pressure
    x[:, State.SWASH_ANGLE] = np.clip(theta, -rows[:, P.THETA_MAX], rows[:, P.THETA_MAX])
    t_sw0 = drive_torques(x, u, rows)[:, 0]  # swashplate torque at i = 0
    x[:, State.CURRENT] = np.clip(-t_sw0 / rows[:, P.KT], -rows[:, P.I_MAX], rows[:, P.I_MAX])
    x[w == 0.0] = 0.0
    return x, rows[:, P.R] * x[:, State.CURRENT]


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


def _as_profile(name: str, value: Any) -> tuple[float | None, Profile | None]:
    """A constant or callable option; callables are checked at t = 0."""
    if callable(value):
        v0 = value(0.0)
        _finite(f"options[{name!r}](0.0)", v0)
        return None, value
    return _finite(f"options[{name!r}]", value), None


def draw_episodes(rng: np.random.Generator, cfg: TaskConfig, n: int, options: Mapping[str, Any] | None) -> Episodes:
    """Draw ``n`` episodes from ``rng`` and apply the ``reset`` options (which win over draws).

    Draws (each episode consumes the same 16 uniform numbers, whatever is used):

    * pump speed and bulk modulus uniform over their ranges (or fixed, or nominal without
      domain randomisation);
    * reference magnitude uniform over ``reference_range`` with a random sign;
    * with ``moving_start_prob`` a settled start at a random signed speed from the same range;
    * with ``reference_change_prob`` a new reference (random magnitude and sign) at a time
      uniform in [0.3, 0.7] of the episode;
    * with ``load_prob`` a rectangular load pulse (paper Fig 9) of random sign, magnitude
      uniform in [0.2, 1] ``max_load_torque``, start in [0.2, 0.6] and width in [0.1, 0.3] of
      the episode.
    """
    opts = dict(options or {})
    unknown = sorted(set(opts) - set(RESET_OPTIONS))
    if unknown:
        raise ValueError(f"unknown reset option(s) {unknown}; known: {list(RESET_OPTIONS)}")
    u = rng.random((n, _N_DRAWS))
    base = cfg.base_params
    T = cfg.episode_seconds

    def span(col: int, lo: float, hi: float) -> FloatArray:
        return lo + (hi - lo) * u[:, col]

    def sign(col: int) -> FloatArray:
        return np.where(u[:, col] < 0.5, -1.0, 1.0)

    def fixed_or_drawn(key: str, fixed: float | None, rng_range: tuple[float, float], nominal: float, col: int):
        if key in opts:
            return np.full(n, _finite(f"options[{key!r}]", opts[key], positive=True))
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

    pulse = u[:, _D_LOAD] < cfg.load_prob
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

    rows = param_rows(cfg, pump, beta)
    if "initial_state" in opts:
        x0 = np.array(opts["initial_state"], dtype=np.float64)
        if x0.shape != (State.SIZE,) or not np.all(np.isfinite(x0)):
            raise ValueError(
                "options['initial_state'] must be 5 finite SI values [i, w_sw, theta, P, w_m], "
                f"got {opts['initial_state']!r}"
            )
        x0 = np.repeat(x0[None, :], n, axis=0)
        prev_action = np.zeros(n)
    else:
        moving = u[:, _D_MOVING] < cfg.moving_start_prob
        w0 = np.where(moving, sign(_D_W0_SIGN) * span(_D_W0, r_lo, r_hi), 0.0)
        x0, e0 = settled_state(rows, w0, load0)
        prev_action = np.clip(e0 / cfg.max_voltage, -1.0, 1.0)
    return Episodes(pump, beta, ref0, ref1, t_change, load_amp, t_on, t_off, x0, prev_action, reference_fn, load_fn)


class TaskBatch:
    """State of ``n`` episodes of HydroSpeed-v0, stepped together by one kernel call.

    Holds the plant states, coefficient rows, clocks, profiles, error integrals and previous
    actions; builds observations, rewards and infos with vectorised NumPy (no loop over
    episodes, except for user-supplied callable profiles). Drawn profiles are piecewise
    constant, so the reference and load are re-evaluated only when some episode's clock passes
    one of its events (reference change, load on, load off).
    """

    def __init__(self, cfg: TaskConfig, n: int, max_steps: int | None = None) -> None:
        self.cfg = cfg
        self.n = n
        self.max_steps = cfg.n_steps if max_steps is None else min(cfg.n_steps, max_steps)
        self.dt = cfg.dt
        self.substeps = cfg.substeps
        self.x = np.zeros((n, State.SIZE))
        self.u = np.zeros((n, Input.SIZE))
        self.p = np.ascontiguousarray(np.repeat(cfg.base_params.to_array()[None, :], n, axis=0))
        # one global tick counts kernel calls; each episode's step count is tick - start_tick, so the
        # per-step bookkeeping is a Python integer, not an array update
        self._tick = 0
        self.start_tick = np.zeros(n, dtype=np.int64)
        self.end_tick = np.full(n, self.max_steps, dtype=np.int64)
        # the unscaled observation; reference, error integral and previous action are views into it
        self._z = np.zeros((n, OBS_SIZE))
        self._make_views()
        self._action_shape = (1,) if n == 1 else (n, 1)
        self.direction = np.zeros(n)
        self.pump_speed = np.full(n, cfg.base_params.pump_speed_rad_s)
        self.bulk_modulus = np.full(n, cfg.base_params.bulk_modulus_pa)
        self.ref0 = np.zeros(n)
        self.ref1 = np.zeros(n)
        self.t_change = np.full(n, np.inf)
        self.load_amp = np.zeros(n)
        self.t_on = np.full(n, np.inf)
        self.t_off = np.full(n, np.inf)
        self.next_event_tick = np.full(n, _NEVER, dtype=np.int64)
        self._next_tick = _NEVER  # earliest tick at which some episode's profile changes
        # callable profiles (scripted evaluation only): row -> (reference_fn, load_fn)
        self._fns: dict[int, tuple[Profile | None, Profile | None]] = {}
        self.obs = np.zeros((n, OBS_SIZE), dtype=np.float32)
        self._obs64 = np.zeros((n, OBS_SIZE))
        self._no_fault = np.zeros(n, dtype=np.bool_)
        assert self.p.shape[1] == N_PARAMS

    _VIEWS = ("ref_now", "integral", "prev_action", "_voltage")

    def _make_views(self) -> None:
        self.ref_now = self._z[:, Obs.REFERENCE]
        self.integral = self._z[:, Obs.ERROR_INTEGRAL]
        self.prev_action = self._z[:, Obs.PREV_ACTION]
        self._voltage = self.u[:, Input.VOLTAGE]

    def __getstate__(self) -> dict[str, Any]:
        # views would be pickled as copies, cut off from their base arrays: rebuild them on load
        return {k: v for k, v in self.__dict__.items() if k not in self._VIEWS}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._make_views()

    # ---- profiles ----
    def _profiles(self, rows: npt.NDArray[np.intp], t: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Reference [rad/s] and load torque [N m] of episodes ``rows`` at their times ``t``."""
        ref = np.where(t >= self.t_change[rows], self.ref1[rows], self.ref0[rows])
        load = np.where((t >= self.t_on[rows]) & (t < self.t_off[rows]), self.load_amp[rows], 0.0)
        if self._fns:
            for j, b in enumerate(rows.tolist()):
                ref_fn, load_fn = self._fns.get(b, (None, None))
                if ref_fn is not None:
                    ref[j] = _finite("reference profile value", ref_fn(float(t[j])))
                if load_fn is not None:
                    load[j] = _finite("load profile value", load_fn(float(t[j])))
        return ref, load

    def _next_event_ticks(self, rows: npt.NDArray[np.intp], t: FloatArray) -> npt.NDArray[np.int64]:
        """The tick at which the profiles of episodes ``rows`` next change, after their times ``t``."""
        events = np.stack([self.t_change[rows], self.t_on[rows], self.t_off[rows]], axis=1)
        nxt = np.where(events > t[:, None], events, np.inf).min(axis=1)
        # the first step k with k dt >= nxt (the comparison the profiles make), robust to rounding
        k = np.floor(np.minimum(nxt, 1e15) / self.dt)
        k = np.where(k * self.dt >= nxt, k, k + 1.0)
        k = np.where(k * self.dt >= nxt, k, k + 1.0)
        return np.where(np.isfinite(nxt), k + self.start_tick[rows], _NEVER).astype(np.int64)

    def _advance_profiles(self) -> None:
        """Re-evaluate the profiles of the episodes with an event due (and all callable ones)."""
        rows = np.flatnonzero(self.next_event_tick <= self._tick)
        if self._fns:
            rows = np.union1d(rows, np.fromiter(self._fns, dtype=np.intp))
        t: FloatArray = ((self._tick - self.start_tick[rows]) * self.dt).astype(np.float64, copy=False)
        ref_new, load_new = self._profiles(rows, t)
        ref_old = self.ref_now[rows]
        # a new reference sets the direction of travel for the overshoot term
        self.direction[rows] = np.where(ref_new != ref_old, np.sign(ref_new - ref_old), self.direction[rows])
        self.ref_now[rows] = ref_new
        self.u[rows, Input.LOAD_TORQUE] = load_new
        self.next_event_tick[rows] = self._next_event_ticks(rows, t)
        self._next_tick = int(self.next_event_tick.min())

    @property
    def steps(self) -> npt.NDArray[np.int64]:
        """Steps taken in each episode."""
        return self._tick - self.start_tick

    @property
    def time(self) -> FloatArray:
        """Episode clocks [s]."""
        return (self._tick - self.start_tick) * float(self.dt)  # type: ignore[return-value]

    # ---- reset and step ----
    def reset(
        self, rng: np.random.Generator, options: Mapping[str, Any] | None, idx: npt.NDArray[np.intp] | None = None
    ) -> None:
        """Start new episodes in rows ``idx`` (all rows by default) drawn from ``rng``."""
        if idx is None:
            idx = np.arange(self.n)
        ep = draw_episodes(rng, self.cfg, idx.shape[0], options)
        self.x[idx] = ep.x0
        self.p[idx] = param_rows(self.cfg, ep.pump_speed, ep.bulk_modulus)
        self.pump_speed[idx] = ep.pump_speed
        self.bulk_modulus[idx] = ep.bulk_modulus
        self.ref0[idx] = ep.ref0
        self.ref1[idx] = ep.ref1
        self.t_change[idx] = ep.t_change
        self.load_amp[idx] = ep.load_amp
        self.t_on[idx] = ep.t_on
        self.t_off[idx] = ep.t_off
        if ep.reference_fn is not None or ep.load_fn is not None:
            self._fns.update(dict.fromkeys(idx.tolist(), (ep.reference_fn, ep.load_fn)))
        elif self._fns:
            for b in idx.tolist():
                self._fns.pop(b, None)
        self.start_tick[idx] = self._tick
        self.end_tick[idx] = self._tick + self.max_steps
        self.integral[idx] = 0.0
        self.prev_action[idx] = ep.prev_action
        t0 = np.zeros(idx.shape[0])
        ref, load = self._profiles(idx, t0)
        self.ref_now[idx] = ref
        d = np.sign(ref - ep.x0[:, State.MOTOR_SPEED])
        self.direction[idx] = np.where(d == 0.0, np.sign(ref), d)
        self.u[idx, Input.VOLTAGE] = ep.prev_action * self.cfg.max_voltage
        self.u[idx, Input.LOAD_TORQUE] = load
        self.next_event_tick[idx] = self._next_event_ticks(idx, t0)
        self._next_tick = int(self.next_event_tick.min())
        self._build_obs()

    def check_actions(self, actions: Any) -> FloatArray:
        """Actions as float64 ``(n,)``; ``ValueError`` on a wrong shape or a non-finite value."""
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != self._action_shape:
            if a.size != self.n or a.ndim > 2 or (a.ndim == 2 and a.shape[1] != 1) or (self.n > 1 and a.ndim < 2):
                raise ValueError(f"action must have shape {self._action_shape}, got {np.shape(actions)}")
        a = a.reshape(self.n)
        # one reduction: the sum of finite numbers is finite (a sum that overflows is also refused)
        if not math.isfinite(float(np.add.reduce(a))):
            raise ValueError(f"action must be finite, got {actions!r}")
        return a

    def step(self, actions: FloatArray) -> tuple[FloatArray, npt.NDArray[np.bool_], npt.NDArray[np.bool_]]:
        """Advance every episode one control period under checked actions (see :meth:`check_actions`).

        The voltage and load are held over the step; the reward scores the speed at the end of
        the step against the reference held during it.

        Returns:
            rewards, terminated (non-finite plant state: a fault) and truncated (episode time) flags.
        """
        a = np.minimum(np.maximum(actions, -1.0), 1.0)
        np.multiply(a, self.cfg.max_voltage, out=self._voltage)
        integrate_inplace(self.x, self.u, self.p, self.dt, self.substeps)
        self._tick += 1
        speed = self.x[:, State.MOTOR_SPEED]
        error = self.ref_now - speed
        r = reward(error, self.direction, a, self.prev_action, self.cfg)
        if self._fns or self._tick >= self._next_tick:
            self._advance_profiles()
            error = self.ref_now - speed
        integral = self.integral
        np.add(integral, error * self.dt, out=integral)
        np.maximum(integral, -_INTEGRAL_BOUND, out=integral)
        np.minimum(integral, _INTEGRAL_BOUND, out=integral)
        self.prev_action[:] = a
        terminated = self._no_fault.copy()
        if not math.isfinite(float(np.add.reduce(self.x, axis=None))):
            # a fault: never seen in tests, but never hand out NaN observations
            terminated = np.asarray(~np.isfinite(self.x).all(axis=1))
            self.x[terminated] = 0.0
            self.integral[terminated] = 0.0
            r = np.where(terminated, -self.cfg.reward_bound, r)
            error = self.ref_now - speed
        truncated = self.end_tick <= self._tick
        self._build_obs(error)
        return r, terminated, truncated

    def step_single(self, action: Any) -> tuple[float, bool, bool]:
        """:meth:`check_actions` and :meth:`step` for a batch of one, in float arithmetic.

        The same formulas in the same order as the batched path (see :class:`_ScalarOps`), at
        a third of the cost per step for one plant.
        """
        a = np.asarray(action, dtype=np.float64)
        if a.shape != self._action_shape:
            self.check_actions(action)  # raises the shape error, or accepts () and (1, 1)
        v = a.item()
        if not math.isfinite(v):
            raise ValueError(f"action must be finite, got {action!r}")
        cfg = self.cfg
        v = min(max(v, -1.0), 1.0)
        self.u[0, Input.VOLTAGE] = v * cfg.max_voltage
        integrate_inplace(self.x, self.u, self.p, self.dt, self.substeps)
        self._tick += 1
        i, w_sw, th, pp, w_m = self.x[0].tolist()
        z = self._z[0]
        # the reward scores the end of the step against the reference held during it
        r = reward(float(z[Obs.REFERENCE]) - w_m, self.direction.item(), v, float(z[Obs.PREV_ACTION]), cfg, SCALAR_OPS)
        if self._fns or self._tick >= self._next_tick:
            self._advance_profiles()
        ref_now = float(z[Obs.REFERENCE])
        error = ref_now - w_m
        integral = min(max(float(z[Obs.ERROR_INTEGRAL]) + error * self.dt, -_INTEGRAL_BOUND), _INTEGRAL_BOUND)
        terminated = False
        if not math.isfinite(i + w_sw + th + pp + w_m):
            terminated = True  # a fault: handled as in step()
            self.x[0] = 0.0
            r = -cfg.reward_bound
            i = w_sw = th = pp = w_m = integral = 0.0
            error = ref_now
        z[Obs.ERROR_INTEGRAL] = integral
        z[Obs.PREV_ACTION] = v
        inv = _OBS_INV_LIST
        self.obs[0] = [
            min(max(val * inv[k], -OBS_BOUND), OBS_BOUND)
            for k, val in enumerate((error, ref_now, w_m, th, w_sw, pp, i, integral, v))
        ]
        return float(r), terminated, self._tick >= int(self.end_tick[0])

    def _build_obs(self, error: FloatArray | None = None) -> None:
        # reference, error integral and previous action already live in their columns of _z
        z = self._z
        if error is None:
            error = self.ref_now - self.x[:, State.MOTOR_SPEED]
        z[:, Obs.ERROR] = error
        z[:, Obs.MOTOR_SPEED : Obs.CURRENT + 1] = self.x[:, _OBS_STATE_COLS]
        o = self._obs64
        np.multiply(z, _OBS_INV_SCALE, out=o)
        np.maximum(o, -OBS_BOUND, out=o)
        np.minimum(o, OBS_BOUND, out=self.obs, casting="same_kind")

    def info_arrays(self) -> dict[str, FloatArray]:
        """The ``info`` entries as arrays over the batch (rows of one fresh block: never overwritten)."""
        block = np.empty((len(INFO_KEYS), self.n))
        block[: State.SIZE] = self.x.T  # INFO_KEYS starts with the state, in State order
        block[5] = self.ref_now
        block[6:8] = self.u.T
        block[8] = self.time
        block[9] = self.pump_speed
        block[10] = self.bulk_modulus
        return dict(zip(INFO_KEYS, block, strict=True))

    def info_row(self, b: int = 0) -> dict[str, float]:
        """The ``info`` dict of episode ``b`` as Python floats."""
        x = self.x[b].tolist()
        return {
            "current": x[State.CURRENT],
            "swash_speed": x[State.SWASH_SPEED],
            "swash_angle": x[State.SWASH_ANGLE],
            "pressure": x[State.PRESSURE],
            "motor_speed": x[State.MOTOR_SPEED],
            "reference": float(self.ref_now[b]),
            "voltage": float(self.u[b, Input.VOLTAGE]),
            "load_torque": float(self.u[b, Input.LOAD_TORQUE]),
            "time": float(self._tick - self.start_tick[b]) * self.dt,
            "pump_speed": float(self.pump_speed[b]),
            "bulk_modulus": float(self.bulk_modulus[b]),
        }

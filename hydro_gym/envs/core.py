"""The batched episode state of HydroSpeed-v0: one kernel call steps every episode.

:class:`TaskBatch` holds the plant states, coefficient rows, clocks, profiles, error integrals
and previous actions of ``n`` episodes and steps them; the env classes only hold spaces,
randomness and rendering. The single env is a batch of one, stepped by
:meth:`TaskBatch.step_single` (the same formulas in float arithmetic, bit-identical). The
physics is not here: the plant is advanced only by :func:`hydro_gym.dynamics.integrate_inplace`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import numpy.typing as npt

from hydro_gym.conditions import NOISE_CHANNELS, ConditionState
from hydro_gym.dynamics import N_COEF, Coef, Input, State, coefficients, flow_coefficients, integrate_inplace
from hydro_gym.envs.config import TaskConfig, check_finite
from hydro_gym.envs.episodes import MOTION_RAMP, MOTION_SINE, Profile, draw_episodes
from hydro_gym.envs.reward import PEAK_STEP_FLOOR, SCALAR_OPS, peak_growth, reward
from hydro_gym.envs.spec import (
    ANGLE_SCALE,
    CURRENT_SCALE,
    INTEGRAL_SCALE,
    OBS_BOUND,
    OBS_SIZE,
    PRESSURE_SCALE,
    SPEED_SCALE,
    STATE_SIGNALS,
    SWASH_SPEED_SCALE,
    Obs,
)

__all__ = ["TaskBatch", "INFO_KEYS"]

FloatArray = npt.NDArray[np.float64]

#: Keys of the ``info`` dict (SI units).
INFO_KEYS = (
    *STATE_SIGNALS,
    "reference",
    "voltage",
    "load_torque",
    "time",
    "pump_speed",
    "bulk_modulus",
)


assert INFO_KEYS[: State.SIZE] == STATE_SIGNALS
assert INFO_KEYS[5:8] == ("reference", "voltage", "load_torque") and (Input.VOLTAGE, Input.LOAD_TORQUE) == (0, 1)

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
# the measured signals in the conditions' channel order, as state and as observation columns
assert NOISE_CHANNELS == ("speed", "swash_speed", "angle", "pressure", "current")
_MEASURED_STATE = np.array([State.MOTOR_SPEED, State.SWASH_SPEED, State.SWASH_ANGLE, State.PRESSURE, State.CURRENT])
_MEASURED_OBS = np.array([Obs.MOTOR_SPEED, Obs.SWASH_SPEED, Obs.SWASH_ANGLE, Obs.PRESSURE, Obs.CURRENT])
_NEVER = 2**62  # a step index no episode reaches (exact in float64)
_INTEGRAL_BOUND = OBS_BOUND * INTEGRAL_SCALE  # rad; the integral saturates where its observation clips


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
        self.p = np.ascontiguousarray(np.repeat(coefficients(cfg.base_params)[None, :], n, axis=0))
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
        # the peak-overshoot term's memory: the peak so far and the step, as set at the last set-value change
        self.peak = np.zeros(n)
        self.step_size = np.full(n, PEAK_STEP_FLOOR)
        self.pump_speed = np.full(n, cfg.base_params.pump_speed_rad_s)
        self.bulk_modulus = np.full(n, cfg.base_params.bulk_modulus_pa)
        self.ref0 = np.zeros(n)
        self.ref1 = np.zeros(n)
        self.t_change = np.full(n, np.inf)
        self.load_amp = np.zeros(n)
        self.t_on = np.full(n, np.inf)
        self.t_off = np.full(n, np.inf)
        self.next_event_tick = np.full(n, _NEVER, dtype=np.int64)
        # moving references (``moving_reference_prob``): the kind per episode and the ramp's and sine's numbers
        self._moves = cfg.moving_reference_prob > 0.0
        if self._moves:
            self.motion = np.zeros(n, dtype=np.int8)
            self.ramp_from = np.zeros(n)
            self.ramp_seconds = np.ones(n)
            self.sine_amp = np.zeros(n)
            self.sine_omega = np.zeros(n)
            self.sine_phase = np.zeros(n)
        self._next_tick = _NEVER  # earliest tick at which some episode's profile changes
        # callable profiles (scripted evaluation only): row -> (reference_fn, load_fn)
        self._fns: dict[int, tuple[Profile | None, Profile | None]] = {}
        self.obs = np.zeros((n, OBS_SIZE), dtype=np.float32)
        self._obs64 = np.zeros((n, OBS_SIZE))
        self._no_fault = np.zeros(n, dtype=np.bool_)
        # real-drive conditions (hydro_gym.conditions): None when every level is 0, so an ideal task runs the
        # code it always ran
        cond = cfg.conditions
        self._cs = ConditionState(cond, n, len(NOISE_CHANNELS)) if cond.active else None
        self._drifts = cond.drifts
        # the pump speed this step: the episode's, or with drift its own array
        self.pump_now = self.pump_speed.copy() if self._drifts else self.pump_speed
        assert self.p.shape[1] == N_COEF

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
        if "peak" not in state:  # pickled before the peak-overshoot term (which it cannot have used)
            self.peak = np.zeros(self.n)
            self.step_size = np.full(self.n, PEAK_STEP_FLOOR)
        if "_cs" not in state:  # pickled before the real-drive conditions (which it cannot have used)
            self._cs, self._drifts, self.pump_now = None, False, self.pump_speed

    def _start_steps(self, rows: npt.NDArray[np.intp], changed: Any = True) -> None:
        """A new set value in ``rows`` (where ``changed``): the peak overshoot restarts, the step is measured."""
        if not self.cfg.w_peak_overshoot:
            return
        step = np.maximum(np.abs(self.ref_now[rows] - self.x[rows, State.MOTOR_SPEED]), PEAK_STEP_FLOOR)
        self.peak[rows] = np.where(changed, 0.0, self.peak[rows])
        self.step_size[rows] = np.where(changed, step, self.step_size[rows])

    # ---- profiles ----
    def _profiles(self, rows: npt.NDArray[np.intp], t: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Reference [rad/s] and load torque [N m] of episodes ``rows`` at their times ``t``."""
        ref = np.where(t >= self.t_change[rows], self.ref1[rows], self.ref0[rows])
        if self._moves:
            kind = self.motion[rows]
            if kind.any():
                r0, start, length = self.ref0[rows], self.ramp_from[rows], self.ramp_seconds[rows]
                ramp = np.where(t >= length, r0, start + (r0 - start) * (t / length))
                sine = r0 + self.sine_amp[rows] * np.sin(self.sine_omega[rows] * t + self.sine_phase[rows])
                ref = np.where(kind == MOTION_RAMP, ramp, np.where(kind == MOTION_SINE, sine, ref))
        load = np.where((t >= self.t_on[rows]) & (t < self.t_off[rows]), self.load_amp[rows], 0.0)
        if self._fns:
            for j, b in enumerate(rows.tolist()):
                ref_fn, load_fn = self._fns.get(b, (None, None))
                if ref_fn is not None:
                    ref[j] = check_finite("reference profile value", ref_fn(float(t[j])))
                if load_fn is not None:
                    load[j] = check_finite("load profile value", load_fn(float(t[j])))
        return ref, load

    def _next_event_ticks(self, rows: npt.NDArray[np.intp], t: FloatArray) -> npt.NDArray[np.int64]:
        """The tick at which the profiles of episodes ``rows`` next change, after their times ``t``."""
        events = np.stack([self.t_change[rows], self.t_on[rows], self.t_off[rows]], axis=1)
        nxt = np.where(events > t[:, None], events, np.inf).min(axis=1)
        if self._moves:  # a sine, or a ramp still under way, changes at the next step
            kind = self.motion[rows]
            every_step = (kind == MOTION_SINE) | ((kind == MOTION_RAMP) & (t < self.ramp_seconds[rows]))
            nxt = np.where(every_step, t + 0.5 * self.dt, nxt)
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
        self._start_steps(rows, ref_new != ref_old)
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
        self.p[idx] = ep.rows
        if self._moves:
            if ep.motion is None:  # a scripted reference: steps only
                self.motion[idx] = 0
            else:
                self.motion[idx] = ep.motion
                self.ramp_from[idx] = ep.ramp_from
                self.ramp_seconds[idx] = ep.ramp_seconds
                self.sine_amp[idx] = ep.sine_amp
                self.sine_omega[idx] = ep.sine_omega
                self.sine_phase[idx] = ep.sine_phase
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
        self._start_steps(idx)
        self.u[idx, Input.VOLTAGE] = ep.prev_action * self.cfg.max_voltage
        self.u[idx, Input.LOAD_TORQUE] = load
        self.next_event_tick[idx] = self._next_event_ticks(idx, t0)
        self._next_tick = int(self.next_event_tick.min())
        if self._cs is None:
            self._build_obs()
            return
        assert ep.key is not None
        self._cs.reset(idx, ep.key, ep.prev_action)
        if self._drifts:
            self.pump_now[idx] = ep.pump_speed
        self._observe_measured(idx, integrate=False)

    def check_actions(self, actions: Any) -> FloatArray:
        """Actions as float64 ``(n,)``; ``ValueError`` on a wrong shape or a non-finite value."""
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != self._action_shape:
            if a.size != self.n or a.ndim > 2 or (a.ndim == 2 and a.shape[1] != 1) or (self.n > 1 and a.ndim < 2):
                raise ValueError(f"action must have shape {self._action_shape}, got {np.shape(actions)}")
        a = a.reshape(self.n)
        # entry by entry (a sum of finite numbers can overflow: 1e308 + 1e308), so a finite huge action is
        # clipped like any out-of-range one
        if not np.isfinite(a).all():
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
        cs = self._cs
        if cs is None:
            np.multiply(a, self.cfg.max_voltage, out=self._voltage)
        else:  # the drive applies the action of actuator_delay steps ago, its pump sags and wanders
            np.multiply(cs.apply_action(a), self.cfg.max_voltage, out=self._voltage)
            if self._drifts:
                self.pump_now = cs.pump(self.pump_speed, self.u[:, Input.LOAD_TORQUE], self.dt)
                # only the flow coefficient follows the pump
                self.p[:, Coef.KFLOW] = flow_coefficients(self.cfg.base_params, self.pump_now)
        integrate_inplace(self.x, self.u, self.p, self.dt, self.substeps)
        self._tick += 1
        speed = self.x[:, State.MOTOR_SPEED]
        error = self.ref_now - speed
        r = reward(error, self.direction, a, self.prev_action, self.cfg)
        if self.cfg.w_peak_overshoot:
            growth, self.peak = peak_growth(error, self.direction, self.peak, self.step_size)
            r = r - self.cfg.w_peak_overshoot * growth
        if self._fns or self._tick >= self._next_tick:
            self._advance_profiles()
            error = self.ref_now - speed
        if cs is None:  # with conditions the integral sums the measured error (_observe_measured)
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
        if cs is None:
            self._build_obs(error)
        else:
            self._observe_measured(None, integrate=True)
        return r, terminated, truncated

    def step_single(self, action: Any) -> tuple[float, bool, bool]:
        """:meth:`check_actions` and :meth:`step` for a batch of one, in float arithmetic.

        The same formulas in the same order as the batched path (see :class:`_ScalarOps`), at
        a third of the cost per step for one plant.
        """
        if self._cs is not None:  # with conditions: the batched path (a batch of one), so single equals vector
            rb, te, tr = self.step(self.check_actions(action))
            return float(rb[0]), bool(te[0]), bool(tr[0])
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
        e = float(z[Obs.REFERENCE]) - w_m
        r = reward(e, self.direction.item(), v, float(z[Obs.PREV_ACTION]), cfg, SCALAR_OPS)
        if cfg.w_peak_overshoot:
            growth, new = peak_growth(e, self.direction.item(), self.peak.item(), self.step_size.item(), SCALAR_OPS)
            self.peak[0] = new
            r = r - cfg.w_peak_overshoot * growth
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

    def _observe_measured(self, rows: npt.NDArray[np.intp] | None, integrate: bool) -> None:
        """The observation through the sensors (the rows reset, or all after a step).

        The measured signals (noisy, quantised, delayed) replace the true ones, the error is the reference minus
        the measured speed and (after a step) its integral grows by it.
        """
        cs = self._cs
        assert cs is not None
        sel = slice(None) if rows is None else rows
        seen = cs.observe(cs.measure(self.x[sel][:, _MEASURED_STATE], rows), rows)
        z = self._z
        error = self.ref_now[sel] - seen[:, 0]
        if integrate:
            self.integral[sel] = np.clip(self.integral[sel] + error * self.dt, -_INTEGRAL_BOUND, _INTEGRAL_BOUND)
        z[sel, Obs.ERROR] = error
        zs = z[sel]
        zs[:, _MEASURED_OBS] = seen
        z[sel] = zs
        self.obs[sel] = np.clip(z[sel] * _OBS_INV_SCALE, -OBS_BOUND, OBS_BOUND)

    def info_arrays(self) -> dict[str, FloatArray]:
        """The ``info`` entries as arrays over the batch (rows of one fresh block: never overwritten)."""
        block = np.empty((len(INFO_KEYS), self.n))
        block[: State.SIZE] = self.x.T  # INFO_KEYS starts with the state, in State order
        block[5] = self.ref_now
        block[6:8] = self.u.T
        block[8] = self.time
        block[9] = self.pump_now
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
            "pump_speed": float(self.pump_now[b]),
            "bulk_modulus": float(self.bulk_modulus[b]),
        }

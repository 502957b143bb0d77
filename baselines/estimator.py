"""A state estimator between the drive's sensors and the model-based controllers: an EKF on the plant kernel.

:class:`StateEstimator` sits where a controller decodes its observation into the plant state. Batched over
``n`` plants (one row each, reset per row), it does three things, each only where it is needed:

* **filtering** (when the task's :class:`hydro_gym.conditions.Conditions` declare sensor noise or a speed
  quantum): an extended Kalman filter whose prediction is one control step of the plant kernel itself
  (:func:`hydro_gym.dynamics.integrate_inplace`, at the controller's current plant estimate and load), its
  Jacobian by finite differences of the same step, augmented with two disturbance states (a bias per step
  on the pressure and on the motor speed: what the model's pump-speed and load errors leave), and corrected
  by all five measured signals. The measurement covariance is the declared noise, the speed's plus
  ``quantum^2 / 12``. A stuck swashplate (the model's predicted plate speed exactly zero and the measured one
  within three sigma) keeps its plate speed at zero: friction holds it there, and a controller that tests
  for a plate at rest still sees one;
* **told delays** (``measurement_delay``, ``actuator_delay``): the filter corrects the state of the
  measurement's time with the voltage that was applied then (the action given ``d_m + d_a`` steps before the
  latest), then predicts forward through the actions given since, so the controller sees the state at the
  time its action will act (a Smith predictor on the kernel);
* **untold delays**: every step, the measured current's one-step prediction under each candidate loop delay
  (the action given 0, 1, ... :attr:`max_untold` steps further back) is scored by an exponentially weighted
  squared residual; a row switches to a delay whose score is below :data:`SWITCH_RATIO` of its present one's
  (and the present score above :data:`SWITCH_FLOOR`: on an ideal drive the kernel predicts the current to the
  observation's float32 rounding, so no switch). The current answers the voltage within the step
  (``L / R`` = 7 ms on the paper's motor), almost independently of the hydraulic parameters being identified.

With no condition declared and no delay found, :meth:`StateEstimator.observe` returns the measured state
unchanged and the controllers keep their exact code path (:attr:`StateEstimator.engaged` is false): the ideal
drive's numbers do not move. The controllers' identifiers learn from the estimator's transitions
(:meth:`StateEstimator.transition`: the previous estimate, the voltage applied over the step, the new
measurement), with the declared noise added to their residual noise (:meth:`identifier_noise`).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from hydro_gym.conditions import Conditions
from hydro_gym.dynamics import State, integrate_inplace
from hydro_gym.envs.config import TaskConfig

__all__ = [
    "StateEstimator",
    "measurement_variance",
    "PROCESS_STD",
    "DISTURBED",
    "SLOW_IDENTIFIER",
    "SPEED_DEADBAND",
    "deadband",
    "SWITCH_RATIO",
    "SWITCH_FLOOR",
]

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

#: The filter's process noise per control step, std in State order then the two disturbances: current [A],
#: swashplate speed [rad/s], angle [rad], pressure [Pa], motor speed [rad/s], pressure disturbance [Pa per step],
#: speed disturbance [rad/s per step].
PROCESS_STD = np.array([2.0e-3, 2.0e-2, 2.0e-5, 1.0e4, 2.0e-2, 2.0e3, 2.0e-2])
#: The ``slowdown`` of :meth:`StateEstimator.identifier_noise` for the controllers whose estimate is only as good
#: as the identified plant it predicts with (the cascade PIDs' and the adaptive LQI's): their identifiers' noise
#: ten times the declared residual noise. Under :data:`hydro_gym.envs.config.SENSORS` the transition residuals'
#: pressure component is 1.6-2.2x the declared noise (white), and the identifier chases it: its load estimate
#: jitters by 0.06 N m (std over the last 0.5 s) and the filter predicting with that plant misses the true speed
#: by 0.49-0.64 rad/s RMS; slowed tenfold, 0.38-0.40 rad/s (docs/ESTIMATOR.md, "Accuracy"). The MPC keeps 1:
#: its plans need the pump speed identified during the approach (slowed, its ITAE on 8 noisy plants 0.66 -> 3.0).
SLOW_IDENTIFIER = 10.0
#: The speed error [rad/s] below which the cascade PIDs and the adaptive LQI do not act under declared sensor noise
#: (:func:`deadband` on the speed PID's error, on the LQI's speed deviation and integrated error): 2.5 times the
#: estimate's RMS speed error in the loop (0.38-0.40 rad/s on ``noisy``). Errors below it are the estimate's wander
#: as much as the plant's; a loop that integrates them walks the swashplate through stick-slip, the true speed
#: hunting by 2-3 rad/s peak to peak (the limit cycles of 33-67 % of noisy's episodes; with it 1-9 %).
SPEED_DEADBAND = 1.0
#: The states a disturbance (a bias per step, a random walk) adds to: the flow balance's error (a pump speed
#: or leakage the model has wrong) on the pressure, the torque balance's (a load it has wrong) on the speed.
DISTURBED = (State.PRESSURE, State.MOTOR_SPEED)
#: Finite-difference steps of the Jacobian, in State order.
_FD = np.array([1.0e-3, 1.0e-3, 1.0e-5, 1.0e3, 1.0e-3])
#: An untold delay replaces the present one when its score is below this fraction of the present one's ...
SWITCH_RATIO = 0.05
#: ... and the present one's score [A^2] (a weighted sum of squared current residuals) is above this.
SWITCH_FLOOR = 1.0e-4
#: Forgetting factor of the delay scores per step (a memory of about 20 steps).
SCORE_DECAY = 0.95
_N_AUG = State.SIZE + len(DISTURBED)
_BIAS = slice(State.SIZE, _N_AUG)


def deadband(error: npt.ArrayLike, width: float) -> FloatArray:
    """``error`` with ``width`` taken off its magnitude (zero inside +-``width``); ``width`` 0: ``error`` itself."""
    e = np.asarray(error, dtype=np.float64)
    if width == 0.0:
        return e
    if not (np.isfinite(width) and width > 0.0):
        raise ValueError(f"width must be a finite number >= 0, got {width!r}")
    return np.sign(e) * np.maximum(np.abs(e) - width, 0.0)


def measurement_variance(cond: Conditions) -> FloatArray:
    """The variance of each measured state (State order) under ``cond``: noise^2, the speed's plus quantum^2/12."""
    var = np.zeros(State.SIZE)
    var[State.CURRENT] = cond.current_noise**2
    var[State.SWASH_SPEED] = cond.swash_speed_noise**2
    var[State.SWASH_ANGLE] = cond.angle_noise**2
    var[State.PRESSURE] = cond.pressure_noise**2
    var[State.MOTOR_SPEED] = cond.speed_noise**2 + cond.speed_quantum**2 / 12.0
    return var


def _step(x: FloatArray, volts: FloatArray, load: FloatArray, rows: FloatArray, dt: float, substeps: int) -> FloatArray:
    """One control step of the kernel from ``x`` (rows of states) under ``volts`` and ``load``; a new array."""
    out = np.ascontiguousarray(x, dtype=np.float64).copy()
    u = np.empty((out.shape[0], 2))
    u[:, 0] = volts
    u[:, 1] = load
    integrate_inplace(out, u, np.ascontiguousarray(rows, dtype=np.float64), dt, substeps)
    return out


class StateEstimator:
    """The estimator of the module docstring, for ``n`` plants of the task ``cfg``.

    Args:
        cfg: the task the controller is built for (its ``conditions`` are what the controller is told).
        n: batch size.
        detect_delay: look for a loop delay the conditions do not declare.
        max_untold: the longest untold delay looked for [control steps].
        process_std: the filter's process noise (default :data:`PROCESS_STD`).
    """

    def __init__(
        self,
        cfg: TaskConfig,
        n: int = 1,
        *,
        detect_delay: bool = True,
        max_untold: int = 3,
        process_std: npt.ArrayLike | None = None,
    ) -> None:
        c = cfg.conditions
        self.dt = cfg.dt
        self.substeps = cfg.substeps
        self.r_var = measurement_variance(c)
        self.filtering = bool(np.any(self.r_var > 0.0))
        self.told_delay = int(c.measurement_delay + c.actuator_delay)
        self.detect_delay = bool(detect_delay)
        self.max_untold = int(max_untold) if detect_delay else 0
        q = PROCESS_STD if process_std is None else np.asarray(process_std, dtype=np.float64)
        if q.shape != (_N_AUG,) or np.any(q < 0.0):
            raise ValueError(f"process_std must be {_N_AUG} non-negative numbers, got {q!r}")
        self.q_var = q**2
        self.resize(n)

    # ------------------------------------------------------------------ memory
    def resize(self, n: int) -> None:
        """Fresh memory for ``n`` plants."""
        self.n = n
        self.hist = np.zeros((n, self.told_delay + self.max_untold + 2))  # given voltages, newest first
        self.y_prev = np.zeros((n, State.SIZE))
        self.z = np.zeros((n, _N_AUG))  # the estimate at the measurement's time, and the speed disturbance
        self.z_prev = np.zeros((n, _N_AUG))
        self.cov = np.zeros((n, _N_AUG, _N_AUG))
        self.has_prev = np.zeros(n, dtype=bool)
        self.untold = np.zeros(n, dtype=np.int64)
        self.score = np.zeros((n, self.max_untold + 1))
        self.applied = np.zeros(n)
        self.changed = np.zeros(n, dtype=bool)
        self.valid = np.zeros(n, dtype=bool)
        self.x_out = np.zeros((n, State.SIZE))
        #: each row's process noise, times ``process_std`` (a controller may set it per step: see
        #: :class:`baselines.mpc.SampledMPC`, which widens it while a plant is not held)
        self.process_scale = np.ones(n)

    def reset(self, mask: BoolArray | None = None) -> None:
        """Forget the plants in ``mask`` (None: all): a new episode starts there."""
        if mask is None:
            self.resize(self.n)
            return
        m = np.asarray(mask, dtype=bool).reshape(-1)
        if m.size != self.n:
            self.resize(m.size)
            return
        self.has_prev[m] = False
        self.untold[m] = 0
        self.score[m] = 0.0
        self.changed[m] = False
        self.valid[m] = False

    @property
    def delay(self) -> npt.NDArray[np.int64]:
        """Each plant's loop delay [control steps]: the told measurement and actuator delays plus the untold one."""
        return self.told_delay + self.untold

    @property
    def engaged(self) -> BoolArray:
        """Where the estimate differs from the measurement: sensor noise is declared, or a loop delay is known."""
        return np.full(self.n, self.filtering) | (self.delay > 0)

    def identifier_noise(self, base: FloatArray, slowdown: float = 1.0) -> FloatArray:
        """The identifier's residual noise (pressure [Pa], motor speed [rad/s]) with the declared sensor noise.

        The residual of a transition from the estimate to the new measurement carries the measurement's noise
        and the estimate's (at most about as large): twice the declared variance on top of ``base``, times
        ``slowdown`` (>= 1: a slower identifier whose plant jitters less, :data:`SLOW_IDENTIFIER`).
        """
        if not (np.isfinite(slowdown) and slowdown >= 1.0):
            raise ValueError(f"slowdown must be a finite number >= 1, got {slowdown!r}")
        extra = self.r_var[[State.PRESSURE, State.MOTOR_SPEED]]
        return float(slowdown) * np.sqrt(np.asarray(base, dtype=np.float64) ** 2 + 2.0 * extra)

    def transition(self) -> tuple[FloatArray, FloatArray, FloatArray, BoolArray]:
        """The last transition for an identifier: previous estimate, voltage applied over it, new measurement,
        and where it is valid (the row had a previous observation and kept its delay)."""
        return self.z_prev[:, : State.SIZE], self.applied, self.y_prev, self.valid

    # ------------------------------------------------------------------ the step
    def observe(self, y: FloatArray, v_given: FloatArray, rows: FloatArray, load: FloatArray) -> FloatArray:
        """The state estimate ``(n, 5)`` from the measured state ``y`` and the voltage given last step ``v_given``.

        ``rows``: the kernel rows of the plants as the controller believes them (``(n, cols)`` or ``(1, cols)``);
        ``load``: the load torques it believes [N m]. Where the row is not :attr:`engaged`, ``y`` itself.
        """
        y = np.asarray(y, dtype=np.float64)
        n = y.shape[0]
        if n != self.n:
            self.resize(n)
        v = np.broadcast_to(np.asarray(v_given, dtype=np.float64), (n,))
        load = np.broadcast_to(np.asarray(load, dtype=np.float64), (n,))
        rows = np.asarray(rows, dtype=np.float64)
        rows = np.repeat(rows, n, axis=0) if rows.shape[0] == 1 else rows
        fresh = ~self.has_prev
        self.hist[:, 1:] = self.hist[:, :-1]
        self.hist[:, 0] = v
        self.hist[fresh] = v[fresh, None]  # before the episode's first action, every earlier one was this
        self.changed = np.zeros(n, dtype=bool)
        if self.detect_delay and self.has_prev.any():
            self._detect(y, load, rows)
        d = self.delay
        self.valid = self.has_prev & ~self.changed
        self.applied = self.hist[np.arange(n), np.minimum(d, self.hist.shape[1] - 1)]
        self.z_prev = self.z.copy()
        eng = self.engaged
        restart = eng & ~self.valid
        if restart.any():
            self.z[restart, : State.SIZE] = y[restart]
            self.z[restart, _BIAS] = 0.0
            self.cov[restart] = np.diag(np.concatenate([self.r_var, self.q_var[_BIAS] * 100.0]))
            self.z_prev[restart] = self.z[restart]
        upd = eng & self.valid
        if upd.any():
            if self.filtering:
                self._filter(np.flatnonzero(upd), y, load, rows)
            else:
                self.z[upd, : State.SIZE] = y[upd]
        self.y_prev = y.copy()
        self.has_prev[:] = True
        out = y.copy()
        if eng.any():
            out[eng] = self._forward(np.flatnonzero(eng), load, rows)
        self.x_out = out
        return out

    def _detect(self, y: FloatArray, load: FloatArray, rows: FloatArray) -> None:
        """Score each candidate untold delay on the measured current; switch where one is clearly better."""
        idx = np.flatnonzero(self.has_prev)
        m, k = idx.size, self.max_untold + 1
        cols = self.told_delay + np.arange(k)
        volts = self.hist[idx][:, cols].reshape(m * k)
        pred = _step(
            np.repeat(self.y_prev[idx], k, axis=0),
            volts,
            np.repeat(load[idx], k),
            np.repeat(rows[idx], k, axis=0),
            self.dt,
            self.substeps,
        )[:, State.CURRENT].reshape(m, k)
        r2 = (y[idx, State.CURRENT][:, None] - pred) ** 2
        sc = SCORE_DECAY * self.score[idx] + r2
        self.score[idx] = sc
        now = self.untold[idx]
        best = np.argmin(sc, axis=1)
        cur = sc[np.arange(m), now]
        switch = (best != now) & (sc[np.arange(m), best] < SWITCH_RATIO * cur) & (cur > SWITCH_FLOOR)
        if switch.any():
            rows_sw = idx[switch]
            self.untold[rows_sw] = best[switch]
            self.changed[rows_sw] = True

    def _filter(self, idx: npt.NDArray[np.intp], y: FloatArray, load: FloatArray, rows: FloatArray) -> None:
        """One EKF step on the rows ``idx``: predict with the kernel at the applied voltage, correct with ``y``."""
        m = idx.size
        z, cov = self.z[idx], self.cov[idx]
        x0 = z[:, : State.SIZE]
        trial = np.repeat(x0[:, None, :], State.SIZE + 1, axis=1)
        for j in range(State.SIZE):
            trial[:, j + 1, j] += _FD[j]
        k1 = State.SIZE + 1
        pred = _step(
            trial.reshape(m * k1, State.SIZE),
            np.repeat(self.applied[idx], k1),
            np.repeat(load[idx], k1),
            np.repeat(rows[idx], k1, axis=0),
            self.dt,
            self.substeps,
        ).reshape(m, k1, State.SIZE)
        base = pred[:, 0]
        f = np.zeros((m, _N_AUG, _N_AUG))
        f[:, : State.SIZE, : State.SIZE] = ((pred[:, 1:] - base[:, None, :]) / _FD[:, None]).transpose(0, 2, 1)
        for j, st in enumerate(DISTURBED):
            f[:, st, State.SIZE + j] = 1.0
            f[:, State.SIZE + j, State.SIZE + j] = 1.0
        zp = np.empty((m, _N_AUG))
        zp[:, : State.SIZE] = base
        zp[:, DISTURBED] += z[:, _BIAS]
        zp[:, _BIAS] = z[:, _BIAS]
        pp = f @ cov @ f.transpose(0, 2, 1) + self.process_scale[idx, None, None] ** 2 * np.diag(self.q_var)
        s = pp[:, : State.SIZE, : State.SIZE] + np.diag(self.r_var)
        gain = np.linalg.solve(s, pp[:, : State.SIZE, :]).transpose(0, 2, 1)  # (m, 6, 5): P H' S^-1 (S symmetric)
        innov = y[idx] - zp[:, : State.SIZE]
        zn = zp + (gain @ innov[:, :, None])[:, :, 0]
        pn = pp - gain @ pp[:, : State.SIZE, :]
        # friction holds a plate the model has stuck: its speed stays exactly zero unless the sensor clearly
        # says it moves
        sd = np.sqrt(self.r_var[State.SWASH_SPEED])
        stuck = (base[:, State.SWASH_SPEED] == 0.0) & (np.abs(y[idx, State.SWASH_SPEED]) <= 3.0 * sd)
        zn[stuck, State.SWASH_SPEED] = 0.0
        self.z[idx] = zn
        self.cov[idx] = 0.5 * (pn + pn.transpose(0, 2, 1))

    def _forward(self, idx: npt.NDArray[np.intp], load: FloatArray, rows: FloatArray) -> FloatArray:
        """The estimates of rows ``idx`` carried from the measurement's time through each row's delay."""
        x = self.z[idx, : State.SIZE].copy()
        d = self.delay[idx]
        for t in range(int(d.max(initial=0))):
            go = d > t
            if not go.any():
                break
            sel = idx[go]
            # the action given d - 1 - t steps before the latest one acts over this step
            volts = self.hist[sel, d[go] - 1 - t]
            nxt = _step(x[go], volts, load[sel], rows[sel], self.dt, self.substeps)
            nxt[:, DISTURBED] += self.z[sel, _BIAS]
            x[go] = nxt
        return x

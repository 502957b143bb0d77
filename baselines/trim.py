"""Stiction trim: a planned two-step voltage pulse when the swashplate has stuck off the set value.

The swashplate sticks inside a band of drive torque, so a loop that lands it a little off the angle
that holds the set value leaves a constant speed offset: the integral action ramps the voltage slowly
through the stick band, and a PID, an LQI or a residual agent sits 0.03-0.2 rad/s off for most of the
episode (``docs/HISTORY.md``). The sampled MPC lands with no offset because it plans the pulse that moves
the plate by the right amount. :class:`StictionTrim` adds that one plan to any batched controller, as an
event-triggered sampled MPC with a two-step input:

* it passes the inner controller's action through, and watches each plant's swashplate;
* when the plate has been stuck (its speed exactly zero: the kernel's stick band) and the motor speed has
  settled (it changed by less than ``settle_tol`` a step for ``settle_steps`` steps) while the error is more
  than ``tol``, it plans. From the observed state, on the plant the controller identified (the plant estimate
  the inner controller publishes, :meth:`hydro_gym.controllers.BatchController.estimate`, as
  :class:`baselines.lqi.AdaptiveLQI` and a residual agent on it do; else the nominal plant), it simulates
  every candidate pulse: ``v_hold + d1`` for one step, ``v_hold + d2`` for the next, then ``v_hold`` (the
  voltage applied last step) for the rest of ``horizon``, with :func:`hydro_gym.dynamics.integrate`. A coarse
  grid of ``(d1, d2)`` (:data:`FIRST` x :data:`SECOND`) is refined around its best;
* the prediction it trusts is the *change* a pulse makes to the settled speed, ``y(d) - y(0)``, added to the
  measured error, so an error in the identified plant's steady-state gain cancels. The candidate with the
  smallest predicted settled error wins if the plate ends stuck and the error at least halves;
* it applies the two steps (``trimming`` marks the plants on those steps), then waits ``cooldown`` steps
  before it plans again (also after a plan that was not worth applying).

One step alone often cannot land a stuck plate: no height lies between "the plate does not move" and "it
jumps past" (``docs/HISTORY.md``); a push and a brake can. The physics is the package's kernel (nothing
restated). Batched over plants like the controllers it wraps; :meth:`reset` with a mask forgets the rows of
finished episodes.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from hydro_gym.controllers import BatchController, PlantEstimate, reset_controller
from hydro_gym.dynamics import Input, State, coefficient_rows, integrate
from hydro_gym.envs import TaskConfig
from hydro_gym.envs.spec import decode, observed_state

__all__ = ["StictionTrim", "FIRST", "SECOND"]

FloatArray = npt.NDArray[np.float64]

#: Candidate heights [V] over the holding voltage of the pulse's first and second step: a coarse grid of
#: pairs (0.2 V x 0.4 V), refined around its best (0.02 V x 0.04 V).
FIRST = np.linspace(-4.0, 4.0, 41)
SECOND = np.linspace(-4.0, 4.0, 21)


class StictionTrim(BatchController):
    """``inner``'s actions, plus a planned pulse after the swashplate sticks off the set value (see the module).

    Args:
        inner: a batched protocol controller (``predict``, ``reset``); its published plant estimate
            (:meth:`hydro_gym.controllers.BatchController.estimate`, if it has one) gives the plant.
        cfg: the task (period, voltage limit, base plant).
        tol: the speed error [rad/s] below which no pulse is planned.
        settle_steps: steps of settled speed (and stuck plate) before a plan.
        settle_tol: the largest speed change [rad/s] a step that counts as settled.
        horizon: how long [s] each candidate is simulated (the settled speed is the mean of its last 10 steps).
        cooldown: steps after a pulse before the next plan.
    """

    def __init__(
        self,
        inner: Any,
        cfg: TaskConfig,
        *,
        tol: float = 0.01,
        settle_steps: int = 4,
        settle_tol: float = 0.005,
        horizon: float = 0.3,
        cooldown: int = 20,
    ) -> None:
        self.inner = inner
        self.cfg = cfg
        self.tol, self.settle_steps, self.settle_tol = float(tol), int(settle_steps), float(settle_tol)
        self.n_horizon = max(11, round(horizon / self.cfg.dt))
        self.cooldown = int(cooldown)
        self.dt, self.max_voltage = self.cfg.dt, self.cfg.max_voltage
        self.pulses = 0  # pulses applied so far (all plants, all episodes)
        self._resize(0)

    # the wrapped controller's public attributes (its identifier, its base, its name) stay reachable; private
    # and special names do not (pickle, copy and the rollout's hooks must see the trim's own, or none)
    def __getattr__(self, name: str) -> Any:
        if name.startswith("_") or name == "inner":
            raise AttributeError(name)
        return getattr(self.inner, name)

    def _resize(self, n: int) -> None:
        self._settled = np.zeros(n, dtype=np.int64)
        self._wait = np.zeros(n, dtype=np.int64)
        self._last_speed = np.full(n, np.nan)
        self._queued = np.full(n, np.nan)
        self.trimming = np.zeros(n, dtype=bool)

    def _forget(self, mask: npt.NDArray[np.bool_] | None) -> None:
        """A new episode in the rows ``mask`` (None: every row): the inner controller forgets them, and the trim has
        no settled count, no wait, no last speed, no queued second step there."""
        reset_controller(self.inner, mask)
        m = slice(None) if mask is None else mask
        self._settled[m], self._wait[m], self._last_speed[m], self._queued[m] = 0, 0, np.nan, np.nan
        self.trimming[m] = False

    def estimate(self) -> PlantEstimate | None:
        """The inner controller's plant estimate (None if it publishes none)."""
        return self.inner.estimate() if isinstance(self.inner, BatchController) else None

    def _plant_rows(self, rows: npt.NDArray[np.intp]) -> tuple[FloatArray, FloatArray]:
        """Coefficient rows and load torques of the plants ``rows``: the inner controller's published estimate (on
        the model its identifier assumes), or the nominal plant of ``cfg`` with no load."""
        est = self.estimate()
        if est is not None and est.n == self._settled.size:
            return est.coefficient_rows(rows), est.load_torque_nm[rows].copy()
        p = self.cfg.base_params
        n = rows.size
        return coefficient_rows(p, np.full(n, p.pump_speed_rad_s), np.full(n, p.bulk_modulus_pa)), np.zeros(n)

    def _simulate(self, x: FloatArray, v_hold: FloatArray, load: FloatArray, p: FloatArray, d: FloatArray) -> Any:
        """Settled speed and end-stuck flag of each plant (rows) under each two-step pulse ``d[..., 0:2]`` (columns)."""
        m, k = x.shape[0], d.shape[1]
        xs = np.repeat(x, k, axis=0)
        ps = np.repeat(p, k, axis=0)
        u = np.zeros((m * k, Input.SIZE))
        u[:, Input.LOAD_TORQUE] = np.repeat(load, k)
        hold = np.repeat(v_hold, k)
        tail = []
        for j in range(self.n_horizon):
            u[:, Input.VOLTAGE] = (
                np.clip(hold + d[:, :, j].reshape(-1), -self.max_voltage, self.max_voltage) if j < 2 else hold
            )
            xs = integrate(xs, u, ps, dt=self.dt)
            if j >= self.n_horizon - 10:
                tail.append(xs[:, State.MOTOR_SPEED].copy())
        settled = np.mean(tail, axis=0).reshape(m, k)
        stuck = (xs[:, State.SWASH_SPEED] == 0.0).reshape(m, k)
        return settled, stuck

    def _best(
        self, x: FloatArray, v_hold: FloatArray, load: FloatArray, p: FloatArray, e_now: FloatArray, d: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """The candidate of ``d`` ``(m, k, 2)`` with the smallest predicted settled error, and that error."""
        m = x.shape[0]
        y, stuck = self._simulate(x, v_hold, load, p, np.concatenate([np.zeros((m, 1, 2)), d], axis=1))
        # the change a pulse makes, added to the measured error: the identified plant's gain error cancels
        pred = np.where(stuck[:, 1:], np.abs(e_now[:, None] - (y[:, 1:] - y[:, :1])), np.inf)
        j = np.argmin(pred, axis=1)
        return d[np.arange(m), j], pred[np.arange(m), j]

    def _plan(self, rows: npt.NDArray[np.intp], sig: dict[str, FloatArray]) -> tuple[FloatArray, npt.NDArray[np.bool_]]:
        """The two-step pulse [V] over the holding voltage ``(m, 2)`` for plants ``rows``, and where it is worth it."""
        x = observed_state(sig)[rows]
        v_hold = sig["prev_action"][rows] * self.max_voltage
        e_now = sig["reference"][rows] - sig["motor_speed"][rows]
        p, load = self._plant_rows(rows)
        m = rows.size
        g1, g2 = np.meshgrid(FIRST, SECOND, indexing="ij")
        coarse = np.broadcast_to(np.stack([g1.ravel(), g2.ravel()], axis=1), (m, g1.size, 2))
        best, _ = self._best(x, v_hold, load, p, e_now, coarse)
        s1, s2 = FIRST[1] - FIRST[0], SECOND[1] - SECOND[0]
        f1, f2 = np.meshgrid(np.linspace(-s1, s1, 11), np.linspace(-s2, s2, 11), indexing="ij")
        fine = best[:, None, :] + np.stack([f1.ravel(), f2.ravel()], axis=1)[None]
        best, err = self._best(x, v_hold, load, p, e_now, fine)
        worth = np.isfinite(err) & (err < 0.5 * np.abs(e_now))
        return best, worth

    def act(self, obs: npt.NDArray[Any], deterministic: bool = True) -> FloatArray:
        """The inner controller's action, with a planned pulse where a plant's plate stuck off the set value."""
        batch = np.asarray(obs, dtype=np.float32)
        action, _ = self.inner.predict(batch, deterministic=deterministic)
        n = batch.shape[0]
        out = np.array(action, dtype=np.float64).reshape(n, -1)
        sig = decode(batch)
        speed = sig["motor_speed"]
        calm = (sig["swash_speed"] == 0.0) & (np.abs(speed - self._last_speed) < self.settle_tol)
        self._last_speed = speed.copy()
        self._settled = np.where(calm, self._settled + 1, 0)
        self._wait = np.maximum(self._wait - 1, 0)
        volts = np.full(n, np.nan)
        second = np.isfinite(self._queued)  # the second step of last step's pulse
        volts[second] = self._queued[second]
        self._queued[second] = np.nan
        due = (self._settled >= self.settle_steps) & (self._wait == 0) & (np.abs(sig["error"]) > self.tol) & ~second
        if due.any():
            rows = np.flatnonzero(due)
            pulse, worth = self._plan(rows, sig)
            self._wait[rows] = self.cooldown
            rows, pulse = rows[worth], pulse[worth]
            hold = sig["prev_action"][rows] * self.max_voltage
            volts[rows] = hold + pulse[:, 0]
            self._queued[rows] = hold + pulse[:, 1]
            self._settled[rows] = 0
            self.pulses += rows.size
        self.trimming = np.isfinite(volts)
        out[self.trimming, 0] = volts[self.trimming] / self.max_voltage
        return out

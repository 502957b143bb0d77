"""Online identification of the plant: a batched recursive Gauss-Newton estimate through the plant kernel.

:class:`KernelIdentifier` estimates the pump speed, the bulk modulus and the load torque of each plant from
consecutive observations and the applied voltage, and publishes them as a
:class:`hydro_gym.controllers.PlantEstimate` (:meth:`KernelIdentifier.estimate`). The adaptive MPC
(:mod:`baselines.mpc`) and the adaptive LQI (:mod:`baselines.lqi`) run on it.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from hydro_gym.controllers import PlantEstimate
from hydro_gym.dynamics import State, coefficient_rows, integrate_inplace
from hydro_gym.envs.config import TaskConfig

__all__ = ["KernelIdentifier"]

FloatArray = npt.NDArray[np.float64]

# Kernel calls with fewer rows than this stay on the serial kernel (one core); the threaded one
# only pays off when cores are free, and the timing claim is "one core".
_SERIAL_CHUNK = 500


def _integrate_rows(x: FloatArray, u: FloatArray, p: FloatArray, dt: float, substeps: int) -> None:
    """integrate_inplace over row chunks small enough for the serial kernel."""
    n = x.shape[0]
    if n <= _SERIAL_CHUNK:
        integrate_inplace(x, u, p, dt, substeps)
        return
    shared = p.shape[0] == 1
    for a in range(0, n, _SERIAL_CHUNK):
        b = min(n, a + _SERIAL_CHUNK)
        integrate_inplace(x[a:b], u[a:b], p if shared else p[a:b], dt, substeps)


class KernelIdentifier:
    """Batched recursive Gauss-Newton estimate of pump speed, bulk modulus and load torque.

    Each step predicts the observed transition ``x_k -> x_{k+1}`` under the applied voltage through
    the plant kernel, at the current estimate and at three perturbed estimates (one kernel call of
    4 N rows), and corrects the estimate by an extended-Kalman (recursive least squares) update on
    the pressure and motor-speed residuals. The model is the plant's own, so the residual at the
    true parameters is only the float32 rounding of the observation, and the estimate converges
    as soon as the transition excites it: eq (29) is linear in beta Kp and beta (the pump speed
    enters through Kp), eq (30) in the load torque.

    Args:
        cfg: the env configuration (base plant, period).
        n: batch size.
        free: which of (pump speed, bulk modulus, load) are estimated.
        pump0, beta0: initial estimates [rad/s], [Pa] (default: centre of the randomisation box).
        iterations: Gauss-Newton iterations per update (iterated EKF).
    """

    #: finite-difference steps: pump [rad/s], bulk [GPa], load [N m]
    _FD = np.array([0.5, 0.01, 0.005])
    #: residual noise: pressure [Pa], motor speed [rad/s]
    _NOISE = np.array([2.0e3, 2.0e-3])
    #: parameter random walk per step (load changes as pulses)
    _WALK = np.array([0.5, 0.02, 0.05])
    _LO = np.array([50.0, 0.2, -50.0])
    _HI = np.array([600.0, 20.0, 50.0])

    def __init__(
        self,
        cfg: TaskConfig,
        n: int,
        free: tuple[bool, bool, bool] = (True, True, True),
        pump0: float | None = None,
        beta0: float | None = None,
        iterations: int = 1,
    ) -> None:
        self.cfg = cfg
        self.free = np.array(free, dtype=bool)
        self.iterations = iterations
        #: residual noise of the update (pressure [Pa], motor speed [rad/s]); a controller told of sensor
        #: noise raises it (baselines.estimator.StateEstimator.identifier_noise), which slows the adaptation
        self.noise = self._NOISE.copy()
        p0 = float(np.mean(cfg.pump_speed_range)) if pump0 is None else pump0
        b0 = float(np.mean(cfg.bulk_modulus_range)) if beta0 is None else beta0
        self.theta0 = np.array([p0, b0 / 1e9, 0.0])
        half = np.array(
            [
                0.5 * (cfg.pump_speed_range[1] - cfg.pump_speed_range[0]),
                0.5 * (cfg.bulk_modulus_range[1] - cfg.bulk_modulus_range[0]) / 1e9,
                max(cfg.max_load_torque, 1.0),
            ]
        )
        # a prior of two half-widths: plants outside the box are reachable, not excluded
        self.cov0 = np.diag((2.0 * half) ** 2 * self.free)
        self.n = 0
        self.resize(n)

    def resize(self, n: int) -> None:
        """Start over for ``n`` plants."""
        self.n = n
        self.theta = np.repeat(self.theta0[None, :], n, axis=0)
        self.cov = np.repeat(self.cov0[None, :, :], n, axis=0)

    def reset(self, mask: npt.NDArray[np.bool_] | None = None) -> None:
        """Forget the estimates of all plants, or of those where ``mask`` is true."""
        m = np.ones(self.n, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
        self.theta[m] = self.theta0
        self.cov[m] = self.cov0

    def set(self, pump_speed: FloatArray | None = None, bulk_modulus: FloatArray | None = None) -> None:
        """Fix the pump speed and/or bulk modulus (the oracle)."""
        if pump_speed is not None:
            self.theta[:, 0] = pump_speed
        if bulk_modulus is not None:
            self.theta[:, 1] = np.asarray(bulk_modulus) / 1e9

    def estimate(self) -> PlantEstimate:
        """The estimates of every plant, published (a snapshot: later updates do not change it)."""
        th = self.theta
        # a collapsed variance can come out a rounding error below zero: that is certainty, not NaN
        std = np.sqrt(np.maximum(np.diagonal(self.cov, axis1=1, axis2=2), 0.0))
        return PlantEstimate(
            pump_speed_rad_s=th[:, 0].copy(),
            bulk_modulus_gpa=th[:, 1].copy(),
            load_torque_nm=th[:, 2].copy(),
            std=std,
            prior=self.theta0.copy(),
            prior_std=np.sqrt(np.diagonal(self.cov0)).copy(),
            base_params=self.cfg.base_params,
        )

    def rows(self, theta: FloatArray | None = None) -> FloatArray:
        """Kernel coefficient rows of the estimates."""
        th = self.theta if theta is None else theta
        return coefficient_rows(self.cfg.base_params, th[:, 0], th[:, 1] * 1e9)

    def update(self, x0: FloatArray, voltage: FloatArray, x1: FloatArray, active: npt.NDArray[np.bool_]) -> None:
        """One recursive update from the transitions ``x0 -> x1`` under ``voltage`` (plants where ``active``)."""
        if not self.free.any() or not active.any():
            return
        idx = np.flatnonzero(active)
        m = idx.size
        prior = self.theta[idx]
        cov = self.cov[idx] + np.diag(self._WALK**2 * self.free)
        y = x1[idx][:, [State.PRESSURE, State.MOTOR_SPEED]]
        x0i = np.repeat(x0[idx], 4, axis=0)
        vi = np.repeat(voltage[idx], 4)
        th = prior
        for _ in range(self.iterations):
            # iterated EKF: re-linearise the one-step map at the latest estimate (the map is far from
            # linear in beta over a 5 ms step on a stiff plant: 1-2 rad of the hydraulic mode)
            trial = np.repeat(th[:, None, :], 4, axis=1)  # (m, 4, 3): estimate, then one perturbation each
            for j in range(3):
                trial[:, j + 1, j] += self._FD[j]
            trial = trial.reshape(4 * m, 3)
            x = np.ascontiguousarray(x0i)
            u = np.empty((4 * m, 2))
            u[:, 0] = vi
            u[:, 1] = trial[:, 2]
            _integrate_rows(x, u, self.rows(trial), self.cfg.dt, self.cfg.substeps)
            pred = x[:, [State.PRESSURE, State.MOTOR_SPEED]].reshape(m, 4, 2)
            jac = (pred[:, 1:] - pred[:, :1]).transpose(0, 2, 1) / self._FD / self.noise[:, None]  # (m, 2, 3)
            jac = jac * self.free
            r = (y - pred[:, 0]) / self.noise - (jac @ (prior - th)[:, :, None])[:, :, 0]
            s = jac @ cov @ jac.transpose(0, 2, 1) + np.eye(2)
            gain = cov @ jac.transpose(0, 2, 1) @ np.linalg.inv(s)  # (m, 3, 2)
            th = np.clip(prior + (gain @ r[:, :, None])[:, :, 0], self._LO, self._HI)
        cov = cov - gain @ jac @ cov
        self.theta[idx] = np.clip(th, self._LO, self._HI)
        self.cov[idx] = 0.5 * (cov + cov.transpose(0, 2, 1))

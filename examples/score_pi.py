"""Score a hand-written PI controller on the benchmark: a speed PI sets the swashplate angle, a P loop holds it.

Run: ``python examples/score_pi.py`` (every suite in full, about a minute); ``HYDRO_GYM_EXAMPLE_SUITE=quick``
scores the first episodes of each suite only.
"""

import os

import numpy as np

from hydro_gym.benchmark import evaluate
from hydro_gym.envs.spec import ANGLE_SCALE, SPEED_SCALE, Obs


class SpeedPI:
    def __init__(self, dt, kp=5e-4, ki=0.03, k_angle=3.0, angle_limit=0.26):  # rad per rad/s, per rad, 1/rad
        self.dt, self.kp, self.ki, self.k_angle, self.limit = dt, kp, ki, k_angle, angle_limit
        self.integral = np.zeros(1)  # rad/s * s, one per plant of the batch

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        rows = np.atleast_2d(obs)  # (N, 9): one row per plant
        error = rows[:, Obs.ERROR] * SPEED_SCALE  # rad/s
        self.integral = np.clip(self.integral + error * self.dt, -self.limit / self.ki, self.limit / self.ki)
        angle_ref = np.clip(self.kp * error + self.ki * self.integral, -self.limit, self.limit)  # rad
        action = np.clip(self.k_angle * (angle_ref - rows[:, Obs.SWASH_ANGLE] * ANGLE_SCALE), -1.0, 1.0)
        return action.reshape(np.shape(obs)[:-1] + (1,)).astype(np.float32), state

    def reset(self, mask=None):
        self.integral = np.zeros(1) if mask is None else np.where(mask, 0.0, self.integral)


card = evaluate(lambda cfg: SpeedPI(cfg.dt), suite=os.environ.get("HYDRO_GYM_EXAMPLE_SUITE", "standard"), name="pi")
print(card.table())

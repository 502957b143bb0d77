r"""``train.py`` with the action-rate price refunded while the set value moves (docs/HISTORY.md; not shipped).

The env's action-rate term costs ``w_action_rate |a - a'|`` per step whether the policy dithers on a noisy sensor
or follows a sine. This script refunds ``w |a - a'| dr / (dr + spare)`` of it in training only, ``dr`` the set
value's change over the step [rad/s] (0 on a held set value: no refund; about 0.9 of it at the sine's fastest, 0.47
rad/s a step, with ``spare`` 0.05), by patching :class:`agents.shaping.VecTimeWeightedError` (the native vector
env's shaping wrapper, which sees each env's info) before ``train.py`` runs. ``W_RATE`` must be the run's
``w_action_rate``. The runs of docs/HISTORY.md, "PPO: sparing a moving set value", then
``python -m report.design_eval RUN --plants 40 --load-plants 20 --real 40 --moving 20``::

    W_RATE=2.0 SPARE=0.05 python docs/ppo_rate_spare.py --seed S --out RUN \
        --env-kwargs '{"w_action_rate": 2.0, "w_overshoot": 80.0}' --no-report --torch-threads 1
"""

from __future__ import annotations

import os
import runpy
import sys
from typing import Any

import numpy as np

import agents.shaping as shaping

#: the run's ``w_action_rate`` (no default: a refund of another weight than the run's would be silently wrong)
W_RATE = float(os.environ["W_RATE"]) if "W_RATE" in os.environ else None
SPARE = float(os.environ.get("SPARE", "0.05"))
_step_wait = shaping.VecTimeWeightedError.step_wait


def _step_async(self: Any, actions: Any) -> None:
    self._act = np.clip(np.asarray(actions, dtype=np.float64).reshape(self.num_envs), -1.0, 1.0)
    self.venv.step_async(actions)


def _refunded_step_wait(self: Any) -> Any:
    obs, rewards, dones, infos = _step_wait(self)
    if not hasattr(self, "_prev_action"):
        self._prev_action = np.zeros(self.num_envs)
        self._prev_ref = np.full(self.num_envs, np.nan)
    ref = np.array([float(i["reference"]) for i in infos])
    dr = np.nan_to_num(np.abs(ref - self._prev_ref), nan=0.0)
    du = np.abs(self._act - self._prev_action)
    rewards = rewards + (W_RATE * du * dr / (dr + SPARE)).astype(np.float32)
    self._prev_action = np.where(dones, 0.0, self._act)
    self._prev_ref = np.where(dones, np.nan, ref)
    return obs, rewards, dones, infos


if __name__ == "__main__":
    if W_RATE is None:
        sys.exit("ppo_rate_spare.py: set W_RATE to the run's w_action_rate (e.g. W_RATE=2.0)")
    shaping.VecTimeWeightedError.step_async = _step_async  # type: ignore[method-assign]
    shaping.VecTimeWeightedError.step_wait = _refunded_step_wait  # type: ignore[method-assign]
    sys.argv = ["train.py", *sys.argv[1:]]
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    runpy.run_path(os.path.join(root, "train.py"), run_name="__main__")

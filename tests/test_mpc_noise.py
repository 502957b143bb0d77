"""The sampled MPC under declared sensor noise: settled plants hold one voltage (baselines/mpc.py, _noise_hold)."""

from __future__ import annotations

import dataclasses

import numpy as np

from baselines.mpc import mpc_adaptive, mpc_oracle
from baselines.mpc_tuning import default_tuning
from hydro_gym.benchmark.scoring import aggregate, score_suite
from hydro_gym.benchmark.suites import build_suites
from hydro_gym.envs.config import TaskConfig

_COUNTS = {"heldout": 1, "noisy": 4, "delayed": 0, "drift": 0, "sine": 0, "load": 0, "tracking": 0, "out_of_box": 0}


def test_hold_only_under_declared_noise() -> None:
    """The ideal drive never holds (its code path is the one without the mechanism); the noisy suite's does."""
    assert not mpc_adaptive(TaskConfig(), 0).noise_hold
    assert not mpc_oracle(TaskConfig(), 0).noise_hold
    suite = build_suites(_COUNTS)["noisy"]
    assert mpc_adaptive(suite.controller_config, 0).noise_hold
    off = dataclasses.replace(default_tuning("adaptive"), noise_hold=False)
    assert not mpc_adaptive(suite.controller_config, 0, tuning=off).noise_hold


def test_noisy_settled_chatter_and_error() -> None:
    """Four episodes of the noisy suite: the settled voltage stops chattering on the estimate's wander.

    Without the hold (``noise_hold=False``) these episodes give rms_action_change 0.078 and rms_error_settled
    0.98 rad/s (limit cycles on two of four); with it 0.018 and 0.81 (the remaining error is mostly the approach
    after the first entry into the 2 % band, before the plant settles, and offsets under the mean's resolution).
    """
    suite = build_suites(_COUNTS)["noisy"]
    rows, _ = score_suite(mpc_adaptive(suite.controller_config, 0), suite)
    m = aggregate([rows])["metrics"]
    assert np.isfinite(m["itae"])
    assert m["rms_action_change"] < 0.035, m
    assert m["rms_error_settled"] < 0.9, m

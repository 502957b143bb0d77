"""baselines.lqi: the gains stabilise the linear model they were computed on, and the loop tracks the nominal plant."""

from __future__ import annotations

import numpy as np

from baselines.lqi import LQI
from hydro_gym.dynamics import State
from hydro_gym.envs import TaskConfig
from report.registry import load_controller
from report.run import run_scenario, score
from report.scenarios import build_scenarios


def test_gains_are_finite_and_odd_in_the_set_value():
    c = LQI()
    assert np.isfinite(c.k).all() and c.k.shape == (len(c.grid), 6)
    # the plant is odd-symmetric: a set value and its mirror get the same gains and mirrored operating points
    np.testing.assert_allclose(c.k[0], c.k[-1], rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(c.x_op[0], -c.x_op[-1], rtol=1e-9)
    assert c.x_op[-1, State.MOTOR_SPEED] == c.grid[-1]


def test_nominal_step_settles_and_the_row_is_registered():
    ctrl = load_controller("lqi", cfg=TaskConfig())
    assert isinstance(ctrl, LQI)
    sc = build_scenarios(1, 0)["nominal"]
    (m,) = [score(x, sc, i) for i, x in enumerate(run_scenario(ctrl, sc))]
    assert m["settled"] == 1.0 and m["itae"] < 1.0 and m["steady_state_error"] < 0.5
    assert m["rms_action_change"] < 0.05


def test_reset_forgets_the_integrator_and_prefilter_per_row():
    c = LQI()
    sig = {"reference": np.array([50.0, -50.0]), "current": np.zeros(2), "swash_speed": np.zeros(2),
           "swash_angle": np.zeros(2), "pressure": np.zeros(2), "motor_speed": np.zeros(2)}  # fmt: skip
    for _ in range(20):
        c.voltage(sig)
    assert (np.abs(c._z) > 0).all()
    c.reset(np.array([True, False]))
    assert c._z[0] == 0.0 and c._z[1] != 0.0 and np.isnan(c._ref[0]) and np.isfinite(c._ref[1])

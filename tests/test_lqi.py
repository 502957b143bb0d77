"""baselines.lqi: the gains stabilise the linear model they were computed on, and the loop tracks the nominal plant."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from baselines.lqi import ADAPTIVE_BRYSON, LQI, AdaptiveLQI, lqi, lqi_gains
from hydro_gym.benchmark.scoring import run_suite, score
from hydro_gym.benchmark.suites import Suite, build_suites
from hydro_gym.dynamics import State, coefficient_rows
from hydro_gym.envs import TaskConfig
from hydro_gym.envs.spec import OBS_SIZE, SPEED_SCALE, Obs
from hydro_gym.equilibrium import operating_point
from report.registry import load_controller


def test_gains_are_finite_and_odd_in_the_set_value():
    c = LQI(TaskConfig().base_params, dt=TaskConfig().dt, max_voltage=TaskConfig().max_voltage)
    assert np.isfinite(c.k).all() and c.k.shape == (len(c.grid), 6)
    # the plant is odd-symmetric: a set value and its mirror get the same gains and mirrored operating points
    np.testing.assert_allclose(c.k[0], c.k[-1], rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(c.x_op[0], -c.x_op[-1], rtol=1e-9)
    assert c.x_op[-1, State.MOTOR_SPEED] == c.grid[-1]


def test_nominal_step_settles():
    ctrl = lqi(TaskConfig())
    assert isinstance(ctrl, LQI)
    sc = build_suites({"heldout": 1, "load": 0})["nominal"]
    (m,) = [score(x, sc, i) for i, x in enumerate(run_suite(ctrl, sc))]
    assert m["settled"] == 1.0 and m["itae"] < 1.0 and m["steady_state_error"] < 0.5
    assert m["rms_action_change"] < 0.05


def test_reset_forgets_the_integrator_and_prefilter_per_row():
    c = LQI(TaskConfig().base_params, dt=TaskConfig().dt, max_voltage=TaskConfig().max_voltage)
    sig = {"reference": np.array([50.0, -50.0]), "current": np.zeros(2), "swash_speed": np.zeros(2),
           "swash_angle": np.zeros(2), "pressure": np.zeros(2), "motor_speed": np.zeros(2)}  # fmt: skip
    for _ in range(20):
        c.voltage(sig)
    assert (np.abs(c._z) > 0).all()
    c.reset(np.array([True, False]))
    assert c._z[0] == 0.0 and c._z[1] != 0.0 and np.isnan(c.prefilter._raw[0]) and np.isfinite(c.prefilter._raw[1])


# --- the adaptive LQI (scheduled on the identified plant) ------------------------------------------
_SMALL = {"pump_grid": [180.0, 260.0], "bulk_grid": [2.0e9, 5.0e9], "grid": [10.0, 30.0, 50.0, 70.0]}


def test_adaptive_gain_at_a_node_is_lqi_gains_there():
    c = AdaptiveLQI(TaskConfig(), **_SMALL)
    w, b, r = 260.0, 2.0e9, 30.0
    c.ident.set(np.array([w]), np.array([b]))  # the identifier fed the true plant
    k_node, x_node, _ = lqi_gains(
        replace(TaskConfig().base_params, pump_speed_rad_s=w, bulk_modulus_pa=b), [r, -r], c.dt, ADAPTIVE_BRYSON
    )
    theta = np.repeat(c.ident.theta, 2, axis=0)
    k = c.gains(np.array([r, -r]), plant=theta)
    np.testing.assert_array_equal(k[0], k_node[0])  # exact: interpolation weights 1 and 0
    np.testing.assert_allclose(k[1], k_node[1], rtol=1e-6, atol=1e-9)  # the odd plant: K(-r) = K(r)
    # between nodes it interpolates: the gain at the middle set value lies between its neighbours'
    mid = c.gains(np.array([40.0]), plant=theta[:1])[0]
    lo, hi = c.table[1, 0, 1], c.table[1, 0, 2]
    assert np.all((mid >= np.minimum(lo, hi) - 1e-12) & (mid <= np.maximum(lo, hi) + 1e-12))


def _off_nominal_step(ctrl):
    sc = Suite(
        "off_nominal", "a 50 rad/s step on pump 240 rad/s, bulk 4 GPa, 1 s",
        {"domain_randomization": False, "episode_seconds": 1.0},
        [{"reference": 50.0, "pump_speed": 240.0, "bulk_modulus": 4.0e9, "load_torque": 0.0,
          "initial_state": [0.0] * State.SIZE}],
    )  # fmt: skip
    sc.seeds = [0]
    (s,) = run_suite(ctrl, sc)
    return s


def test_adaptive_identifies_an_off_nominal_plant_and_tracks_it():
    ctrl = load_controller("lqi_adaptive")
    assert isinstance(ctrl, AdaptiveLQI)
    s = _off_nominal_step(ctrl)
    # the schedule (not only the identifier) moved from the box centre (200 rad/s, 3 GPa) to the plant
    np.testing.assert_allclose(ctrl.plant[0, :2], [240.0, 4.0], rtol=0.03)
    np.testing.assert_allclose(ctrl.ident.theta[0, :2], [240.0, 4.0], rtol=0.03)
    assert abs(ctrl.plant[0, 2]) < 0.05  # no load, none identified (N m)
    # its operating point is the true plant's at the set value (the table holds no physics of its own)
    true = coefficient_rows(TaskConfig().base_params, 240.0, 4.0e9)
    x_true, _ = operating_point(true, 50.0, 0.0)
    x_est, _ = operating_point(ctrl.ident.rows(ctrl.plant), 50.0, ctrl.plant[:, 2])
    np.testing.assert_allclose(x_est[0, State.SWASH_ANGLE], x_true[0, State.SWASH_ANGLE], rtol=0.03)
    # the last 0.2 s within 0.1 rad/s (measured: 6e-5; 1.9 with the identifier switched off, the
    # schedule left at the box centre), where the nominal lqi is still 0.6 rad/s off
    err = np.abs(s["reference"] - s["motor_speed"])
    assert err[-40:].max() < 0.1
    s_nominal = _off_nominal_step(lqi(TaskConfig()))
    assert np.abs(s_nominal["reference"] - s_nominal["motor_speed"])[-40:].max() > 0.3


def test_adaptive_reset_forgets_only_the_masked_plants():
    c = AdaptiveLQI(TaskConfig(), **_SMALL)
    obs = np.zeros((2, OBS_SIZE), dtype=np.float32)
    obs[:, Obs.REFERENCE] = 50.0 / SPEED_SCALE
    for _ in range(10):
        act, _ = c.predict(obs)
        obs[:, Obs.PREV_ACTION] = act[:, 0]
        obs[:, Obs.SWASH_SPEED] += 0.05  # some motion for the identifier to see
        obs[:, Obs.PRESSURE] += 0.01
    c.ident.theta[:, 0] = [210.0, 190.0]  # as if identified
    c.plant[:] = c.ident.theta
    before = (c.ident.theta.copy(), c.ident.cov.copy(), c.plant.copy(), np.array(c._z), np.array(c.prefilter._raw))
    assert np.all(np.abs(before[3]) > 0) and c.has_prev.all()
    c.reset(np.array([True, False]))
    np.testing.assert_array_equal(c.ident.theta[0], c.ident.theta0)
    np.testing.assert_array_equal(c.ident.cov[0], c.ident.cov0)
    np.testing.assert_array_equal(c.plant[0], c.ident.theta0)
    assert c._z[0] == 0.0 and np.isnan(c.prefilter._raw[0]) and not c.has_prev[0]
    # the other plant keeps its estimate, covariance, schedule, integrator and prefilter
    np.testing.assert_array_equal(c.ident.theta[1], before[0][1])
    np.testing.assert_array_equal(c.ident.cov[1], before[1][1])
    np.testing.assert_array_equal(c.plant[1], before[2][1])
    assert c._z[1] == before[3][1] and c.prefilter._raw[1] == before[4][1] and c.has_prev[1]


def test_the_settled_hold_by_hand():
    """A settled row (its error and mean within the band, the plate at rest, the set value unchanged) gets the
    hold's own last output again; a fresh row, a moving plate or a changed set value does not hold; a held row
    releases when its mean error leaves three bands, at once when its error leaves ten, and when it is no longer
    active; a mask of another batch size starts the memory over."""
    from baselines.lqi import SettledHold

    h = SettledHold(0.1)
    on, ref = np.ones(3, dtype=bool), np.full(3, 40.0)
    rest = np.array([0.0, 0.0, 0.01])  # the third plate moves
    first = h(np.array([2.0, 2.5, 3.0]), np.full(3, 0.05), rest, ref, on)
    np.testing.assert_array_equal(first, [2.0, 2.5, 3.0])  # no previous set value: nothing holds
    out = h(np.ones(3), np.full(3, 0.05), rest, ref, on)
    np.testing.assert_array_equal(out, [2.0, 2.5, 1.0])  # the last outputs again, where the plate is at rest
    # held rows keep their voltage whatever the law says, within three bands of mean error
    out = h(np.full(3, 5.0), np.array([0.2, 0.2, 0.0]), rest, ref, on)
    np.testing.assert_array_equal(out, [2.0, 2.5, 5.0])
    # an error beyond ten bands releases at once; a changed set value releases; the third plate came to rest
    out = h(np.full(3, 7.0), np.array([1.5, 0.05, 0.0]), np.zeros(3), np.array([40.0, 41.0, 40.0]), on)
    np.testing.assert_array_equal(out, [7.0, 7.0, 5.0])
    # a row no longer active releases
    out = h(np.full(3, 8.0), np.zeros(3), np.zeros(3), np.array([40.0, 41.0, 40.0]), np.array([True, True, False]))
    np.testing.assert_array_equal(out[2], 8.0)
    # a mean error drifting past three bands releases a held row
    h.reset()
    for _ in range(2):
        h(np.ones(1), np.zeros(1), np.zeros(1), ref[:1], on[:1])
    assert h.holding[0]
    k = 0  # steps until the law's 9 V passes again (bounded, so a hold that never releases fails, not hangs)
    while h(np.full(1, 9.0), np.full(1, 0.5), np.zeros(1), ref[:1], on[:1])[0] != 9.0 and k < 100:
        k += 1
    assert 5 <= k <= 40 and h.mean[0] > 0.3 and not h.holding[0]
    # a mask of another batch size starts the memory over at that size
    h(np.ones(3), np.zeros(3), np.zeros(3), ref, on)
    h.reset(np.array([True, False, False, False, False]))
    assert np.shape(h.holding) == (5,) and not np.any(h.holding)
    # rows not active never hold
    h.reset()
    for _ in range(3):
        out = h(np.full(3, 4.0), np.zeros(3), np.zeros(3), ref, np.zeros(3, dtype=bool))
    np.testing.assert_array_equal(out, [4.0, 4.0, 4.0])


def test_the_adaptive_lqi_does_not_hunt_under_the_untold_delay():
    """Four design plants of ``delayed`` (two untold steps of loop delay) on which the adaptive LQI hunted through
    stick-slip before its settled hold: with the hold none limit-cycles, without it (``hold = None``) at least three
    do; on the ideal drive its actions do not depend on the hold; ``reset`` with a mask releases those rows."""
    import dataclasses

    from hydro_gym.conditions import Conditions
    from hydro_gym.metrics import limit_cycle
    from report.design_eval import DESIGN_SEED

    sizes = dict.fromkeys(("heldout", "load", "noisy", "tracking", "out_of_box", "sine", "real_drive", "drift"), 0)
    full = build_suites({**sizes, "delayed": 100}, heldout_seed=DESIGN_SEED)["delayed"]
    pick = [27, 71, 90, 98]
    suite = dataclasses.replace(full, episodes=[full.episodes[i] for i in pick], seeds=[full.seeds[i] for i in pick])
    flags = {}
    for held in (True, False):
        ctrl = load_controller("lqi_adaptive", 0, suite.controller_config)
        assert ctrl.hold is not None and ctrl.hold.band == 0.1
        if not held:
            ctrl.hold = None
        flags[held] = [
            limit_cycle(x["time"], x["motor_speed"], x["reference"])["limit_cycle"] for x in run_suite(ctrl, suite)
        ]
    assert flags[True] == [0.0] * 4
    assert sum(flags[False]) >= 3
    # on the ideal drive (the same episodes without their delays) the estimator never engages: the same actions
    ideal = dataclasses.replace(suite, env_kwargs={**suite.env_kwargs, "conditions": Conditions()})
    runs = []
    for held in (True, False):
        ctrl = load_controller("lqi_adaptive", 0, ideal.controller_config)
        if not held:
            ctrl.hold = None
        runs.append(run_suite(ctrl, ideal))
    for a, b in zip(*runs, strict=True):
        np.testing.assert_array_equal(a["action"], b["action"])
    # a reset with a mask releases the masked rows of the hold
    ctrl = load_controller("lqi_adaptive", 0, suite.controller_config)
    assert ctrl.hold is not None
    ctrl.reset(np.array([False, False]))  # a batch of two
    ctrl.hold.holding = np.array([True, True])
    ctrl.reset(np.array([True, False]))
    np.testing.assert_array_equal(ctrl.hold.holding, [False, True])


def test_the_gains_linearise_outside_a_wide_karnopp_window():
    """A plant whose Karnopp window is wider than the default (0.01 rad/s) still gets finite gains: the
    linearisation point is outside the window, on the slipping branch (inside it the plate is stuck, the
    voltage does not reach the speed and the Riccati equation has no solution)."""
    wide = replace(TaskConfig().base_params, stick_window_rad_s=0.01)
    k, _, _ = lqi_gains(wide, [20.0, -40.0], 0.005)
    assert np.all(np.isfinite(k))
    k0, _, _ = lqi_gains(TaskConfig().base_params, [20.0, -40.0], 0.005)
    assert np.all(np.sign(k[:, State.MOTOR_SPEED]) == np.sign(k0[:, State.MOTOR_SPEED]))

"""Tests of the sampled MPC baseline (baselines/mpc.py): identification, protocol, limits, closed loop.

Plants here are chosen by hand or drawn from small seeds, never from the report's held-out seed.
"""

from __future__ import annotations

import numpy as np
import pytest

from baselines import mpc
from hydro_gym.envs import make
from hydro_gym.envs.config import TaskConfig

#: (pump speed rad/s, bulk modulus Pa): inside the box, and outside it on every side
PLANTS_IN = [(160.0, 1.5e9), (240.0, 4.5e9)]
PLANTS_OUT = [(120.0, 0.6e9), (300.0, 8.0e9), (130.0, 7.0e9)]


def _envs(plants, reference, episode_seconds=2.0):
    envs, obs = [], []
    for k, (pump, beta) in enumerate(plants):
        env = make("HydroSpeed-v0", domain_randomization=False, episode_seconds=episode_seconds)
        ref = reference[k] if isinstance(reference, (list, tuple)) else reference
        o, _ = env.reset(
            seed=k,
            options={
                "pump_speed": pump,
                "bulk_modulus": beta,
                "reference": ref,
                "load_torque": 0.0,
                "initial_state": [0.0] * 5,
            },
        )
        envs.append(env)
        obs.append(o)
    return envs, np.stack(obs)


def _run(ctrl, envs, obs, steps):
    actions = []
    start = np.ones(len(envs), dtype=bool)
    for _ in range(steps):
        a, _ = ctrl.predict(obs, episode_start=start)
        start[:] = False
        actions.append(a.copy())
        for i, env in enumerate(envs):
            obs[i] = env.step(a[i])[0]
    return np.array(actions)


@pytest.mark.parametrize(
    ("plants", "steps", "pump_rtol", "beta_rtol"),
    [(PLANTS_IN, 30, 0.01, 0.02), (PLANTS_OUT, 45, 0.025, 0.15)],
    ids=["inside_box", "outside_box"],
)
def test_identification_recovers_pump_speed_and_bulk_modulus(plants, steps, pump_rtol, beta_rtol):
    """After 0.15 s of a step from rest: pump speed within 1 % and bulk modulus within 2 % inside the box.

    Outside it, after 0.225 s: pump speed within 2.5 %, bulk modulus within 15 %. The slow, soft 120 rad/s /
    0.6 GPa plant is the last: +5.2 % at 0.15 s, exact at 0.225 s (the robust hypotheses keep inside the box and
    excite it less; until 0.9.2, when its first moves were planned on the box's edge instead of its estimate, +1.0 %
    at 0.15 s). The worst bulk is the stiff, slow 130 rad/s / 7 GPa plant at about -10 %.
    """
    ctrl = mpc.mpc_adaptive(TaskConfig())
    envs, obs = _envs(plants, 50.0)
    _run(ctrl, envs, obs, steps)
    pump = np.array([p for p, _ in plants])
    beta = np.array([b for _, b in plants])
    est = ctrl.ident.theta
    np.testing.assert_allclose(est[:, 0], pump, rtol=pump_rtol)
    np.testing.assert_allclose(est[:, 1] * 1e9, beta, rtol=beta_rtol)
    assert np.all(np.abs(est[:, 2]) < 0.1)  # no load applied: |T_L| estimate below 0.1 N m


def test_identifier_starts_at_box_centre_and_learns_a_load():
    """The prior is the centre of the configured box; a constant 2 N m load is recovered within 0.1 N m."""
    cfg = TaskConfig(pump_speed_range=(100.0, 200.0), bulk_modulus_range=(1e9, 3e9))
    ident = mpc.KernelIdentifier(cfg, 1)
    np.testing.assert_allclose(ident.theta[0], [150.0, 2.0, 0.0])
    ctrl = mpc.mpc_adaptive(TaskConfig())
    env = make("HydroSpeed-v0", domain_randomization=False)
    o, _ = env.reset(seed=0, options={"pump_speed": 200.0, "bulk_modulus": 2e9, "reference": 40.0, "load_torque": 2.0})
    obs = o[None].copy()
    start = np.ones(1, dtype=bool)
    for _ in range(60):
        a, _ = ctrl.predict(obs, episode_start=start)
        start[:] = False
        obs[0] = env.step(a[0])[0]
    assert abs(ctrl.ident.theta[0, 2] - 2.0) < 0.1


def test_actions_within_limits_and_shapes():
    ctrl = mpc.mpc_adaptive(TaskConfig())
    envs, obs = _envs(PLANTS_IN, [60.0, -70.0])
    acts = _run(ctrl, envs, obs, 15)
    assert acts.dtype == np.float32 and acts.shape == (15, 2, 1)
    assert np.all(np.abs(acts) <= 1.0)
    single, state = ctrl.predict(obs[0])
    assert single.shape == (1,) and single.dtype == np.float32 and state is None


def test_deterministic_for_a_seed():
    runs = []
    for _ in range(2):
        envs, obs = _envs(PLANTS_IN, 45.0)
        runs.append(_run(mpc.mpc_adaptive(TaskConfig(), seed=3), envs, obs, 20))
    np.testing.assert_array_equal(runs[0], runs[1])


def test_batched_equals_single():
    """A plant's actions do not depend on the other plants in the batch (to float32 action rounding)."""
    plants = PLANTS_IN + PLANTS_OUT[:1]
    refs = [55.0, -35.0, 70.0]
    envs, obs = _envs(plants, refs)
    batched = _run(mpc.mpc_adaptive(TaskConfig()), envs, obs, 20)[:, :, 0]
    for k in range(len(plants)):
        e1, o1 = _envs([plants[k]], [refs[k]])
        single = _run(mpc.mpc_adaptive(TaskConfig()), e1, o1, 20)[:, 0, 0]
        np.testing.assert_allclose(batched[:, k], single, atol=1e-6)


def test_reset_mask_forgets_only_the_masked_plants():
    ctrl = mpc.mpc_adaptive(TaskConfig())
    envs, obs = _envs(PLANTS_IN, 50.0)
    _run(ctrl, envs, obs, 20)
    learned = ctrl.ident.theta.copy()
    ctrl.reset(np.array([True, False]))
    np.testing.assert_allclose(ctrl.ident.theta[0], ctrl.ident.theta0)
    np.testing.assert_array_equal(ctrl.ident.theta[1], learned[1])


def test_factories_build_for_the_env_config():
    """Limits and period come from the TaskConfig: a 12 V drive never gets asked for more than 12 V."""
    cfg = TaskConfig(max_voltage=12.0)
    for factory in (mpc.mpc_adaptive, mpc.mpc_oracle, mpc.mpc_nominal):
        ctrl = factory(cfg)
        assert ctrl.v_max == 12.0 and ctrl.dt == cfg.dt and ctrl.substeps == cfg.substeps
    assert mpc.mpc_oracle(TaskConfig()).variant == "oracle" and mpc.mpc_nominal(TaskConfig()).variant == "nominal"


def test_set_plants_is_used_by_the_oracle_only():
    pump, beta = np.array([230.0, 170.0]), np.array([4.0e9, 1.2e9])
    oracle, nominal = mpc.mpc_oracle(TaskConfig()), mpc.mpc_nominal(TaskConfig())
    oracle.set_plants(pump, beta)
    nominal.set_plants(pump, beta)
    np.testing.assert_allclose(oracle.ident.theta[:, 0], pump)
    np.testing.assert_allclose(oracle.ident.theta[:, 1] * 1e9, beta)
    np.testing.assert_allclose(nominal.ident.theta[:, 0], TaskConfig().base_params.pump_speed_rad_s)
    # the oracle keeps its plants across an episode start (episode_start=True)
    envs, obs = _envs(list(zip(pump, beta, strict=True)), 40.0)
    _run(oracle, envs, obs, 2)
    np.testing.assert_allclose(oracle.ident.theta[:, 0], pump)


def test_closed_loop_step_itae_bound():
    """0.6 s steps on two plants away from the nominal: ITAE below a bound that PID is far above.

    Bounds per plant (rad s, over 0.6 s): ITAE <= 0.04; overshoot <= 3 % (adaptive) and 8 % (oracle).
    Measured at this commit: adaptive 0.019 / 0.029 with 2.5 / 0.06 % overshoot, oracle 0.015 / 0.031
    with 5.9 / 0.5 % (the oracle trades overshoot for ITAE on the first plant, docs/MPC.md). Without
    the peak-overshoot term both overshoot 19 % on the first plant; without the robust scoring of the
    first decisions the adaptive MPC gets ITAE 0.059 on the second and 7 % overshoot on the first;
    with identification switched off the adaptive MPC gets ITAE 1.6, the nominal-model MPC 3.1 / 1.6
    and the report's tuned PIDs 1-2 rad s.
    """
    from hydro_gym import metrics

    plants = [(220.0, 3.5e9), (165.0, 1.8e9)]
    refs = [45.0, -60.0]
    for factory, over_bound in ((mpc.mpc_adaptive, 3.0), (mpc.mpc_oracle, 8.0)):
        ctrl = factory(TaskConfig())
        eps = [
            {"pump_speed": p, "bulk_modulus": b, "reference": r, "load_torque": 0.0, "initial_state": [0.0] * 5}
            for (p, b), r in zip(plants, refs, strict=True)
        ]
        series = _closed_loop(ctrl, eps)
        for s in series:
            m = metrics.episode_metrics(s, t_step=0.0)
            assert m["itae"] <= 0.04, (factory.__name__, m["itae"])
            assert m["overshoot_pct"] <= over_bound, (factory.__name__, m["overshoot_pct"])


def _closed_loop(ctrl, episodes, seconds=0.6):
    """Every episode at once through one batched controller (episode ``i`` seeded ``i``), 0.6 s each."""
    from hydro_gym.controllers import rollout
    from hydro_gym.envs import HydroSpeedVectorEnv

    env = HydroSpeedVectorEnv(num_envs=len(episodes), domain_randomization=False, episode_seconds=seconds)
    try:
        return rollout(env, ctrl, seed=list(range(len(episodes))), options=[dict(e) for e in episodes])
    finally:
        env.close()


def _settled_nominal(ref=40.0):
    """The nominal plant's kernel row and its settled state at ``ref`` (rad/s)."""
    from hydro_gym.dynamics import coefficient_rows
    from hydro_gym.equilibrium import operating_point

    base = TaskConfig().base_params
    rows = coefficient_rows(base, np.array([base.pump_speed_rad_s]), np.array([base.bulk_modulus_pa]))
    x, _ = operating_point(rows, np.array([ref]), np.array([0.0]))
    return rows, x


def test_doublets_move_a_resting_plate_far_less_than_any_single_pulse():
    """The settled set's doublets (pulse, counter-pulse) reach plate moves a single pulse cannot.

    Every one- and two-step pulse of the settled set and every doublet is applied to the nominal
    plant resting at its 40 rad/s operating point, then the plate is held (the stick-band centre)
    for 0.2 s; the smallest non-zero move of a doublet is below a quarter of the smallest single
    pulse's (measured: 0.008 against 0.62 mrad; the armature's 7 ms lag makes single 5 ms pulses
    coarse). A settled set without counter-pulses fails this.
    """
    from hydro_gym.dynamics import State, integrate_inplace
    from hydro_gym.equilibrium import holding_voltage

    cfg = TaskConfig()
    ctrl = mpc.SampledMPC(cfg, variant="oracle")
    rows, x_ref = _settled_nominal()
    moves = {"single": [], "doublet": []}
    for v_row, flag_row in zip(ctrl.s_v, ctrl.s_flag, strict=True):
        n_open = int(np.sum(flag_row == 2))
        if n_open == 0:
            continue
        kind = "doublet" if n_open == 2 and np.sign(v_row[0]) != np.sign(v_row[1]) else "single"
        x = x_ref.copy()
        for k in range(40):
            hold = holding_voltage(rows, x[:, State.SWASH_ANGLE], x[:, State.PRESSURE])[0]
            u = np.array([[hold + (v_row[k] if k < n_open else 0.0), 0.0]])
            integrate_inplace(x, u, rows, cfg.dt, cfg.substeps)
        d = abs(x[0, State.SWASH_ANGLE] - x_ref[0, State.SWASH_ANGLE])
        if d > 0.0:
            moves[kind].append(d)
    assert moves["single"] and moves["doublet"], moves
    assert min(moves["doublet"]) < 0.25 * min(moves["single"]), (min(moves["doublet"]), min(moves["single"]))


def test_settled_plants_search_the_settled_set_and_mixed_batches_match_single():
    """A plant resting at its set value rolls out the settled set; a mixed batch gives each plant its own action."""
    from hydro_gym.envs.spec import OBS_SIZE

    rows, x_ref = _settled_nominal()
    base = TaskConfig().base_params
    env = make("HydroSpeed-v0", domain_randomization=False)
    common = {"pump_speed": base.pump_speed_rad_s, "bulk_modulus": base.bulk_modulus_pa, "load_torque": 0.0}
    settled, _ = env.reset(seed=0, options={**common, "reference": 40.0, "initial_state": x_ref[0].tolist()})
    moving, _ = env.reset(seed=0, options={**common, "reference": 40.0, "initial_state": [0.0] * 5})
    assert settled.shape == (OBS_SIZE,)
    out = {}
    for name, obs in (("settled", settled), ("moving", moving)):
        ctrl = mpc.mpc_oracle(TaskConfig())
        ctrl.set_plants(np.array([base.pump_speed_rad_s]), np.array([base.bulk_modulus_pa]))
        out[name] = ctrl.predict(obs)[0]
        assert ctrl.last_cost.shape == (1, ctrl.n_settled_cand if name == "settled" else ctrl.n_cand)
    assert mpc.SampledMPC(TaskConfig()).n_settled_cand < mpc.SampledMPC(TaskConfig()).n_cand
    ctrl = mpc.mpc_oracle(TaskConfig())
    ctrl.set_plants(np.full(2, base.pump_speed_rad_s), np.full(2, base.bulk_modulus_pa))
    both = ctrl.predict(np.stack([settled, moving]))[0]
    np.testing.assert_array_equal(both[:, 0], [out["settled"][0], out["moving"][0]])


def test_robust_hypotheses_only_while_the_pump_speed_is_uncertain():
    """The adaptive MPC scores plans on the estimate and -+ z sd of the pump speed until that sd is below robust_sd.

    The hypotheses stay inside the env's pump-speed box (``robust_box_margin=0``): at the start the
    prior's sd is a box width, and without the clip they would lie at 100 and 300 rad/s.
    """
    import dataclasses

    from hydro_gym.dynamics import Coef

    def ratios(ctrl):
        hyp = ctrl._hypotheses()
        assert hyp is not None and hyp.shape[:2] == (1, 3)
        kflow = hyp[0, :, Coef.KFLOW]  # the flow gain is proportional to the pump speed
        return kflow / kflow[0]

    ctrl = mpc.mpc_adaptive(TaskConfig())
    sd = float(np.sqrt(ctrl.ident.cov[0, 0, 0]))
    p0 = ctrl.ident.theta[0, 0]
    z = ctrl.tuning.robust_z
    lo, hi = TaskConfig().pump_speed_range
    np.testing.assert_allclose(ratios(ctrl), [1.0, lo / p0, hi / p0], rtol=1e-12)
    wide = dataclasses.replace(ctrl.tuning, robust_box_margin=None)
    free = mpc.SampledMPC(TaskConfig(), variant="adaptive", tuning=wide)
    np.testing.assert_allclose(ratios(free), [1.0, (p0 - z * sd) / p0, (p0 + z * sd) / p0], rtol=1e-12)
    ctrl.ident.cov[:, 0, 0] = (0.5 * ctrl.tuning.robust_sd) ** 2
    assert ctrl._hypotheses() is None
    # the oracle knows its pump; it scores only its first moves (the motor still) robust to -+ a fixed spread
    oracle = mpc.mpc_oracle(TaskConfig())
    assert oracle._hypotheses() is None
    oracle.still[:] = True
    p0 = oracle.ident.theta[0, 0]
    d = oracle.tuning.robust_known_spread
    assert d > 0.0
    np.testing.assert_allclose(ratios(oracle), [1.0, (p0 - d) / p0, (p0 + d) / p0], rtol=1e-12)
    nominal = mpc.mpc_nominal(TaskConfig())
    nominal.still[:] = True
    assert nominal._hypotheses() is None


def test_an_estimate_outside_the_box_is_planned_on_as_it_is():
    """The box clips only the outer hypotheses, never the estimate: a plant identified at 100 rad/s (half the box's
    low edge) is planned on 100 rad/s, whether or not another plant of its batch is uncertain.

    Until 0.9.2 all three were clipped to the box whenever any plant of the batch was uncertain: a confident plant
    at 100 rad/s was planned on 150 and held its speed 25 rad/s short of the set value on noisy out-of-box plants,
    but not when it ran alone.
    """
    from hydro_gym.dynamics import Coef

    ctrl = mpc.mpc_adaptive(TaskConfig())
    ctrl._resize(3)
    lo, hi = TaskConfig().pump_speed_range
    ctrl.ident.theta[:, 0] = [100.0, 200.0, 100.0]
    sd_small = 0.5 * ctrl.tuning.robust_sd
    ctrl.ident.cov[:, 0, 0] = [sd_small**2, 40.0**2, 40.0**2]  # row 0 certain; rows 1 and 2 uncertain
    hyp = ctrl._hypotheses()
    assert hyp is not None
    kflow = hyp[:, :, Coef.KFLOW]
    z = ctrl.tuning.robust_z
    # the certain plant: three times its own estimate, as when it runs alone (no hypotheses at all)
    np.testing.assert_allclose(kflow[0] / kflow[0, 0], [1.0, 1.0, 1.0], rtol=1e-12)
    alone = mpc.mpc_adaptive(TaskConfig())
    alone.ident.theta[:, 0] = 100.0
    alone.ident.cov[:, 0, 0] = sd_small**2
    assert alone._hypotheses() is None
    np.testing.assert_allclose(kflow[0, 0], alone.ident.rows()[0, Coef.KFLOW], rtol=1e-12)
    # inside the box: estimate -+ z sd, within the box
    np.testing.assert_allclose(kflow[1] / kflow[1, 0], [1.0, (200.0 - 40.0 * z) / 200.0, (200.0 + 40.0 * z) / 200.0])
    # outside it: the estimate kept, the lower hypothesis not beyond it, the upper one toward the box
    np.testing.assert_allclose(kflow[2] / kflow[2, 0], [1.0, 1.0, min(100.0 + 40.0 * z, hi) / 100.0], rtol=1e-12)
    assert 100.0 < lo


def test_a_confident_estimate_that_still_jumps_is_scored_robustly():
    """An early linearised update can be confident and wrong: the spread is at least the estimate's recent jump."""
    import dataclasses

    from hydro_gym.dynamics import Coef

    ctrl = mpc.mpc_adaptive(TaskConfig())
    ctrl.ident.cov[:, 0, 0] = (0.5 * ctrl.tuning.robust_sd) ** 2  # confident
    ctrl.pump_jump[:] = 10.0  # but it moved 10 rad/s in the last step
    hyp = ctrl._hypotheses()
    assert hyp is not None
    p0 = ctrl.ident.theta[0, 0]
    kflow = hyp[0, :, Coef.KFLOW]
    jz = ctrl.tuning.robust_jump_z
    np.testing.assert_allclose(kflow / kflow[0], [1.0, (p0 - 10.0 * jz) / p0, (p0 + 10.0 * jz) / p0], rtol=1e-12)
    off = mpc.SampledMPC(TaskConfig(), variant="adaptive", tuning=dataclasses.replace(ctrl.tuning, robust_jump_z=0.0))
    off.ident.cov[:, 0, 0] = ctrl.ident.cov[:, 0, 0]
    off.pump_jump[:] = 10.0
    assert off._hypotheses() is None


def test_a_jump_after_settling_is_not_planned_robustly_on_exact_sensors_only():
    """Once a plant settled, the spread of the pump-speed estimate's jump is dropped on exact sensors (the plant
    changed) and kept under declared noise (the noise moved the estimate); before it settled it counts in both."""
    from hydro_gym.envs.config import SENSORS

    for cfg, kept in ((TaskConfig(), False), (TaskConfig(conditions=SENSORS), True)):
        ctrl = mpc.mpc_adaptive(cfg)
        ctrl.ident.cov[:, 0, 0] = (0.5 * ctrl.tuning.robust_sd) ** 2  # confident
        ctrl.pump_jump[:] = 20.0
        assert ctrl._hypotheses() is not None  # not settled yet: robust to the jump
        ctrl.once_settled[:] = True
        assert (ctrl._hypotheses() is not None) is kept
        ctrl.reset()
        assert not ctrl.once_settled.any()


def test_a_ramp_from_rest_is_not_settled_before_it_was_approached():
    """A ramp starts at the plant's speed with the plate at rest: "settled" by the band, but nothing is identified yet,
    so the jump's spread must stay until the motor has covered a step; a step from rest settles after its approach."""
    from hydro_gym.controllers import rollout
    from hydro_gym.envs.vector import HydroSpeedVectorEnv

    for steps, ref, settled in ((1, lambda t: 40.0 * min(t / 0.5, 1.0), False), (1, 40.0, False), (160, 40.0, True)):
        ctrl = mpc.mpc_adaptive(TaskConfig())
        env = HydroSpeedVectorEnv(num_envs=1, domain_randomization=False)
        rollout(env, ctrl, seed=[0], options=[{"reference": ref, "load_torque": 0.0}], max_steps=steps)
        assert bool(ctrl.once_settled[0]) is settled, (steps, ref)
        assert bool(ctrl.approached[0]) is (steps > 1)


def test_a_pump_that_recovers_after_a_load_does_not_reverse_the_motor():
    """A design ``drift`` episode (pump 10 % sagged under a 5 N m load, set value -58.5 rad/s): when the load goes,
    the pump recovers by 20 rad/s, and the estimate with it. Planned robust to -+ that jump, the adaptive MPC gave
    +24 V for five steps and swung the motor to +79 rad/s and back (0.9.2); now it stays on its side of zero."""
    import dataclasses

    from hydro_gym.controllers import rollout
    from hydro_gym.envs.vector import HydroSpeedVectorEnv
    from report.design_eval import design_suites

    suite = design_suites({"drift": 8})["drift"]
    low = {}
    for flag in (True, False):
        tuning = dataclasses.replace(mpc.default_tuning("adaptive"), robust_jump_until_settled=flag)
        ctrl = mpc.SampledMPC(suite.controller_config, variant="adaptive", seed=0, tuning=tuning)
        env = HydroSpeedVectorEnv(num_envs=1, **suite.env_kwargs)
        s = rollout(env, ctrl, seed=[suite.seeds[7]], options=[suite.episodes[7]])[0]
        y, r = np.asarray(s["motor_speed"]), np.asarray(s["reference"])
        low[flag] = float((np.sign(r[0]) * y[100:]).min())  # after 0.5 s: the speed along the set value's sign
    assert low[True] > 20.0, low  # the load's dip (37 rad/s), on the set value's side
    assert low[False] < -50.0, low  # the old plan reversed the motor


def test_a_settled_plant_trims_a_small_steady_error():
    """A plate at rest 8 mrad/s off its set value is trimmed by the settled set's pulses.

    The settled terminal weight (the steady error after the horizon counts 1500 steps) makes a
    small lasting error worth the transient of a pulse (measured: 8 -> 0.3 mrad/s in 0.6 s); with
    the previous weight of 60 steps the oracle stops at 3.6 mrad/s.
    """
    import dataclasses

    from hydro_gym.dynamics import coefficient_rows
    from hydro_gym.equilibrium import operating_point

    base = TaskConfig().base_params
    rows = coefficient_rows(base, np.array([base.pump_speed_rad_s]), np.array([base.bulk_modulus_pa]))
    ref, off = 40.0, 0.008
    x0, _ = operating_point(rows, np.array([ref + off]), np.array([0.0]))  # resting, 8 mrad/s fast
    opts = {
        "pump_speed": base.pump_speed_rad_s,
        "bulk_modulus": base.bulk_modulus_pa,
        "load_torque": 0.0,
        "reference": ref,
        "initial_state": x0[0].tolist(),
    }
    final = {}
    for name, w in (("default", None), ("light", 60.0)):
        tun = mpc.default_tuning("oracle")
        if w is not None:
            tun = dataclasses.replace(tun, settled_terminal_weight_steps=w)
        ctrl = mpc.SampledMPC(TaskConfig(), variant="oracle", tuning=tun)
        series = _closed_loop(ctrl, [opts])[0]
        final[name] = abs(ref - series["motor_speed"][-1])
    assert final["light"] > 0.25 * off, final
    assert final["default"] < 0.1 * off, final


def test_a_load_pulse_after_the_rise_is_rejected_without_a_deep_dip():
    """The heavy terminal weight of the rise does not outlive it: a later load pulse is fought, not followed.

    A design load plant (``report.design_eval``'s seed, episode 12; the report's plants stay unseen):
    with the 400-step terminal weight also after 0.2 s, the oracle chased the target angle of each fresh
    load estimate and the speed dipped by 192 rad/s (reversing); with 60 steps after the rise it dips
    37 rad/s and recovers.
    """
    import dataclasses

    from hydro_gym.benchmark.scoring import run_suite, score
    from hydro_gym.benchmark.suites import build_suites
    from report.design_eval import DESIGN_LOAD_SEED, DESIGN_SEED

    sc = build_suites({"heldout": 1, "load": 13}, heldout_seed=DESIGN_SEED, load_seed=DESIGN_LOAD_SEED)["load"]
    one = dataclasses.replace(sc, episodes=sc.episodes[12:], seeds=sc.seeds[12:], load_windows=sc.load_windows[12:])
    dips = {}
    for name, late in (("default", None), ("late 400", 400.0)):
        tun = mpc.default_tuning("oracle")
        if late is not None:
            tun = dataclasses.replace(tun, late_terminal_weight_steps=late)
        row = score(run_suite(mpc.SampledMPC(TaskConfig(), variant="oracle", tuning=tun), one)[0], one, 0)
        dips[name] = row["max_dip"]
        if late is None:
            assert row["recovered"] == 1.0 and row["limit_cycle"] == 0.0, row
    assert dips["default"] < 60.0 < dips["late 400"], dips


def test_robust_scoring_prunes_without_changing_a_choice():
    """Under noisy sensors the pump-speed estimate stays uncertain on some plants of a batch: the robust scoring
    (only those plants on three hypotheses, pruned on their worst case; the others once, pruned) chooses at every
    decision the plan, cost and first voltage of the full search (every plant on every hypothesis, nothing pruned).
    """
    from hydro_gym.envs import HydroSpeedVectorEnv
    from hydro_gym.envs.config import SENSORS

    class Checked(mpc.SampledMPC):
        checked = mixed = 0

        def _score_plans(self, x, ref, v_prev, target, settled, plans):
            cost, first = super()._score_plans(x, ref, v_prev, target, settled, plans)
            hyp = self._hypotheses()
            if hyp is None:
                return cost, first
            n, k_c, h = x.shape[0], cost.shape[1], plans[0].shape[1]
            n_h = hyp.shape[1]
            ctx = tuple(np.repeat(c, n_h, axis=0) for c in self._plan_context(x, v_prev, target, settled, k_c))
            ctx = (ctx[0], hyp.reshape(n * n_h, -1)) + ctx[2:]
            rep = [np.repeat(a.reshape(n, 1, k_c, h), n_h, axis=1).reshape(-1, h) for a in plans]
            c_full, f_full = self._score(ctx, *rep, per_plant=k_c)
            c_full, f_full = c_full.reshape(n, n_h, k_c).max(axis=1), f_full.reshape(n, n_h, k_c)[:, 0]
            best, rows = cost.argmin(axis=1), np.arange(n)
            np.testing.assert_array_equal(best, c_full.argmin(axis=1))
            np.testing.assert_array_equal(cost[rows, best], c_full[rows, best])
            np.testing.assert_array_equal(first.reshape(n, k_c)[rows, best], f_full[rows, best])
            robust = np.any(hyp != hyp[:, :1], axis=(1, 2))
            Checked.checked += 1
            Checked.mixed += int(robust.any() and not robust.all())
            return cost, first

    n = 6
    cfg = TaskConfig(conditions=SENSORS)
    env = HydroSpeedVectorEnv(num_envs=n, domain_randomization=False, episode_seconds=1.0, conditions=SENSORS)
    rng = np.random.default_rng(5)
    obs, _ = env.reset(seed=0)
    for i in range(n):
        opts = {
            "pump_speed": float(rng.uniform(150.0, 250.0)),
            "bulk_modulus": float(rng.uniform(1e9, 5e9)),
            "reference": float(rng.choice([-1.0, 1.0]) * rng.uniform(20.0, 80.0)),
            "load_torque": 0.0,
            "initial_state": [0.0] * 5,
            "reset_mask": np.arange(n) == i,
        }
        obs, _ = env.reset(options=opts)
    ctrl = Checked(cfg, variant="adaptive", seed=0)
    start = np.ones(n, dtype=bool)
    for _ in range(120):
        action, _ = ctrl.predict(obs, episode_start=start)
        start[:] = False
        obs, *_ = env.step(action)
    env.close()
    assert Checked.checked >= 20 and Checked.mixed >= 10, (Checked.checked, Checked.mixed)


def test_noisy_out_of_box_plant_acts_alike_alone_and_in_a_batch():
    """Under SENSORS a plant outside the box (pump 100 rad/s) gets the same voltages alone and beside plants of the
    box whose pump speed is still uncertain (the estimate, not the box's edge, is what its plans run on)."""
    from hydro_gym.controllers import rollout
    from hydro_gym.envs.config import SENSORS
    from hydro_gym.envs.vector import HydroSpeedVectorEnv

    plants = [(100.3, 6.86e9, -64.9), (160.0, 1.5e9, 40.0), (240.0, 4.5e9, -70.0), (200.0, 3.0e9, 25.0)]

    def run(rows):
        opts = [
            {"pump_speed": p, "bulk_modulus": b, "reference": r, "load_torque": 0.0, "initial_state": [0.0] * 5}
            for p, b, r in (plants[i] for i in rows)
        ]
        env = HydroSpeedVectorEnv(num_envs=len(rows), domain_randomization=False, conditions=SENSORS)
        try:
            series = rollout(
                env, mpc.mpc_adaptive(TaskConfig(conditions=SENSORS)), seed=list(rows), options=opts, max_steps=60
            )
        finally:
            env.close()
        return np.asarray(series[0]["voltage"])

    alone = run([0])
    np.testing.assert_array_equal(run([0, 1, 2, 3]), alone)

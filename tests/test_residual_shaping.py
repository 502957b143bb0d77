"""Exact tests of the residual wrapper and controller, and of the ITAE-like shaping term (agents/)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents.residual import ResidualActionWrapper, ResidualController, make_base
from agents.shaping import TimeWeightedError
from hydro_gym.envs import HydroSpeedEnv
from hydro_gym.envs.spec import PRESSURE_SCALE, SPEED_SCALE

KW = {"domain_randomization": False, "load_prob": 0.0, "reference_change_prob": 0.0, "moving_start_prob": 0.0}


@pytest.mark.parametrize("correction", [0.0, 0.5, -1.0, 1.0])
def test_residual_wrapper_applies_base_plus_scaled_correction_clipped(correction):
    # the voltage applied is max_voltage * clip(a_base + scale a, -1, 1), a_base from a twin base PID
    scale = 0.3
    env = ResidualActionWrapper(HydroSpeedEnv(**KW), base="tuned_pid_robust", scale=scale)
    twin = make_base("tuned_pid_robust")
    obs, _ = env.reset(seed=1, options={"reference": 50.0})
    twin.reset()
    for _ in range(30):
        a_base, _ = twin.predict(obs, deterministic=True)
        expected = float(np.clip(np.float32(a_base[0]) + np.float32(scale) * np.float32(correction), -1.0, 1.0))
        obs, _, _, _, info = env.step(np.array([correction], np.float32))
        assert info["voltage"] == pytest.approx(24.0 * expected, abs=1e-5)


def test_residual_wrapper_resets_its_base_every_episode():
    env = ResidualActionWrapper(HydroSpeedEnv(**KW), base="tuned_pid_robust", scale=0.3)
    runs = []
    for _ in range(2):
        env.reset(seed=3, options={"reference": 40.0})
        runs.append([env.step(np.zeros(1, np.float32))[4]["voltage"] for _ in range(20)])
    assert runs[0] == runs[1]  # a base PID carrying its integral over would differ


class _Const:
    def __init__(self, value):
        self.value = value

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return np.full((np.atleast_2d(obs).shape[0], 1), self.value, np.float32), state


def test_residual_controller_equals_base_plus_scaled_policy_clipped():
    env = HydroSpeedEnv(**KW)
    obs, _ = env.reset(seed=0, options={"reference": 60.0})
    batch = np.stack([obs, obs])
    for value in (0.2, 5.0, -5.0):
        base = make_base("tuned_pid_robust")
        ref = make_base("tuned_pid_robust")
        ctrl = ResidualController(base, _Const(value), scale=0.25)
        a, _ = ctrl.predict(batch)
        a_base, _ = ref.predict(batch)
        np.testing.assert_array_equal(a, np.clip(a_base + np.float32(0.25) * np.float32(value), -1, 1))
        assert a.dtype == np.float32 and np.all(np.abs(a) <= 1.0)


def test_time_weighted_error_adds_exactly_the_itae_like_term():
    w = 2.0
    plain = HydroSpeedEnv(**KW)
    shaped = TimeWeightedError(HydroSpeedEnv(**KW), weight=w, episode_seconds=2.0)
    plain.reset(seed=5, options={"reference": 70.0})
    shaped.reset(seed=5, options={"reference": 70.0})
    for k in range(50):
        a = np.array([0.3 if k < 25 else -0.2], np.float32)
        _, r0, _, _, info = plain.step(a)
        _, r1, _, _, _ = shaped.step(a)
        e = min(abs(info["reference"] - info["motor_speed"]) / SPEED_SCALE, 2.0)
        assert r1 == pytest.approx(r0 - w * (info["time"] / 2.0) * e, rel=1e-12, abs=1e-15)
        if k > 0:
            assert r1 < r0  # the motor is off its reference: the term costs


@pytest.mark.parametrize(
    "env_id, base",
    [("HydroSpeed-v0", "tuned_pid_fc"), ("HydroSpeed-v1", "tuned_pid_fc"), ("HydroSpeed-v1", "lqi_adaptive")],
)  # fmt: skip
def test_native_residual_vecenv_equals_dummy_residual_wrappers(env_id, base):
    """VecResidualAction (native batch) = ResidualActionWrapper (single envs): obs exact, rewards to float32.

    For ``lqi_adaptive`` this also checks that its batched identifier and integrators reset row by row
    (a finished episode's row only), as one base per single env does."""
    from agents.factory import make_vec_env
    from agents.residual import VecResidualAction, base_friction_compensation, base_gains

    kw = {"episode_seconds": 0.5}
    res = {
        "base": base,
        "scale": 0.3,
        "gains": base_gains(base),
        "friction_compensation": base_friction_compensation(base),
        "task": kw,
    }
    assert (res["friction_compensation"] > 0.0) == (base == "tuned_pid_fc")
    k = 1
    a = make_vec_env(env_id, 3, 7, env_kwargs=kw, residual=res, vec="native", itae_weight=10.0)
    b = make_vec_env(env_id, 3, 7, env_kwargs=kw, residual=res, vec="dummy", itae_weight=10.0)
    assert isinstance(a, VecResidualAction)
    assert np.array_equal(a.reset(), b.reset())
    rng = np.random.default_rng(0)
    dones = 0
    for t in range(400):
        act = rng.uniform(-1, 1, (3, k)).astype(np.float32)
        oa, ra, da, _ = a.step(act)
        ob, rb, db, _ = b.step(act)
        assert np.array_equal(oa, ob), t
        np.testing.assert_allclose(ra, rb, rtol=0, atol=2e-6)
        assert np.array_equal(da, db)
        dones += int(da.sum())
    assert dones >= 6  # every row restarted (and its PID row reset) at least twice


@pytest.mark.parametrize("name", ["lqi_adaptive"])
def test_the_model_based_base_is_built_for_its_task_and_zero_correction_is_the_report_row(name):
    """``lqi_adaptive`` as a base: its identifier starts at the centre of the recorded task's box, a bad task
    is refused naming the base, and with a zero correction the residual is the report's row exactly."""
    from agents.residual import make_base
    from hydro_gym.envs.config import TaskConfig
    from report.registry import REGISTRY

    task = {"pump_speed_range": (160.0, 200.0), "episode_seconds": 0.5}
    base = make_base(name, task=task)
    tf = 0.07
    assert 1.0 - base.prefilter.decay == pytest.approx(-np.expm1(-0.005 / tf))
    assert base.prefilter.jump == pytest.approx(1000.0 * 0.005)  # REFERENCE_JUMP_RATE at 5 ms
    assert make_base(name, task=task, reference_jump_rate=0.0).prefilter.jump == 0.0  # a record before 0.9.0
    assert base.ident.theta0[0] == pytest.approx(180.0)
    assert make_base("lqi_adaptive").ident.theta0[0] == pytest.approx(200.0)  # the default box 150-250
    with pytest.raises(ValueError, match=f"residual base '{name}'.*pump_speed_range"):
        make_base(name, task={"pump_speed_range": (1.0,)})
    with pytest.raises(ValueError, match="unknown residual base 'lqi'"):
        make_base("lqi")
    env = HydroSpeedEnv(**task)
    ref_env = HydroSpeedEnv(**task)
    ctrl = ResidualController(base, _Const(0.0), scale=0.3)
    row = REGISTRY[name].make(TaskConfig(**task), 0)
    obs, _ = env.reset(seed=4)
    ref_obs, _ = ref_env.reset(seed=4)
    ctrl.reset()
    row.reset()
    for _ in range(100):
        a, _ = ctrl.predict(obs[None])
        b, _ = row.predict(ref_obs[None])
        assert np.array_equal(a, b)
        obs, *_ = env.step(a[0])
        ref_obs, *_ = ref_env.step(b[0])


@pytest.mark.parametrize("base", ["tuned_pid", "tuned_pid_fc", "lqi_adaptive"])
def test_a_residual_base_acts_at_the_period_and_voltage_of_the_env_it_wraps(base):
    """A base built inside a wrapper runs at its env's period and voltage limit (it ran at 5 ms and 24 V on an
    env of 10 ms and 12 V), in the single-env wrapper and the native vector wrapper alike."""
    from agents.factory import make_vec_env

    task = {"dt": 0.01, "max_voltage": 12.0}
    wrapped = ResidualActionWrapper(HydroSpeedEnv(**task), base=base, scale=0.3)
    venv = make_vec_env("HydroSpeed-v1", 2, 0, env_kwargs=task, residual={"base": base, "scale": 0.3}, vec="native")
    for b in (wrapped.base, venv.base):
        assert b.dt == 0.01 and b.max_voltage == 12.0, (base, b.dt, b.max_voltage)


def test_the_hold_base_makes_the_action_a_voltage_increment(tmp_path):
    """``--residual hold``: the applied action is ``clip(a_prev + scale a)``, with ``a_prev`` the action the env applied
    last (the observation's ``PREV_ACTION``), in the single-env wrapper, the native vector wrapper and the saved agent's
    controller alike; a one-step action moves the voltage for good."""
    from agents.factory import make_vec_env
    from agents.residual import HOLD, HoldPrevious, ResidualController, make_base
    from hydro_gym.envs.spec import Obs

    assert isinstance(make_base(HOLD), HoldPrevious)
    wrapped = ResidualActionWrapper(HydroSpeedEnv(), base=HOLD, scale=0.1)
    obs, _ = wrapped.reset(seed=3)
    start = float(obs[Obs.PREV_ACTION])  # the action that holds the episode's initial state
    for k, a in enumerate([1.0, 1.0, -0.5, 0.0, 0.0]):
        before = float(obs[Obs.PREV_ACTION])
        obs, *_ = wrapped.step(np.array([a], dtype=np.float32))
        assert obs[Obs.PREV_ACTION] == pytest.approx(float(np.clip(before + 0.1 * a, -1, 1)), abs=1e-6), k
    assert obs[Obs.PREV_ACTION] == pytest.approx(start + 0.15, abs=1e-6)  # the zero actions held +0.2 - 0.05
    venv = make_vec_env("HydroSpeed-v1", 3, 0, residual={"base": HOLD, "scale": 0.1}, vec="native")
    vobs = venv.reset()
    for _ in range(4):
        before = vobs[:, Obs.PREV_ACTION].copy()
        vobs, *_ = venv.step(np.array([[1.0], [-1.0], [0.5]], dtype=np.float32))
        np.testing.assert_allclose(vobs[:, Obs.PREV_ACTION], np.clip(before + 0.1 * np.array([1.0, -1.0, 0.5]), -1, 1),
                                   atol=1e-6)  # fmt: skip

    class Constant:
        def predict(self, o, deterministic=True):
            return np.full((len(o), 1), 0.5, dtype=np.float32), None

    ctrl = ResidualController(make_base(HOLD), Constant(), 0.1)
    rows = np.zeros((2, 9), dtype=np.float32)
    rows[:, Obs.PREV_ACTION] = [0.3, 0.98]
    np.testing.assert_allclose(ctrl.predict(rows)[0].ravel(), [0.35, 1.0], atol=1e-6)


def test_friction_compensation_reaches_the_residual_base():
    from agents.residual import base_friction_compensation, make_base

    fc = base_friction_compensation("tuned_pid_fc")
    assert make_base("tuned_pid_fc").friction_voltage > 0.0
    assert make_base("tuned_pid_fc", friction_compensation=0.0).friction_voltage == 0.0
    assert make_base("tuned_pid_robust").friction_voltage == 0.0
    assert fc == 1.0


class _Spy:
    """A policy that records the observations it is given and answers zeros."""

    def __init__(self) -> None:
        self.seen: list[np.ndarray] = []

    def predict(self, obs, deterministic=True):
        self.seen.append(np.array(obs))
        return np.zeros((len(obs), 1), np.float32), None


def _feature_paths(spec, seed, amp, steps=200):
    """Step the three feature paths with the same random actions (uniform in +-amp), 3 HydroSpeed-v1 envs of 0.3 s.

    Native VecPrecisionFeatures, PrecisionFeatures over single envs (DummyVecEnv) and a FeatureController
    (rebuilt from the spec's dict, as from run.json) fed the raw native observations. Asserts at every step
    that the three agree, terminal observations included, and that the first observation carries no history;
    yields ``(t, oa, da, ia, orw, prev_raw)``: step, featured observations, dones and infos of the native path,
    the raw observations after and before the step.
    """
    from agents.factory import make_vec_env
    from agents.features import FeatureController, FeatureSpec

    kw = {"episode_seconds": 0.3}
    a = make_vec_env("HydroSpeed-v1", 3, 5, env_kwargs=kw, vec="native", features=spec.to_dict())
    b = make_vec_env("HydroSpeed-v1", 3, 5, env_kwargs=kw, vec="dummy", features=spec.to_dict())
    raw = make_vec_env("HydroSpeed-v1", 3, 5, env_kwargs=kw, vec="native")
    n = 9 + spec.n_features
    assert a.observation_space.shape == b.observation_space.shape == (n,)
    spy = _Spy()
    ctrl = FeatureController(spy, FeatureSpec.from_dict(spec.to_dict()))
    oa, ob, orw = a.reset(), b.reset(), raw.reset()
    assert not oa[:, 11:].any()  # nothing to remember at the first observation
    ctrl.reset()
    rng = np.random.default_rng(seed)
    prev_raw = orw.copy()
    for t in range(steps):
        ctrl.predict(orw)
        assert np.array_equal(spy.seen[-1], oa), t  # the controller sees what training saw
        assert oa.shape == (3, n)
        act = rng.uniform(-amp, amp, (3, 1)).astype(np.float32)
        oa, _, da, ia = a.step(act)
        ob, _, db, ib = b.step(act)
        orw, _, dr, _ = raw.step(act)
        assert np.array_equal(oa, ob), t
        for k in np.flatnonzero(da):
            assert np.array_equal(ia[k]["terminal_observation"], ib[k]["terminal_observation"]), (t, k)
        yield t, oa, da, ia, orw, prev_raw
        if dr.any():
            ctrl.reset(dr)
        prev_raw = orw.copy()


def test_precision_features_native_equal_single_env_wrappers_and_the_controller():
    """VecPrecisionFeatures (native) = PrecisionFeatures over single envs, step for step, terminal obs included;
    FeatureController fed the raw observations reproduces the features the policy was trained on."""
    from agents.features import FeatureController, FeatureSpec

    spec = FeatureSpec()
    assert 9 + spec.n_features == 11
    dones = sum(int(da.sum()) for _, _, da, _, _, _ in _feature_paths(spec, 1, 1.0))
    assert dones >= 6
    # the features by hand at the first step of an episode: tanh(e / 0.5), tanh(e dt / 0.02)
    o, _ = __import__("gymnasium").make("HydroSpeed-v1").reset(seed=0)
    spy = _Spy()
    FeatureController(spy, FeatureSpec()).predict(o[None])
    e = float(o[0]) * SPEED_SCALE
    np.testing.assert_allclose(spy.seen[-1][0, 9:], [np.tanh(e / 0.5), np.tanh(e * 0.005 / 0.02)], rtol=1e-6)


@pytest.mark.parametrize(("history", "actions"), [(2, True), (4, True), (3, False)])
def test_history_features_native_equal_single_env_wrappers_and_the_controller(history, actions):
    """With history: VecPrecisionFeatures (native) = PrecisionFeatures (dummy) = FeatureController, step for
    step, terminal observations included, across episode restarts; the history is 0 at every episode start."""
    from agents.features import FeatureSpec

    spec = FeatureSpec(history=history, history_actions=actions)
    assert spec.n_features == 2 + 2 * history + (history - 1 if actions else 0)
    assert FeatureSpec.from_dict(spec.to_dict()) == spec
    assert FeatureSpec.from_dict(__import__("json").loads(__import__("json").dumps(spec.to_dict()))) == spec
    n = 9 + spec.n_features
    dones = 0
    for t, oa, da, ia, orw, prev_raw in _feature_paths(spec, 2, 0.3):
        for k in np.flatnonzero(da):
            ta = ia[k]["terminal_observation"]
            assert ta.shape == (n,) and ta[11:].any()  # the finished episode's history
        for k in range(3):
            if da[k]:
                assert not oa[k, 11:].any(), (t, k)  # the new episode starts with an empty history
            else:  # the newest change is the one between the last two raw observations
                d = np.tanh(
                    np.array([(orw[k, 2] - prev_raw[k, 2]) * SPEED_SCALE / spec.speed_diff_scale,
                              (orw[k, 5] - prev_raw[k, 5]) * PRESSURE_SCALE / spec.pressure_diff_scale])
                )  # fmt: skip
                np.testing.assert_allclose(oa[k, 11:13], d, rtol=1e-4, atol=1e-6)
        dones += int(da.sum())
    assert dones >= 6


def test_the_settled_error_integral_ramps_inside_its_band_and_restarts_outside_it():
    """settle_band > 0: one more feature, S / settle_limit, a clamped integral of the error while |e| < band and
    0 outside it, computed by hand on a scripted error; the three feature paths agree on it; off leaves the
    spec's dict without its settings (old run.json files read back the same)."""
    from agents.features import FeatureController, FeatureSpec

    spec = FeatureSpec(history=2, settle_band=0.5, settle_limit=0.02)
    assert spec.n_features == FeatureSpec(history=2).n_features + 1
    assert FeatureSpec.from_dict(spec.to_dict()) == spec
    assert "settle_band" not in FeatureSpec(history=2).to_dict()
    with pytest.raises(ValueError, match="settle_band must be a non-negative number"):
        FeatureSpec(settle_band=-1.0)
    with pytest.raises(ValueError, match="settle_limit must be a positive number"):
        FeatureSpec(settle_band=0.5, settle_limit=0.0)
    # a scripted error [rad/s]: a stuck offset of 0.05 for 300 steps, a transient of 2, then -0.1
    errors = [0.05] * 300 + [2.0] * 5 + [-0.1] * 10
    spy = _Spy()
    ctrl = FeatureController(spy, spec)
    obs = np.zeros((1, 9), np.float32)
    want, s_ = [], 0.0
    for e in errors:
        obs[0, 0] = np.float32(e / SPEED_SCALE)
        ctrl.predict(obs)
        e32 = float(obs[0, 0]) * SPEED_SCALE
        s_ = min(max(s_ + e32 * 0.005, -0.02), 0.02) if abs(e32) < 0.5 else 0.0
        want.append(s_ / 0.02)
    got = [o[0, -1] for o in spy.seen]
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-7)
    assert got[10] == pytest.approx(11 * 0.05 * 0.005 / 0.02, rel=1e-5)  # it ramps: 11 steps of 0.05 rad/s
    assert got[299] == pytest.approx(1.0) and got[302] == 0.0  # clamped, then the transient restarts it
    assert got[-1] == pytest.approx(-10 * 0.1 * 0.005 / 0.02, rel=1e-5)
    for _, oa, _da, _, _, _ in _feature_paths(spec, 3, 0.05, steps=120):
        assert np.all(np.abs(oa[:, -1]) <= 1.0)


def test_the_reference_rate_is_the_set_values_change_per_step():
    """reference_rate_scale > 0: one more feature, tanh(dr / scale) of the set value's change since the last
    observation (0 at the first), by hand on a scripted ramp and step; it follows the settled integral's place;
    off leaves the spec's dict as it was; the three feature paths agree on it."""
    from agents.features import FeatureController, FeatureSpec

    spec = FeatureSpec(history=2, reference_rate_scale=0.5)
    assert spec.n_features == FeatureSpec(history=2).n_features + 1
    assert FeatureSpec.from_dict(spec.to_dict()) == spec
    assert "reference_rate_scale" not in FeatureSpec(history=2).to_dict()
    with pytest.raises(ValueError, match="reference_rate_scale must be a non-negative number"):
        FeatureSpec(reference_rate_scale=-0.1)
    refs = [10.0 + 0.2 * k for k in range(20)] + [60.0] * 5  # a ramp of 0.2 rad/s per step, then a step
    spy = _Spy()
    ctrl = FeatureController(spy, spec)
    obs = np.zeros((1, 9), np.float32)
    want, last = [], None
    for r in refs:
        obs[0, 1] = np.float32(r / SPEED_SCALE)
        ctrl.predict(obs)
        r32 = float(obs[0, 1]) * SPEED_SCALE
        want.append(0.0 if last is None else math.tanh((r32 - last) / 0.5))
        last = r32
    got = [o[0, -1] for o in spy.seen]
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-6)
    assert got[0] == 0.0 and got[5] == pytest.approx(math.tanh(0.4), rel=1e-4)
    assert got[20] == pytest.approx(1.0) and got[22] == 0.0
    for _, oa, _da, _, _, _ in _feature_paths(spec, 3, 0.05, steps=120):
        assert np.all(np.abs(oa[:, -1]) <= 1.0)


def test_history_zero_leaves_the_features_unchanged():
    """history=0 (the default): the 11 observations of the shipped agents, bit for bit, and the same run.json."""
    from agents.features import FeatureController, FeatureSpec, n_features

    old = {"error_scale": 0.5, "leak_tau": 0.25, "leak_scale": 0.02, "dt": 0.005}  # a run.json before history
    assert FeatureSpec().to_dict() == old
    assert FeatureSpec.from_dict(old) == FeatureSpec() == FeatureSpec(history=0)
    assert n_features(old) == 2 and n_features(None) == 0 and n_features({**old, "history": 3}) == 10
    with pytest.raises(ValueError, match="history"):
        FeatureSpec(history=-1)
    with pytest.raises(ValueError, match="history"):
        FeatureSpec.from_dict({"history": 1.5})
    seen = []

    class Spy:
        def predict(self, obs, deterministic=True):
            seen.append(np.array(obs))
            return np.zeros((len(obs), 1), np.float32), None

    env = __import__("gymnasium").make("HydroSpeed-v1")
    o, _ = env.reset(seed=3)
    f0 = FeatureController(Spy(), FeatureSpec.from_dict(old))
    f4 = FeatureController(Spy(), FeatureSpec(history=4))
    leak = 0.0
    for _ in range(50):
        f0.predict(o[None])
        x0 = seen[-1]
        f4.predict(o[None])
        x4 = seen[-1]
        assert x0.shape == (1, 11) and x4.shape == (1, 22)
        assert np.array_equal(x4[:, :11], x0)  # the history only appends
        e = float(o[0]) * SPEED_SCALE
        leak = np.exp(-0.005 / 0.25) * leak + e * 0.005
        expect = np.concatenate([o, np.array([np.tanh(e / 0.5), np.tanh(leak / 0.02)], dtype=np.float32)])
        assert np.array_equal(x0[0], expect)
        o, *_ = env.step(np.array([0.2], np.float32))


def test_std_schedule_anneals_log_linearly_and_freezes_the_std():
    import math

    from stable_baselines3 import PPO

    from agents.factory import make_vec_env
    from agents.schedules import StdSchedule

    sched = StdSchedule(0.5, 0.005, 1000)
    assert sched.std_at(0) == pytest.approx(0.5) and sched.std_at(1000) == pytest.approx(0.005)
    assert sched.std_at(500) == pytest.approx(0.05)  # the geometric mean half way
    assert sched.std_at(5000) == pytest.approx(0.005)  # held after the budget
    env = make_vec_env("HydroSpeed-v1", 2, 0, env_kwargs={"episode_seconds": 0.2}, vec="native")
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=64, n_epochs=2, seed=0, device="cpu")
    seen = []

    class Spy(StdSchedule):
        def _on_rollout_start(self) -> None:
            super()._on_rollout_start()
            seen.append((self.num_timesteps, float(self.model.policy.log_std.exp())))

    model.learn(512, callback=Spy(0.5, 0.005, 512))
    assert [t for t, _ in seen] == [0, 128, 256, 384]
    for t, std in seen:
        assert std == pytest.approx(math.exp(math.log(0.5) + t / 512 * math.log(0.005 / 0.5)), rel=1e-6)
    assert not model.policy.log_std.requires_grad  # the optimiser never moved it between rollouts
    with pytest.raises(ValueError, match="StdSchedule"):
        StdSchedule(0.5, 0.0, 10)


def test_a_recorded_config_resumes_as_it_was_trained():
    """agents.config.from_dict: run.json's config wins over today's defaults; older records get the old switches."""
    from agents.config import V0_CONFIGS, PPOConfig, SACConfig, as_dict, from_dict

    old = as_dict(V0_CONFIGS["ppo"])
    del old["features"], old["final_std"]  # a record written before these fields existed
    cfg = from_dict("ppo", old)
    assert isinstance(cfg, PPOConfig) and cfg == V0_CONFIGS["ppo"]
    assert (
        cfg.features is False
        and cfg.final_std == 0.0
        and cfg.n_steps == 1024
        and cfg.env_kwargs == (("w_overshoot", 3.0),)
    )
    assert from_dict("ppo", as_dict(PPOConfig())) == PPOConfig()
    sac = as_dict(V0_CONFIGS["sac"])
    del sac["features"], sac["anneal_lr"]
    assert from_dict("sac", sac) == V0_CONFIGS["sac"] and isinstance(from_dict("sac", sac), SACConfig)
    # the first v1 SAC agents (sac_const) predate anneal_lr: they resume at a constant step; new runs anneal
    const = as_dict(SACConfig())
    del const["anneal_lr"]
    assert from_dict("sac", const).anneal_lr is False and from_dict("sac", const).sb3_kwargs()["learning_rate"] == 3e-4
    # the shipped sac agents predate target_entropy, use_sde and n_steps: they resume with SB3's defaults
    shipped = as_dict(SACConfig())
    for key in ("target_entropy", "use_sde", "n_steps"):
        del shipped[key]
    resumed = from_dict("sac", shipped)
    assert (resumed.target_entropy, resumed.use_sde, resumed.n_steps) == ("auto", False, 1)
    kw = resumed.sb3_kwargs()
    assert (kw["target_entropy"], kw["use_sde"], kw["n_steps"]) == ("auto", False, 1)
    lr = SACConfig().sb3_kwargs()["learning_rate"]
    assert SACConfig().anneal_lr and lr(1.0) == pytest.approx(3e-4) and lr(0.2) == pytest.approx(6e-5)
    assert lr(0.0) == 0.0


def test_sac_decays_its_learning_rate_over_the_run_and_the_constant_config_does_not():
    """SACConfig.anneal_lr reaches SB3: at every gradient step each optimiser's step is 3e-4 x the fraction of
    the run left (linear, not only 0 at the end); with the decay off it stays 3e-4."""
    import torch
    from stable_baselines3.common.callbacks import BaseCallback

    from agents.config import SACConfig
    from agents.factory import make_model, make_vec_env

    class Steps(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.seen: list[tuple[float, list[float]]] = []

        def _on_step(self) -> bool:
            m = self.model
            if m.num_timesteps > m.learning_starts:  # one gradient step per call after the warm-up
                opts = (m.actor.optimizer, m.critic.optimizer, m.ent_coef_optimizer)
                self.seen.append((m._current_progress_remaining, [o.param_groups[0]["lr"] for o in opts]))
            return True

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        small = {"buffer_size": 1_000, "learning_starts": 0, "batch_size": 16, "n_envs": 2}
        for anneal in (True, False):
            venv = make_vec_env("HydroSpeed-v1", 2, 0)
            model = make_model("sac", venv, 0, SACConfig(anneal_lr=anneal, **small))
            cb = Steps()
            model.learn(200, callback=cb)
            venv.close()
            assert len(cb.seen) >= 90 and any(0.4 < p < 0.6 for p, _ in cb.seen)
            # at a callback the fraction left is still the one the last update set its step from
            for p, lrs in cb.seen[1:]:
                want = 3e-4 * p if anneal else 3e-4
                assert lrs == pytest.approx([want] * 3, rel=1e-6), (p, lrs)
    finally:
        torch.set_num_threads(threads)


def test_a_wrapper_pickled_with_the_old_attributes_resumes_and_bad_records_are_named():
    """A checkpoint's ResidualActionWrapper pickled by an older version (the base not yet acting on arrival)
    unpickles and steps as the additive residual; a record of a removed mode and a hand-edited run.json with a
    non-number feature setting are refused naming them."""
    import pickle

    from agents.factory import make_vec_env
    from agents.features import FeatureSpec
    from agents.residual import wrapper_kwargs

    env = ResidualActionWrapper(HydroSpeedEnv(**KW), base="tuned_pid_robust", scale=0.3)
    twin = ResidualActionWrapper(HydroSpeedEnv(**KW), base="tuned_pid_robust", scale=0.3)
    twin.reset(seed=2, options={"reference": 40.0})
    # as pickled by an older agents.residual: the base had not acted on the observation
    env.base.reset()
    env._obs, _ = env.env.reset(seed=2, options={"reference": 40.0})
    assert "_a_base" not in env.__dict__
    old = pickle.loads(pickle.dumps(env))
    for _ in range(5):
        a = np.array([0.2], np.float32)
        assert old.step(a)[4]["voltage"] == twin.step(a)[4]["voltage"]
    # the native VecEnv form likewise (its attributes as an older pickle restores them)
    res = {"base": "lqi_adaptive", "scale": 0.3, "task": {"episode_seconds": 0.5}}
    kw = {"episode_seconds": 0.5}
    ref = make_vec_env("HydroSpeed-v1", 2, 5, env_kwargs=kw, residual=res, vec="native")
    venv = make_vec_env("HydroSpeed-v1", 2, 5, env_kwargs=kw, residual=res, vec="native")
    ref.reset()
    venv.base.reset()  # the old reset: the base acted on the observation only at the first step
    venv._obs = venv.venv.reset()
    assert "_a_base" not in venv.__dict__
    for _ in range(120):  # past an episode end: the rows reset as before
        a = np.full((2, 1), 0.3, np.float32)
        assert np.array_equal(venv.step(a)[0], ref.step(a)[0])
    with pytest.raises(ValueError, match="features: settle_band must be a number, got None"):
        FeatureSpec.from_dict({"settle_band": None})
    for removed in ({"mode": "blend"}, {"mode": "gate", "band": 10.0}, {"observe": True}):
        with pytest.raises(ValueError, match="not supported: only the additive residual ships.*notebook-0.3"):
            wrapper_kwargs({"base": "lqi_adaptive", "scale": 0.15, **removed})
    assert wrapper_kwargs({"base": "lqi_adaptive", "scale": 0.15, "mode": "add", "observe": False})["scale"] == 0.15

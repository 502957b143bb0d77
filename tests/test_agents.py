"""agents/: the residual wrapper, the shaping term and the checkpoint state, each against a twin computed by hand."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv

from agents import checkpoint as ck
from agents.factory import make_env_fn, make_vec_env
from agents.residual import ResidualActionWrapper, make_base
from agents.shaping import TimeWeightedError, VecTimeWeightedError
from hydro_gym.envs import make
from hydro_gym.envs.spec import SPEED_SCALE


class _Record(gymnasium.Wrapper):
    """Remembers the action the wrapper above it passed down."""

    def step(self, action: object) -> tuple:
        self.last_action = np.array(action, copy=True)
        return self.env.step(action)


def test_residual_action_is_base_plus_scaled_correction_clipped() -> None:
    inner = _Record(make("HydroSpeed-v0"))
    wrapped = ResidualActionWrapper(inner, "default_pid", scale=0.3)
    twin, base = make("HydroSpeed-v0"), make_base("default_pid")
    obs_w, _ = wrapped.reset(seed=5)
    obs_t, _ = twin.reset(seed=5)
    base.reset()
    rng = np.random.default_rng(0)
    clipped = 0
    for k in range(120):
        a = np.array([rng.choice([-1.0, 1.0]) if k % 3 == 0 else rng.uniform(-1, 1)], dtype=np.float32)
        a_base, _ = base.predict(obs_t, deterministic=True)
        raw = np.asarray(a_base, dtype=np.float32).reshape(-1) + np.float32(0.3) * a
        total = np.clip(raw, -1.0, 1.0).astype(np.float32)
        clipped += int(abs(raw[0]) > 1.0)
        obs_w, r_w, term_w, trunc_w, info_w = wrapped.step(a)
        obs_t, r_t, term_t, trunc_t, info_t = twin.step(total)
        assert np.array_equal(inner.last_action, total) and inner.last_action.dtype == np.float32, k
        # exact: the wrapper must apply the very same float32 action
        assert np.array_equal(obs_w, obs_t) and r_w == r_t and (term_w, trunc_w) == (term_t, trunc_t), k
        assert info_w["voltage"] == info_t["voltage"]
    assert clipped > 0, "the clip branch was not exercised"


def test_time_weighted_error_term_is_exact() -> None:
    weight, seconds = 10.0, 2.0
    shaped = TimeWeightedError(make("HydroSpeed-v0"), weight, seconds)
    plain = make("HydroSpeed-v0")
    shaped.reset(seed=3)
    plain.reset(seed=3)
    for k in range(200):
        a = np.array([1.0 if k < 100 else -1.0], dtype=np.float32)
        _, r_s, *_, info_s = shaped.step(a)
        _, r_p, *_, info_p = plain.step(a)
        e = abs(info_p["reference"] - info_p["motor_speed"]) / SPEED_SCALE
        assert r_s == pytest.approx(r_p - weight * info_p["time"] / seconds * min(e, 2.0), rel=0, abs=1e-12), k
        assert info_s["time"] == info_p["time"]


class _Fixed(gymnasium.Env):
    """An env whose every step reports reward 1, speed 0 and the given reference and time."""

    observation_space = gymnasium.spaces.Box(-1, 1, (1,))
    action_space = gymnasium.spaces.Box(-1, 1, (1,))

    def __init__(self, reference: float, t: float) -> None:
        self.info = {"reference": reference, "motor_speed": 0.0, "time": t}

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        return np.zeros(1, dtype=np.float32), dict(self.info)

    def step(self, action: object) -> tuple[np.ndarray, float, bool, bool, dict]:
        return np.zeros(1, dtype=np.float32), 1.0, False, False, dict(self.info)


@pytest.mark.parametrize(
    ("reference", "t", "expected"),
    [
        (60.0, 1.0, 1.0 - 10.0 * 0.5 * 0.5),  # |e| / S = 0.5, half-way through the episode
        (-60.0, 2.0, 1.0 - 10.0 * 1.0 * 0.5),  # the sign of the error does not matter
        (300.0, 1.0, 1.0 - 10.0 * 0.5 * 2.0),  # |e| / S = 2.5, capped at 2
        (60.0, 0.0, 1.0),  # no weight at t = 0
    ],
)
def test_time_weighted_error_numbers(reference: float, t: float, expected: float) -> None:
    env = TimeWeightedError(_Fixed(reference, t), 10.0, 2.0)
    env.reset()
    assert SPEED_SCALE == 120.0
    assert env.step(np.zeros(1))[1] == pytest.approx(expected, rel=0, abs=1e-12)


def test_vec_time_weighted_error_matches_the_single_env_wrapper() -> None:
    single = DummyVecEnv([lambda: TimeWeightedError(make("HydroSpeed-v0"), 10.0, 2.0)])
    batched = VecTimeWeightedError(DummyVecEnv([lambda: make("HydroSpeed-v0")]), 10.0, 2.0)
    for v in (single, batched):
        v.seed(7)
    single.reset()
    batched.reset()
    for k in range(450):  # past one 400-step episode: the term of the last step uses the finished episode's info
        a = np.array([[np.sin(k / 20.0)]], dtype=np.float32)
        _, r1, d1, _ = single.step(a)
        _, r2, d2, _ = batched.step(a)
        assert r2[0] == pytest.approx(r1[0], rel=1e-6, abs=1e-6) and d1[0] == d2[0], k


@pytest.mark.parametrize("normalize", [False, True])
def test_env_state_capture_restores_the_exact_continuation(normalize: bool) -> None:
    venv = make_vec_env("HydroSpeed-v0", 2, 0, normalize_obs=normalize, normalize_reward=normalize,
                        residual={"base": "default_pid", "scale": 0.3}, itae_weight=10.0)  # fmt: skip
    venv.reset()
    actions = np.random.default_rng(1).uniform(-1, 1, size=(900, 2, 1)).astype(np.float32)
    for a in actions[:150]:
        venv.step(a)
    state = ck.capture_env_state(venv)
    first = [venv.step(a) for a in actions[150:]]  # crosses episode ends (auto-reset draws new plants)
    ck.restore_env_state(venv, state)
    again = [venv.step(a) for a in actions[150:]]
    for k, ((o1, r1, d1, _), (o2, r2, d2, _)) in enumerate(zip(first, again, strict=True)):
        assert np.array_equal(o1, o2) and np.array_equal(r1, r2) and np.array_equal(d1, d2), k


def test_state_snapshot_is_the_outermost_wrapper() -> None:
    venv = make_vec_env("HydroSpeed-v0", 1, 0)
    assert isinstance(venv.envs[0], ck.StateSnapshot)  # type: ignore[attr-defined]
    assert make_env_fn("HydroSpeed-v0")().__class__.__name__ == "Monitor"

"""The reference preview: rollout's ``preview`` hook, the suites' ``preview`` field, the ``Sine`` profile, and
the sampled MPC planning for a moving reference whose future it is given (``SampledMPC.set_references``).

Plants here are chosen by hand, never from the report's held-out seed.
"""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

from baselines import mpc
from hydro_gym.benchmark.scoring import run_suite
from hydro_gym.benchmark.suites import Ramp, Sine, Suite, build_suites
from hydro_gym.controllers import rollout
from hydro_gym.envs import HydroSpeedVectorEnv
from hydro_gym.envs.config import TaskConfig

NOMINAL = TaskConfig().base_params
REST = [0.0] * 5


class Recorder:
    """Records what rollout hands ``set_references``."""

    def __init__(self) -> None:
        self.refs: list[list[object]] = []

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return np.zeros((np.asarray(obs).shape[0], 1), np.float32), state

    def set_references(self, refs) -> None:
        self.refs.append(list(refs))


def _opts(reference, pump=NOMINAL.pump_speed_rad_s, beta=NOMINAL.bulk_modulus_pa):
    return {"reference": reference, "load_torque": 0.0, "initial_state": REST, "pump_speed": pump, "bulk_modulus": beta}


def test_sine_profile_is_a_picklable_value():
    s = Sine(40.0, 30.0, 0.5, phase=0.25)
    assert s(0.5) == pytest.approx(40.0 + 30.0 * math.sin(math.pi * 0.5 + 0.25))
    assert pickle.loads(pickle.dumps(s)) == s and hash(s) == hash(Sine(40.0, 30.0, 0.5, 0.25))
    with pytest.raises(AttributeError):
        s.offset = 1.0  # type: ignore[misc]


def test_rollout_hands_the_references_only_with_preview():
    """Callable profiles as given, constants as constant functions, None without a reference option."""
    ramp = Ramp(50.0, 1.0)
    opts = [_opts(ramp), _opts(-35.0), {"pump_speed": 200.0}]
    env = HydroSpeedVectorEnv(num_envs=3, domain_randomization=False, episode_seconds=0.02)
    ctrl = Recorder()
    rollout(env, ctrl, seed=[1, 2, 3], options=opts)
    assert ctrl.refs == []  # no preview: never called
    rollout(env, ctrl, seed=[1, 2, 3], options=opts, preview=True)
    assert len(ctrl.refs) == 1
    got = ctrl.refs[0]
    assert got[0] is ramp and got[2] is None
    assert callable(got[1]) and got[1](0.0) == -35.0 and got[1](3.7) == -35.0


def test_a_suite_with_preview_passes_it_and_only_then_changes_its_digest():
    s = build_suites({"heldout": 2, "load": 0, "tracking": 0, "out_of_box": 0})["heldout"]
    digest = s.digest()
    assert "preview" not in s.definition()  # the suites shipped without preview keep their digests
    on = Suite(**{**vars(s), "preview": True})
    assert on.definition()["preview"] is True and on.digest() != digest
    ctrl = Recorder()
    run_suite(ctrl, on.head(1))
    assert len(ctrl.refs) == 1 and ctrl.refs[0][0](1.0) == s.episodes[0]["reference"]
    ctrl = Recorder()
    run_suite(ctrl, s.head(1))
    assert ctrl.refs == []


def test_set_references_rejects_what_is_not_a_profile():
    ctrl = mpc.mpc_adaptive(TaskConfig())
    with pytest.raises(TypeError, match=r"refs\[1\]"):
        ctrl.set_references([Sine(0.0, 1.0, 1.0), 3.0])


@pytest.mark.parametrize("variant", ["adaptive", "oracle"])
def test_a_constant_profile_leaves_a_step_episode_bit_identical(variant):
    """Given the future of a constant set value, the MPC plans exactly as without it (every signal, bit for bit)."""
    plants = [(160.0, 1.5e9), (240.0, 4.5e9)]
    opts = [_opts(55.0, *plants[0]), _opts(-40.0, *plants[1])]
    runs = []
    for preview in (False, True):
        env = HydroSpeedVectorEnv(num_envs=2, domain_randomization=False, episode_seconds=0.5)
        runs.append(rollout(env, mpc.SampledMPC(TaskConfig(), variant), seed=[3, 4], options=opts, preview=preview))
    for a, b in zip(*runs, strict=True):
        for key in ("motor_speed", "pressure", "swash_angle", "action"):
            np.testing.assert_array_equal(a[key], b[key], err_msg=key)


def test_the_future_is_forgotten_by_a_full_reset_and_kept_across_episode_starts():
    ctrl = mpc.mpc_adaptive(TaskConfig())
    ctrl.set_references([Sine(40.0, 30.0, 0.5), None])
    assert ctrl.preview.tolist() == [True, False]
    ctrl.reset(np.array([True, False]))
    assert ctrl.preview.tolist() == [True, False]
    ctrl.reset()
    assert ctrl.preview.tolist() == [False, False]


def _sine_rms(preview: bool, plant: tuple[float, float], seconds: float = 2.0) -> float:
    env = HydroSpeedVectorEnv(num_envs=1, domain_randomization=False, episode_seconds=seconds)
    out = rollout(
        env, mpc.mpc_adaptive(TaskConfig()), seed=[0], options=[_opts(Sine(40.0, 30.0, 0.5), *plant)], preview=preview
    )[0]
    m = out["time"] >= 1.0
    return float(np.sqrt(np.mean((out["motor_speed"][m] - out["reference"][m]) ** 2)))


def test_a_sine_is_tracked_within_a_fraction_of_a_rad_per_s_when_its_future_is_given():
    """40 + 30 sin(pi t) rad/s on the nominal plant from rest: RMS error after 1 s below 0.3 rad/s with the
    future (0.092 measured), against 3.0 rad/s when the MPC plans for a constant set value."""
    plant = (NOMINAL.pump_speed_rad_s, NOMINAL.bulk_modulus_pa)
    with_future = _sine_rms(True, plant)
    assert with_future < 0.3
    assert _sine_rms(False, plant) > 5.0 * with_future

"""baselines.trim.StictionTrim: a planned two-step pulse after the swashplate sticks off the set value."""

from __future__ import annotations

import numpy as np
import pytest

from baselines.lqi import lqi_adaptive
from baselines.trim import StictionTrim
from hydro_gym.controllers import BatchController, rollout
from hydro_gym.envs import HydroSpeedVectorEnv, TaskConfig

CFG = TaskConfig()
# plants and set values from rest on which _HoldWhenStuck ends 0.5-1.8 rad/s off (benchmark.suites.heldout_plants,
# seed 4242, rounded)
PLANTS = [
    {"pump_speed": 184.7, "bulk_modulus": 1.6e9, "reference": 38.7},
    {"pump_speed": 204.4, "bulk_modulus": 4.7e9, "reference": -46.7},
    {"pump_speed": 207.5, "bulk_modulus": 3.0e9, "reference": -59.4},
    {"pump_speed": 241.5, "bulk_modulus": 3.9e9, "reference": -27.4},
    {"pump_speed": 153.6, "bulk_modulus": 2.5e9, "reference": 28.5},
]


class _HoldWhenStuck(BatchController):
    """``lqi_adaptive`` until the plate first sticks more than 0.05 rad/s off the set value (after 0.1 s), then
    that voltage for ever: a loop that lands off and stays there (it publishes the LQI's plant estimate)."""

    def __init__(self) -> None:
        self.inner = lqi_adaptive(CFG)
        self.held = None
        self.t = 0

    def _forget(self, mask=None) -> None:
        self.inner.reset(mask)
        self.held, self.t = None, 0

    def estimate(self):
        return self.inner.estimate()

    def act(self, obs, deterministic=True):
        a, _ = self.inner.predict(obs, deterministic=deterministic)
        a = np.array(a, dtype=np.float32).reshape(-1, 1)
        if self.held is None:
            self.held = np.full(a.shape, np.nan, np.float32)
        self.t += 1
        err = np.abs(obs[:, 0]) * 120.0
        stick = (obs[:, 4] == 0.0) & (err > 0.05) & (self.t > 20) & np.isnan(self.held[:, 0])
        self.held[stick] = np.asarray(obs[stick, 8:9], np.float32)  # the voltage it applied last
        return np.where(np.isnan(self.held), a, self.held)


def _run(controller, plants=PLANTS):
    opts = [{**p, "load_torque": 0.0, "initial_state": [0.0] * 5} for p in plants]
    env = HydroSpeedVectorEnv(num_envs=len(plants), domain_randomization=False)
    try:
        return rollout(env, controller, seed=list(range(len(plants))), options=opts)
    finally:
        env.close()


def _end_error(series) -> np.ndarray:
    return np.array([np.mean(np.abs(s["reference"][-40:] - s["motor_speed"][-40:])) for s in series])


def test_the_trim_lands_what_a_loop_leaves_off_and_passes_it_through_until_then():
    base = _run(_HoldWhenStuck())
    trim = StictionTrim(_HoldWhenStuck(), CFG)
    trimmed = _run(trim)
    before, after = _end_error(base), _end_error(trimmed)
    assert (before > 0.5).all()  # the test needs offsets to remove
    assert trim.pulses >= len(PLANTS)
    assert (after < 0.01).all(), (before, after)
    for b, t in zip(base, trimmed, strict=True):
        # the same voltages until the first pulse: the trim only ever acts on a stuck, settled plate
        differs = np.flatnonzero(b["voltage"] != t["voltage"])
        first = int(differs[0]) if differs.size else len(b["voltage"])
        assert first > 20
        assert np.array_equal(b["voltage"][:first], t["voltage"][:first])
        assert np.all(t["swash_speed"][first - 4 : first] == 0.0) or first == len(b["voltage"])


def test_the_trim_lands_a_feedback_loop_that_reacts_to_its_pulse():
    """The plan assumes the holding voltage after the pulse; a real inner loop keeps acting. lqi_adaptive lands
    this plant 0.024 rad/s off; inside the trim, under 0.01."""
    plant = [{"pump_speed": 155.8, "bulk_modulus": 1.9e9, "reference": -68.2}]
    base = _end_error(_run(lqi_adaptive(CFG), plant))
    trim = StictionTrim(lqi_adaptive(CFG), CFG)
    after = _end_error(_run(trim, plant))
    assert base[0] > 0.02 and trim.pulses >= 1 and after[0] < 0.01, (base, after)


def test_a_batch_is_trimmed_as_each_plant_alone():
    trim = StictionTrim(_HoldWhenStuck(), CFG)
    together = _run(trim)
    assert trim.pulses >= len(PLANTS)
    untrimmed = _run(_HoldWhenStuck())
    for k, p in enumerate(PLANTS[:3]):
        alone = _run(StictionTrim(_HoldWhenStuck(), CFG), [p])[0]
        # seeds differ (k vs 0) but every episode draw is overridden by the options: the same plant and start
        np.testing.assert_array_equal(alone["voltage"], together[k]["voltage"])
        assert not np.array_equal(alone["voltage"], untrimmed[k]["voltage"])  # it was trimmed


def test_reset_with_a_mask_forgets_only_those_rows():
    trim = StictionTrim(lqi_adaptive(CFG), CFG)
    obs = np.zeros((3, 9), np.float32)
    trim.predict(obs)
    trim._queued[:] = 1.0
    trim._settled[:] = 5
    trim._wait[:] = 3
    trim._last_speed[:] = 7.0
    trim.trimming[:] = True
    trim.reset(np.array([True, False, True]))
    assert np.isnan(trim._queued[[0, 2]]).all() and trim._queued[1] == 1.0
    assert list(trim._settled) == [0, 5, 0] and list(trim._wait) == [0, 3, 0]
    assert np.isnan(trim._last_speed[[0, 2]]).all() and trim._last_speed[1] == 7.0
    assert list(trim.trimming) == [False, True, False]
    # a single env's episode start (1-D observation) also forgets the row
    one = StictionTrim(lqi_adaptive(CFG), CFG)
    one.predict(np.zeros(9, np.float32))
    one._settled[:], one._queued[:] = 5, 1.0
    one.predict(np.zeros(9, np.float32), episode_start=np.array([True]))
    assert one._settled[0] <= 1 and np.isnan(one._queued[0])
    with pytest.raises(AttributeError):
        StictionTrim.__getattr__(trim, "inner")
    with pytest.raises(AttributeError):
        StictionTrim.__getattr__(trim, "__deepcopy__")  # special names are the trim's own, not forwarded
    assert trim.ident is trim.inner.ident  # public names are forwarded
    # the plant estimate is published by the inner controller, and the trim passes it on
    np.testing.assert_array_equal(trim.estimate().theta, trim.inner.ident.theta)


def test_a_trim_pickles_and_copies_with_its_memory():
    import copy
    import pickle

    trim = StictionTrim(_HoldWhenStuck(), CFG)
    _run(trim)
    for clone in (pickle.loads(pickle.dumps(trim)), copy.deepcopy(trim)):
        assert isinstance(clone, StictionTrim) and clone.pulses == trim.pulses
        assert np.array_equal(clone._settled, trim._settled) and clone.inner is not trim.inner


def test_the_trimmed_agent_set_is_registered_as_hybrid():
    from baselines.trim import StictionTrim as T
    from report.registry import PRETRAINED, load_agent, load_controller, manifest_entries, read_manifest

    entry = read_manifest()["ppo_residual_trim"]
    assert entry["trim"] is True and entry["family"] == "hybrid"  # a policy inside a planner is not rl
    (e,), _ = manifest_entries(["ppo_residual_trim"])
    assert e.family == "hybrid"
    ctrl = load_controller("ppo_residual_trim")
    assert isinstance(ctrl, T) and ctrl.estimate() is not None  # the residual passes its base's estimate on
    assert not isinstance(load_agent(PRETRAINED / "ppo_residual_trim_seed0"), T)  # the folder alone: untrimmed
    # one trim per scenario configuration (its period, limits, plant model), around the one loaded agent
    other = TaskConfig(plant_model="listing")
    again = load_controller("ppo_residual_trim", cfg=other)
    assert again.cfg is other and ctrl.cfg is not other and again.inner is ctrl.inner


def test_a_manifest_trim_flag_must_be_a_bool(tmp_path):
    import json
    import shutil

    from report.registry import PRETRAINED, ReportError, manifest_entries

    for s in range(3):
        shutil.copytree(PRETRAINED / f"ppo_residual_trim_seed{s}", tmp_path / f"r{s}")
    entry = {"seeds": [0, 1, 2], "folder": "r{seed}", "kind": "ppo_residual"}
    (tmp_path / "manifest.json").write_text(json.dumps({"agents": {"t": {**entry, "trim": "false"}}}))
    with pytest.raises(ReportError, match='"trim" must be true or false'):
        manifest_entries(pretrained=tmp_path)
    (tmp_path / "manifest.json").write_text(json.dumps({"agents": {"t": {**entry, "trim": True}}}))
    entries, _ = manifest_entries(pretrained=tmp_path)
    assert entries[0].trim and "StictionTrim" in entries[0].description

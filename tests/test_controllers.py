"""The controller contract: every named controller is built for its task, and the one base owns ``predict``.

* Every controller of the report's registry and every residual base, built for a task of 10 ms and 12 V
  (not the env's default 5 ms / 24 V), acts at that period and voltage: its normalised action is its law's
  voltage over 12 V, its law stays within 12 V (the paper's PID has no limit, as in the paper), its clocks and
  integrators run at 10 ms, and a new episode (``episode_start``, one observation or a batch) forgets exactly
  what a fresh controller would not know.
* :class:`hydro_gym.controllers.BatchController` itself: single and batch shapes, ``episode_start`` forgetting
  exactly those rows, a new batch size, the clip, float32.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest

from hydro_gym.envs import TaskConfig
from hydro_gym.envs.spec import OBS_SIZE, SPEED_SCALE, Obs, decode

TASK = TaskConfig(dt=0.01, max_voltage=12.0)
#: registry rows whose law has no output limit (the paper's cascade, faithful to the paper)
UNLIMITED = {"paper_pid"}


def _obs(n: int = 1, error: float = 5.0, reference: float = 40.0) -> np.ndarray:
    """``n`` observations of a plant at rest ``error`` rad/s below the set value ``reference``."""
    o = np.zeros((n, OBS_SIZE), dtype=np.float32)
    o[:, Obs.REFERENCE] = reference / SPEED_SCALE
    o[:, Obs.MOTOR_SPEED] = (reference - error) / SPEED_SCALE
    o[:, Obs.ERROR] = error / SPEED_SCALE
    return o


def _registry_names() -> list[str]:
    from report.registry import REGISTRY

    return sorted(REGISTRY)


def _build(name: str):
    from report.registry import REGISTRY

    return REGISTRY[name].make(TASK, 0)


def _parts(ctrl):
    """The controller and everything it is made of (a trim's inner, a residual's base, their PIDs)."""
    seen, todo = [], [ctrl]
    while todo:
        c = todo.pop()
        if any(c is s for s in seen):
            continue
        seen.append(c)
        d = getattr(c, "__dict__", {})
        todo += [d[k] for k in ("inner", "base", "speed_pid", "angle_pid", "angle_pi", "pi", "ident") if k in d]
    return seen


def _check_task(ctrl) -> None:
    for part in _parts(ctrl):
        d = part.__dict__
        if "dt" in d:
            assert d["dt"] == TASK.dt, (type(part).__name__, d["dt"])
        for key in ("max_voltage", "v_max"):
            if key in d:
                assert d[key] == TASK.max_voltage, (type(part).__name__, key, d[key])
        if "cfg" in d:
            assert d["cfg"].dt == TASK.dt and d["cfg"].max_voltage == TASK.max_voltage, type(part).__name__
        if "u_max" in d and type(part).__name__ == "PID" and np.isfinite(d["u_max"]).all() and d["u_max"].max() > 1:
            assert d["u_max"].max() == TASK.max_voltage  # the angle loop's voltage limit, not the speed loop's angle


@pytest.mark.parametrize("name", _registry_names())
def test_a_registry_controller_acts_at_its_tasks_period_and_voltage(name):
    """Its action is its law's volts / 12 V; its law stays within 12 V; everything in it runs at 10 ms."""
    ctrl = _build(name)
    _check_task(ctrl)
    obs = _obs(2, error=np.float32(3.0))
    twin = copy.deepcopy(ctrl)
    action, _ = ctrl.predict(obs, episode_start=np.ones(2, dtype=bool))
    twin.reset(np.ones(2, dtype=bool))
    volts = np.asarray(twin.voltage(decode(obs)), dtype=np.float64)
    # the normalised action is the law's voltage over the task's 12 V (float32 of the clipped ratio)
    np.testing.assert_array_equal(action[:, 0], np.clip(volts / TASK.max_voltage, -1, 1).astype(np.float32))
    # a large error: the action saturates at +-1 = +-12 V, and the law itself asks for no more than 12 V
    big = _build(name)
    for _ in range(3):
        a, _ = big.predict(_obs(2, error=60.0))
        assert a.dtype == np.float32 and np.all(np.abs(a) <= 1.0)
    if name not in UNLIMITED:
        v = np.asarray(copy.deepcopy(big).voltage(decode(_obs(2, error=60.0))))
        assert np.all(np.abs(v) <= TASK.max_voltage + 1e-9), v


@pytest.mark.parametrize("name", _registry_names())
def test_a_new_episode_forgets_what_a_fresh_controller_does_not_know(name):
    """After 20 steps of one plant, ``episode_start`` (one observation, then a batch) acts as a fresh controller."""
    for n in (None, 3):
        ctrl, fresh = _build(name), _build(name)
        for k in range(20):
            o = _obs(n or 1, error=5.0 - 0.2 * k)
            ctrl.predict(o[0] if n is None else o)
        o = _obs(n or 1, error=2.0, reference=-30.0)
        o = o[0] if n is None else o
        start = np.ones(n or 1, dtype=bool)
        a, _ = ctrl.predict(o, episode_start=start)
        b, _ = fresh.predict(o, episode_start=start)
        np.testing.assert_array_equal(a, b)
        assert a.shape == ((1,) if n is None else (n, 1))


@pytest.mark.parametrize("base", ["tuned_pid", "tuned_pid_robust", "tuned_pid_fc", "default_pid", "lqi_adaptive"])
def test_a_residual_base_acts_at_its_tasks_period_and_voltage(base):
    """A residual agent's base, built for the env it wraps (10 ms, 12 V), is a controller of that task."""
    from agents.residual import ResidualActionWrapper
    from hydro_gym.envs import HydroSpeedEnv

    env = ResidualActionWrapper(HydroSpeedEnv(dt=TASK.dt, max_voltage=TASK.max_voltage), base=base, scale=0.1)
    ctrl = env.base
    _check_task(ctrl)
    obs = _obs(1, error=3.0)
    twin = copy.deepcopy(ctrl)
    action, _ = ctrl.predict(obs)
    volts = np.asarray(twin.voltage(decode(obs)), dtype=np.float64)
    np.testing.assert_array_equal(action[:, 0], np.clip(volts / TASK.max_voltage, -1, 1).astype(np.float32))


# --------------------------------------------------------------------------- the base class


def _counter():
    """A base-class controller whose law is ``volts = k * 30`` per row, ``k`` the steps its row has seen."""
    from hydro_gym.controllers import BatchController

    class Counter(BatchController):
        def __init__(self) -> None:
            self.max_voltage = 12.0
            self.resized: list[int] = []
            self.count = np.zeros(0)

        def _resize(self, n: int) -> None:
            self.resized.append(n)
            self.count = np.zeros(n)

        def _forget(self, mask) -> None:
            self.count[slice(None) if mask is None else mask] = 0.0

        def voltage(self, signals):
            self.count = self.count + 1.0
            return self.count * 3.0 + 0.0 * signals["error"]

    return Counter()


def test_the_base_gives_float32_of_the_inputs_shape_and_clips():
    c = _counter()
    one, state = c.predict(_obs(1)[0], state="kept")
    assert one.shape == (1,) and one.dtype == np.float32 and state == "kept"
    assert one[0] == np.float32(3.0 / 12.0)  # volts over the task's max_voltage
    batch, _ = c.predict(_obs(4))
    assert batch.shape == (4, 1) and batch.dtype == np.float32 and c.resized == [1, 4]
    for _ in range(5):
        batch, _ = c.predict(_obs(4))
    assert np.all(batch == 1.0)  # 18 V asked, clipped to +-1
    with pytest.raises(ValueError, match="observation must have shape"):
        c.predict(np.zeros((2, OBS_SIZE + 1), dtype=np.float32))


def test_episode_start_and_reset_forget_exactly_those_rows():
    c = _counter()
    for _ in range(2):
        c.predict(_obs(3))
    a, _ = c.predict(_obs(3), episode_start=np.array([False, True, False]))
    np.testing.assert_array_equal(a[:, 0], np.float32([9.0 / 12, 3.0 / 12, 9.0 / 12]))
    c.reset(np.array([True, False, False]))
    np.testing.assert_array_equal(c.count, [0.0, 1.0, 3.0])
    c.reset()
    np.testing.assert_array_equal(c.count, [0.0, 0.0, 0.0])
    c.reset(np.array([True, False]))  # a mask of a new length: that many fresh rows
    assert c.count.shape == (2,) and c.n == 2
    # a single observation's episode start forgets its row too
    c.predict(_obs(1)[0])
    c.predict(_obs(1)[0])
    a, _ = c.predict(_obs(1)[0], episode_start=np.array([True]))
    assert a[0] == np.float32(3.0 / 12.0)


def test_a_wrapper_forwards_forgetting_and_the_plant_estimate():
    """StictionTrim on the adaptive LQI: the trim's estimate is the LQI's, and an episode start reaches it."""
    from baselines.lqi import lqi_adaptive
    from baselines.trim import StictionTrim

    inner = lqi_adaptive(TASK)
    trim = StictionTrim(inner, TASK)
    for _ in range(5):
        trim.predict(_obs(2))
    inner.ident.theta[:, 0] = [180.0, 230.0]
    est = trim.estimate()
    np.testing.assert_array_equal(est.pump_speed_rad_s, [180.0, 230.0])
    assert est.n == 2 and est.coefficient_rows([1]).shape[0] == 1
    inner.ident.theta[0, 0] = 100.0
    assert est.pump_speed_rad_s[0] == 180.0  # a snapshot, not a view
    trim.predict(_obs(2), episode_start=np.array([True, False]))
    # row 0 starts over at the prior (no transition of its new episode seen yet); row 1 keeps its estimate
    np.testing.assert_array_equal(inner.ident.theta[0], inner.ident.theta0)
    np.testing.assert_array_equal(inner.plant[0], inner.ident.theta0)
    assert abs(inner.ident.theta[1, 0] - 230.0) < 20.0

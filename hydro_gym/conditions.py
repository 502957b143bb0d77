"""Real-drive conditions: sensor noise and quantisation, measurement and actuator delays, a drifting pump.

Pure and batched, one row per episode, and off by default (:class:`Conditions` with every level 0 changes
nothing). A drive in a machine measures its speed with a quantised, noisy sensor, reads pressure and current
through transducers of finite accuracy, acts a computation period late, and its prime mover sags under load.
This module models each, with units:

* **noise** on each measured signal (motor speed and swashplate speed [rad/s], swashplate angle [rad], pump
  pressure [Pa], armature current [A]): white, zero-mean, with the given standard deviation. The samples
  are approximately normal (the sum of twelve uniforms, minus six: bounded at six sigma) and computed by a
  counter-based hash of the episode's key, the step and the channel, with integer and exact float
  arithmetic only, so a row of a vector env draws exactly what a single env seeded alike draws, whatever
  the batch size;
* **quantisation** of the measured motor speed to a multiple of ``speed_quantum`` [rad/s] (an encoder of
  ``L`` lines differentiated over a period ``T`` resolves ``2 pi / (L T)``: :meth:`Conditions.encoder`);
* **measurement delay** [control steps]: the observation at step ``k`` is the measurement of step ``k - d``;
* **actuator delay** [control steps]: the voltage applied over step ``k`` is the action given at ``k - d``
  (the previous actions before the episode's first step are its starting action);
* **pump drift**: the prime mover's speed sags in proportion to the load torque (``pump_sag`` [1/(N m)],
  the fraction lost per N m) and wanders as a bounded random walk (``pump_walk`` [rad/s per sqrt(s)],
  clipped to ``+-pump_walk_bound`` [rad/s]).

:class:`ConditionState` holds the delay lines, the keys and the walk of a batch; the env's batch applies it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

__all__ = ["Conditions", "ConditionState", "NOISE_CHANNELS", "normal", "uniform", "episode_keys"]

FloatArray = npt.NDArray[np.float64]

#: The measured signals that carry noise, in channel order (the ``Conditions`` field is ``<name>_noise``).
NOISE_CHANNELS = ("speed", "swash_speed", "angle", "pressure", "current")
#: The channel of the pump's random walk (after the sensors').
_WALK_CHANNEL = len(NOISE_CHANNELS)
#: The channels of the randomised levels' draws (after the walk's): noise, quantum, sag, walk, two delays.
_LEVEL_CHANNEL = _WALK_CHANNEL + 1

_M64 = np.uint64(0xFFFFFFFFFFFFFFFF)
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)


def _splitmix(z: npt.NDArray[np.uint64]) -> npt.NDArray[np.uint64]:
    """SplitMix64's finaliser: a bijective 64-bit hash (wrapping arithmetic)."""
    with np.errstate(over="ignore"):
        z = (z + _GOLDEN) & _M64
        z = ((z ^ (z >> np.uint64(30))) * _MIX1) & _M64
        z = ((z ^ (z >> np.uint64(27))) * _MIX2) & _M64
        return z ^ (z >> np.uint64(31))


def normal(keys: npt.NDArray[np.uint64], step: Any, channel: int) -> FloatArray:
    """Approximately standard-normal samples, one per key, for ``step`` (one or one per key) and ``channel``.

    Twelve 16-bit uniforms from three hashes of ``(key, step, channel)``, summed minus six: mean 0, variance
    1, within [-6, 6]. Every operation is exact, so the value of a key does not depend on the batch it is in.
    """
    k = np.asarray(keys, dtype=np.uint64)
    with np.errstate(over="ignore"):
        st = np.asarray(step).astype(np.uint64)
        base = _splitmix(k ^ ((st * np.uint64(0x100000001B3)) & _M64))
        base = _splitmix(base ^ np.uint64(channel + 1))
    total = np.zeros(k.shape, dtype=np.float64)
    for j in range(3):
        h = _splitmix(base ^ np.uint64(j + 1))
        for s in (0, 16, 32, 48):
            total += ((h >> np.uint64(s)) & np.uint64(0xFFFF)).astype(np.float64)
    # twelve uniforms on (0, 1): (u + 0.5) / 65536 each; their sum minus 6
    return (total + 6.0) / 65536.0 - 6.0


def uniform(keys: npt.NDArray[np.uint64], channel: int) -> FloatArray:
    """Uniform samples on [0, 1), one per key, for ``channel`` (53 bits of a hash of the key and the channel)."""
    k = np.asarray(keys, dtype=np.uint64)
    h = _splitmix(_splitmix(k ^ np.uint64(0xD1B54A32D192ED03)) ^ np.uint64(channel + 1))
    return (h >> np.uint64(11)).astype(np.float64) * (1.0 / 9007199254740992.0)


def episode_keys(draws: FloatArray) -> npt.NDArray[np.uint64]:
    """One 64-bit key per row of an episode's uniform draws ``(n, m)`` (a hash of their bits).

    The conditions' noise, walk and randomised levels come from this key, so they take no number from the
    env's generator: an env without conditions draws exactly what it drew before they existed, and a row of a
    vector env sees what a single env seeded alike sees.
    """
    bits = np.ascontiguousarray(draws, dtype=np.float64).view(np.uint64)
    key = np.zeros(bits.shape[0], dtype=np.uint64)
    for j in range(bits.shape[1]):
        key = _splitmix(key ^ bits[:, j])
    return key


@dataclass(frozen=True)
class Conditions:
    """The real-drive condition levels of a task (every level 0: ideal sensors, no delay, a constant pump).

    Attributes:
        speed_noise: std of the noise on the measured motor speed [rad/s].
        swash_speed_noise: std of the noise on the measured swashplate speed [rad/s].
        angle_noise: std of the noise on the measured swashplate angle [rad].
        pressure_noise: std of the noise on the measured pump pressure [Pa].
        current_noise: std of the noise on the measured armature current [A].
        speed_quantum: resolution of the measured motor speed [rad/s] (0: none), applied after the noise.
        measurement_delay: control steps between a measurement and the observation that carries it.
        actuator_delay: control steps between an action and the voltage it sets.
        pump_sag: fraction of the pump speed lost per N m of load torque [1/(N m)].
        pump_walk: intensity of the pump speed's random walk [rad/s per sqrt(s)].
        pump_walk_bound: bound of the random walk [rad/s].
        randomize: each episode draws its own levels: every noise, quantum and drift level times its own
            ``U(0, 1)``, and each delay uniform in ``0..level`` (for training over a range of drives).
    """

    speed_noise: float = 0.0
    swash_speed_noise: float = 0.0
    angle_noise: float = 0.0
    pressure_noise: float = 0.0
    current_noise: float = 0.0
    speed_quantum: float = 0.0
    measurement_delay: int = 0
    actuator_delay: int = 0
    pump_sag: float = 0.0
    pump_walk: float = 0.0
    pump_walk_bound: float = 0.0
    randomize: bool = False

    def __post_init__(self) -> None:
        """Check every level (one-line errors naming the field and its allowed range)."""
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name == "randomize":
                if not isinstance(v, bool):
                    raise ValueError(f"conditions: randomize must be true or false, got {v!r}")
            elif f.name.endswith("_delay"):
                if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 0 <= int(v) <= 50:
                    raise ValueError(f"conditions: {f.name} must be an integer number of steps in [0, 50], got {v!r}")
                object.__setattr__(self, f.name, int(v))
            else:
                if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
                    raise ValueError(f"conditions: {f.name} must be a number >= 0, got {v!r}")
                if not (math.isfinite(float(v)) and float(v) >= 0.0):
                    raise ValueError(f"conditions: {f.name} must be finite and >= 0, got {v!r}")
                object.__setattr__(self, f.name, float(v))
        if self.pump_sag >= 0.2:
            raise ValueError(
                f"conditions: pump_sag must be < 0.2 per N m (5 N m would stop the pump), got {self.pump_sag}"
            )

    @classmethod
    def encoder(cls, lines: int, period: float, **kwargs: Any) -> Conditions:
        """Conditions with the motor speed quantised as an encoder resolves it.

        ``lines`` lines differentiated over ``period`` [s]: a quantum of ``2 pi / (lines period)`` [rad/s].
        """
        if lines < 1 or not period > 0:
            raise ValueError(f"encoder: lines >= 1 and period > 0, got {lines!r}, {period!r}")
        return cls(speed_quantum=2.0 * math.pi / (lines * period), **kwargs)

    @classmethod
    def from_value(cls, value: Any) -> Conditions:
        """``value`` as :class:`Conditions`: itself, a mapping of its fields, or None (the ideal drive)."""
        if value is None:
            return cls()
        if isinstance(value, cls):
            return value
        if isinstance(value, dict):
            known = {f.name for f in dataclasses.fields(cls)}
            unknown = sorted(set(value) - known)
            if unknown:
                raise ValueError(f"conditions: unknown field(s) {unknown}; known: {sorted(known)}")
            return cls(**value)
        raise ValueError(f"conditions must be a Conditions, a dict of its fields or None, got {value!r}")

    @property
    def noise(self) -> FloatArray:
        """The noise levels in :data:`NOISE_CHANNELS` order."""
        return np.array([getattr(self, f"{c}_noise") for c in NOISE_CHANNELS])

    @property
    def active(self) -> bool:
        """Whether any condition is on."""
        return any(getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "randomize")

    @property
    def drifts(self) -> bool:
        """Whether the pump speed moves within an episode."""
        return bool(self.pump_sag or (self.pump_walk and self.pump_walk_bound))


class ConditionState:
    """The conditions' memory for a batch of ``n`` episodes: per-row keys and levels, delay lines, the walk.

    Args:
        cond: the levels.
        n: rows.
        n_obs: measured columns (the measurement delay line holds them).
    """

    def __init__(self, cond: Conditions, n: int, n_obs: int) -> None:
        self.cond = cond
        self.n = n
        self.keys = np.zeros(n, dtype=np.uint64)
        self.noise = np.tile(cond.noise, (n, 1))  # (n, channels): each row's levels
        self.quantum = np.full(n, cond.speed_quantum)
        self.sag = np.full(n, cond.pump_sag)
        self.walk_level = np.full(n, cond.pump_walk)
        self.walk = np.zeros(n)
        self.steps = np.zeros(n, dtype=np.int64)
        dm, da = cond.measurement_delay, cond.actuator_delay
        self.m_delay = np.full(n, dm, dtype=np.int64)
        self.a_delay = np.full(n, da, dtype=np.int64)
        self.obs_line = np.zeros((n, dm + 1, n_obs))
        self.act_line = np.zeros((n, da + 1))
        self._fresh = np.ones(n, dtype=np.bool_)

    def reset(self, rows: npt.NDArray[np.intp], keys: npt.NDArray[np.uint64], start_action: FloatArray) -> None:
        """New episodes in ``rows`` with their ``keys`` (:func:`episode_keys`); with ``randomize``, their levels.

        The action line is filled with the starting action; the measurement line by the first :meth:`observe`.
        """
        c = self.cond
        self.keys[rows] = keys
        if c.randomize:
            scale = np.stack([uniform(keys, _LEVEL_CHANNEL + j) for j in range(4)], axis=1)
            self.noise[rows] = c.noise[None, :] * scale[:, :1]
            self.quantum[rows] = c.speed_quantum * scale[:, 1]
            self.sag[rows] = c.pump_sag * scale[:, 2]
            self.walk_level[rows] = c.pump_walk * scale[:, 3]
            m_u, a_u = uniform(keys, _LEVEL_CHANNEL + 4), uniform(keys, _LEVEL_CHANNEL + 5)
            self.m_delay[rows] = np.minimum((m_u * (c.measurement_delay + 1)).astype(np.int64), c.measurement_delay)
            self.a_delay[rows] = np.minimum((a_u * (c.actuator_delay + 1)).astype(np.int64), c.actuator_delay)
        self.walk[rows] = 0.0
        self.steps[rows] = 0
        self.act_line[rows] = start_action[:, None]
        self._fresh[rows] = True

    def apply_action(self, a: FloatArray) -> FloatArray:
        """The actions applied this step (``a`` given now, delayed per row); the line shifts by one."""
        line = self.act_line
        line[:, 1:] = line[:, :-1]
        line[:, 0] = a
        return line[np.arange(self.n), self.a_delay]

    def pump(self, pump0: FloatArray, load: FloatArray, dt: float) -> FloatArray:
        """The pump speeds this step [rad/s]: the episode's speed, sagging under ``load`` [N m], plus the walk."""
        c = self.cond
        if c.pump_walk and c.pump_walk_bound:
            # each row's own step index: rows of one batch run at different points of their episodes
            step = normal(self.keys, self.steps, _WALK_CHANNEL)
            bound = c.pump_walk_bound
            self.walk = np.clip(self.walk + self.walk_level * math.sqrt(dt) * step, -bound, bound)
        return pump0 * (1.0 - self.sag * np.abs(load)) + self.walk

    def measure(self, signals: FloatArray, rows: npt.NDArray[np.intp] | None = None) -> FloatArray:
        """Noisy, quantised measurements of ``signals`` (rows, channels) in :data:`NOISE_CHANNELS` order [SI].

        ``rows``: the batch rows the signals belong to (all by default).
        """
        sel = slice(None) if rows is None else rows
        keys, steps, noise, q = self.keys[sel], self.steps[sel], self.noise[sel], self.quantum[sel]
        out = np.array(signals, dtype=np.float64, copy=True)
        for j in range(len(NOISE_CHANNELS)):
            lv = noise[:, j]
            if lv.any():
                out[:, j] += lv * normal(keys, steps, j)
        if q.any():
            out[:, 0] = np.where(q > 0, np.round(out[:, 0] / np.where(q > 0, q, 1.0)) * q, out[:, 0])
        return out

    def observe(self, obs: FloatArray, rows: npt.NDArray[np.intp] | None = None) -> FloatArray:
        """What each row sees now: the measurement of ``m_delay`` steps ago (``obs``: this step's, ``(rows, n_obs)``).

        ``rows``: the batch rows observed (all by default; a reset observes only its own rows).
        """
        if rows is None:
            rows = np.arange(self.n)
        line = self.obs_line[rows]
        fresh = self._fresh[rows]
        if fresh.any():  # an episode's first observation: nothing older has been measured yet
            line[fresh] = obs[fresh][:, None, :]
            self._fresh[rows] = False
        line[:, 1:] = line[:, :-1]
        line[:, 0] = obs
        self.obs_line[rows] = line
        self.steps[rows] += 1
        return line[np.arange(rows.shape[0]), self.m_delay[rows]]

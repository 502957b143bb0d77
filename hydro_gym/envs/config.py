"""The keywords of HydroSpeed-v0 and their defaults: the one list, validated.

Every script, baseline and test reads the env's defaults (24 V, 5 ms, 3 A, the randomisation
box, the reference range, the reward weights) from :class:`TaskConfig` or from the env it runs on,
never from a restated constant.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from hydro_gym.conditions import Conditions
from hydro_gym.dynamics import substeps_for
from hydro_gym.envs.reward import reward_bound
from hydro_gym.envs.spec import ANGLE_SCALE, CURRENT_SCALE, PRESSURE_SCALE, SPEED_SCALE, SWASH_SPEED_SCALE
from hydro_gym.params import PlantParams

__all__ = ["TaskConfig", "check_finite", "VERSIONS", "version_kwargs", "SENSORS", "REAL_DRIVE"]


def _range(name: str, value: Any, *, allow_zero_low: bool = False) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a (low, high) pair of numbers, got {value!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if lo < 0.0 or (lo == 0.0 and not allow_zero_low) or hi < lo:
        bound = "0 <=" if allow_zero_low else "0 <"
        raise ValueError(f"{name} must satisfy {bound} low <= high, got {value!r}")
    return lo, hi


def check_finite(
    name: str, value: Any, *, positive: bool = False, non_negative: bool = False, inf_ok: bool = False
) -> float:
    """``value`` as a float; ``ValueError`` naming ``name`` unless it is a real number of the asked kind."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    v = float(value)
    if math.isnan(v) or (math.isinf(v) and not inf_ok):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if positive and not v > 0.0:
        raise ValueError(f"{name} must be positive, got {value!r}")
    if non_negative and not v >= 0.0:
        raise ValueError(f"{name} must be non-negative, got {value!r}")
    return v


@dataclass(frozen=True)
class TaskConfig:
    """The keywords of HydroSpeed-v0, validated; every bad value raises ``ValueError``.

    See :class:`~hydro_gym.envs.hydro_speed.HydroSpeedEnv` for the meaning of each field.
    """

    max_voltage: float = 24.0  # V, action +-1 maps to +-max_voltage
    max_current: float = 3.0  # A, drive current limit (inf: the paper's ideal source)
    dt: float = 0.005  # s, control period
    episode_seconds: float = 2.0  # s, truncation time
    domain_randomization: bool = True
    pump_speed_range: tuple[float, float] = (150.0, 250.0)  # rad/s
    bulk_modulus_range: tuple[float, float] = (1.0e9, 5.0e9)  # Pa
    pump_speed: float | None = None  # rad/s, fixes the pump speed
    bulk_modulus: float | None = None  # Pa, fixes the bulk modulus
    params: PlantParams | None = None  # base plant (the paper's listing by default)
    plant_model: str | None = None  # "equations" | "listing" (None: params.model, "equations" by default)
    reference_range: tuple[float, float] = (20.0, 80.0)  # rad/s, |reference|
    moving_start_prob: float = 0.3  # probability of a settled start at a random speed
    reference_change_prob: float = 0.5  # probability of one mid-episode reference change
    moving_reference_prob: float = 0.0  # probability of a ramp or sine reference instead of steps (training)
    load_prob: float | None = None  # probability of one load-torque pulse (None: 0.5, 0 without randomisation)
    max_load_torque: float = 5.0  # N m, largest pulse magnitude
    w_error: float = 1.0  # weight of |e| / SPEED_SCALE
    w_overshoot: float = 1.0  # extra weight of the overshoot / SPEED_SCALE
    w_action: float = 0.01  # weight of a^2
    w_action_change: float = 0.01  # weight of (a - a_prev)^2
    w_precision: float = 0.0  # weight of |e| / (|e| + precision_scale) (v1: 1.0)
    precision_scale: float = 1.0  # rad/s, width of the precision term (v1: 0.1)
    w_action_rate: float = 0.0  # weight of |a - a_prev| (v1: 0.05)
    w_peak_overshoot: float = 0.0  # weight of the growth of the peak overshoot / step (v0, v1: 0)
    conditions: Conditions = Conditions()  # real-drive conditions (a Conditions or a dict of its fields; v2)

    def __post_init__(self) -> None:
        """Validate and normalise every field."""
        s = object.__setattr__
        s(self, "max_voltage", check_finite("max_voltage", self.max_voltage, positive=True))
        s(self, "max_current", check_finite("max_current", self.max_current, positive=True, inf_ok=True))
        s(self, "dt", check_finite("dt", self.dt, positive=True))
        s(self, "episode_seconds", check_finite("episode_seconds", self.episode_seconds, positive=True))
        if self.episode_seconds < self.dt * (1.0 - 1e-9):
            raise ValueError(f"episode_seconds ({self.episode_seconds}) must be at least dt ({self.dt})")
        if not isinstance(self.domain_randomization, (bool, np.bool_)):
            raise ValueError(f"domain_randomization must be a bool, got {self.domain_randomization!r}")
        s(self, "domain_randomization", bool(self.domain_randomization))
        s(self, "pump_speed_range", _range("pump_speed_range", self.pump_speed_range))
        s(self, "bulk_modulus_range", _range("bulk_modulus_range", self.bulk_modulus_range))
        if self.pump_speed is not None:
            s(self, "pump_speed", check_finite("pump_speed", self.pump_speed, positive=True))
        if self.bulk_modulus is not None:
            s(self, "bulk_modulus", check_finite("bulk_modulus", self.bulk_modulus, positive=True))
        if self.params is not None and not isinstance(self.params, PlantParams):
            raise ValueError(f"params must be a hydro_gym.PlantParams, got {type(self.params).__name__}")
        if self.plant_model is not None and self.plant_model not in ("equations", "listing"):
            raise ValueError(f"plant_model must be 'equations' or 'listing', got {self.plant_model!r}")
        s(self, "reference_range", _range("reference_range", self.reference_range, allow_zero_low=True))
        if self.load_prob is None:  # a scripted episode (no randomisation) has no hidden load pulse
            s(self, "load_prob", 0.5 if self.domain_randomization else 0.0)
        for name in ("moving_start_prob", "reference_change_prob", "moving_reference_prob", "load_prob"):
            v = check_finite(name, getattr(self, name))
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"{name} must lie in [0, 1], got {v!r}")
            s(self, name, v)
        s(self, "max_load_torque", check_finite("max_load_torque", self.max_load_torque, non_negative=True))
        for name in (
            "w_error",
            "w_overshoot",
            "w_action",
            "w_action_change",
            "w_precision",
            "w_action_rate",
            "w_peak_overshoot",
        ):
            s(self, name, check_finite(name, getattr(self, name), non_negative=True))
        s(self, "precision_scale", check_finite("precision_scale", self.precision_scale, positive=True))
        s(self, "conditions", Conditions.from_value(self.conditions))

    @property
    def base_params(self) -> PlantParams:
        """The base plant with the drive current limit and ``plant_model`` (if given) applied."""
        cached: PlantParams | None = self.__dict__.get("_base_params")
        if cached is None:
            base = PlantParams() if self.params is None else self.params
            model = base.model if self.plant_model is None else self.plant_model
            cached = dataclasses.replace(base, max_current_a=self.max_current, model=model)
            object.__setattr__(self, "_base_params", cached)  # a cache, not a field
        return cached

    @property
    def substeps(self) -> int:
        """RK4 sub-steps per control period (:func:`hydro_gym.dynamics.substeps_for`)."""
        return substeps_for(self.dt)

    @property
    def n_steps(self) -> int:
        """Control steps per episode, ``ceil(episode_seconds / dt)``."""
        return max(1, math.ceil(self.episode_seconds / self.dt - 1e-9))

    @property
    def reward_bound(self) -> float:
        """Largest possible per-step penalty; rewards lie in ``[-reward_bound, 0]``."""
        return reward_bound(
            self.w_error,
            self.w_overshoot,
            self.w_action,
            self.w_action_change,
            self.w_precision,
            self.w_action_rate,
            self.w_peak_overshoot,
        )

    @classmethod
    def from_kwargs(cls, kwargs: Mapping[str, Any]) -> TaskConfig:
        """Build from env keywords; an unknown keyword raises ``ValueError`` listing the known ones."""
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(kwargs) - known)
        if unknown:
            raise ValueError(f"unknown HydroSpeed keyword(s) {unknown}; known: {sorted(known)}")
        return cls(**kwargs)


#: The sensors of a drive in a machine (noise std 1 % of each signal's observation scale, white): the motor
#: speed from a 1024-line encoder differentiated over the 5 ms period (a 1.23 rad/s quantum) with 1.2 rad/s of
#: noise; swashplate speed 0.1 rad/s, angle 2.6 mrad (0.15 deg), pressure 50 kPa (0.5 bar), current 30 mA.
SENSORS = Conditions.encoder(
    1024,
    0.005,
    speed_noise=0.01 * SPEED_SCALE,
    swash_speed_noise=0.01 * SWASH_SPEED_SCALE,
    angle_noise=0.01 * ANGLE_SCALE,
    pressure_noise=0.01 * PRESSURE_SCALE,
    current_noise=0.01 * CURRENT_SCALE,
)
#: The real drive: :data:`SENSORS`, one control step of computation delay on the action (the voltage computed
#: from the sample at ``k`` is applied from ``k + 1``), and a prime mover that loses 1 % of its speed per N m of
#: load (an induction motor's slip: 5 % at the 5 N m pulse) and wanders by 2 rad/s per sqrt(s) within 5 rad/s.
REAL_DRIVE = dataclasses.replace(SENSORS, actuator_delay=1, pump_sag=0.01, pump_walk=2.0, pump_walk_bound=5.0)

#: The registered versions of the task: each id's keyword defaults on top of :class:`TaskConfig`'s.
#: v0 is TaskConfig's defaults and stays exactly so (Gymnasium's versioning convention); a change of
#: the default reward, observation or dynamics gets a new id here.
#:
#: * ``HydroSpeed-v1``: the reward pays precision and costs chatter (the observation and dynamics are
#:   v0's). A precision term ``|e| / (|e| + 0.1 rad/s)`` is steep near zero error (slope 10 per rad/s
#:   against v0's 1/120), overshoot costs 11x the plain error (``w_overshoot=10``), and an L1
#:   action-rate term ``0.05 |a - a'|`` makes dither cost (``agents/README.md``, "HydroSpeed-v1").
#: * ``HydroSpeedReal-v0``: the real drive, a task of its own beside v1 (not its successor, so Gymnasium does
#:   not call v1 out of date): v1's reward with :data:`REAL_DRIVE`'s conditions on, noisy and quantised sensors,
#:   one step of computation delay, a prime mover that sags under load and wanders. For training over a range
#:   of drives, ``conditions={**dataclasses.asdict(REAL_DRIVE), "randomize": True}`` draws each episode's levels.
VERSIONS: dict[str, dict[str, Any]] = {
    "HydroSpeed-v0": {},
    "HydroSpeed-v1": {"w_overshoot": 10.0, "w_precision": 1.0, "precision_scale": 0.1, "w_action_rate": 0.05},
    "HydroSpeedReal-v0": {
        "w_overshoot": 10.0,
        "w_precision": 1.0,
        "precision_scale": 0.1,
        "w_action_rate": 0.05,
        "conditions": dataclasses.asdict(REAL_DRIVE),
    },
}


def version_kwargs(env_id: str) -> dict[str, Any]:
    """The keyword defaults of a registered id (``"HydroSpeed-v1"``, ``"hydro_gym:HydroSpeed-v1"``, ...)."""
    name = env_id.split(":")[-1]
    try:
        return dict(VERSIONS[name])
    except KeyError:
        raise ValueError(f"unknown HydroSpeed id {env_id!r}; registered: {sorted(VERSIONS)}") from None

"""The benchmark's suites: fixed, seeded lists of episodes (plant, reference and load profiles, start).

Every range comes from :class:`hydro_gym.envs.TaskConfig` (the training randomisation box, the reference
range); nothing here restates the env's defaults, so a change of the env's box moves the held-out plants
with it. Each episode is one reset-options dict and one env seed; every profile is a value object (not a
lambda), so a suite's definition can be hashed (:meth:`Suite.digest`) and shipped numbers checked against it.

* ``nominal``: step from rest to :data:`NOMINAL_REFERENCE` on the nominal plant, no load, 2 s.
* ``load_pulses``: the paper's Fig 9 load (+5 N m over 2-3 s, -5 N m over 6-7 s) while holding
  :data:`NOMINAL_REFERENCE` on the nominal plant, 8 s; pulse metrics of the first pulse.
* ``reversal``: ``+NOMINAL_REFERENCE`` then ``-NOMINAL_REFERENCE`` from 1 s, 2 s; step metrics of the reversal.
* ``pump_250`` / ``bulk_5e9``: the nominal step with the pump at 250 rad/s (paper Fig 17) / the bulk modulus
  at 5 GPa (paper Fig 18).
* ``listing_nominal``: the nominal step on the paper's Appendix II model (``plant_model="listing"``).
* ``heldout``: plants uniform in the training box, a reference uniform in the env's range of random sign,
  from rest, drawn from :data:`HELDOUT_SEED` (training uses seeds < 100 000).
* ``load``: plants uniform in the box holding ``+-U(LOAD_REFERENCE_RANGE)`` with a :data:`LOAD_PULSE_TORQUE`
  pulse opposing the motion from a time uniform in :data:`LOAD_ONSET_RANGE`; recovery and limit cycles.
* ``tracking``: plants uniform in the box following a moving reference, half a staircase of three random
  levels (one a second), half a ramp from rest to a random level over 2 s; 4 s; the reference's future is
  offered (``preview``) to a controller that asks.
* ``out_of_box``: plants outside the training box (pump and bulk modulus each below or above it, up to
  :data:`OUT_OF_BOX_SPREAD` of the box's width beyond it), references as ``heldout``.

The real-drive suites (:mod:`hydro_gym.conditions`), scored on the true signals:

* ``noisy``: the ``heldout`` episodes through the sensors of :data:`hydro_gym.envs.config.SENSORS` (1 % noise
  on every measured signal, a 1024-line encoder's quantum on the speed); the controller is built for them.
* ``delayed``: the ``heldout`` episodes with one step of measurement delay and one of actuator delay that the
  controller is not told of (it is built for an ideal drive): two steps of loop delay, a digital controller's
  computation and a sensor's filter.
* ``drift``: the ``load`` episodes with the pump sagging 2 % per N m of load and wandering by
  :data:`DRIFT_WALK` rad/s per sqrt(s) within :data:`DRIFT_BOUND` rad/s.
* ``sine``: plants in the box from rest following a sine, offset +-U(30, 50) rad/s, amplitude U(10, 30) rad/s,
  frequency U(0.25, 0.5) Hz, 4 s; the reference's future is offered (``preview``) to a controller that asks.
* ``real_drive``: the ``load`` episodes with every condition of :data:`hydro_gym.envs.config.REAL_DRIVE` at
  once (``HydroSpeedReal-v0``'s: the noisy, quantised sensors, one step of computation delay, a pump that sags
  1 % per N m and wanders within 5 rad/s); the controller is built for them (told the sensors and the delay,
  as the drive's designer knows them), and scored on recovery and limit cycles as ``load``.

Every suite scores ``rms_error_settled`` (the true speed's RMS error after it first reaches the 2 % band);
``noisy`` and ``delayed`` add the limit-cycle flag over the last :data:`LIMIT_CYCLE_WINDOW_S`.

The ``quick`` variant of a suite is its first :data:`QUICK_EPISODES` episodes, the same seeds and options,
so a quick score is the standard one of those episodes.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from hydro_gym.conditions import Conditions
from hydro_gym.dynamics import State
from hydro_gym.envs import TaskConfig
from hydro_gym.envs.config import REAL_DRIVE, SENSORS

__all__ = [
    "NOMINAL_REFERENCE",
    "HELDOUT_SEED",
    "LOAD_SEED",
    "TRACKING_SEED",
    "OUT_OF_BOX_SEED",
    "QUICK_EPISODES",
    "SUITE_NAMES",
    "GRIDS",
    "Suite",
    "PulseLoad",
    "PulseTrain",
    "Reversal",
    "Staircase",
    "Ramp",
    "Sine",
    "FIG9_LOAD",
    "build_suites",
    "grid_suite",
    "heldout_plants",
    "load_plants",
    "in_training_box",
]

NOMINAL_REFERENCE = 60.0  # rad/s, mid-range of the training references (20-80 rad/s)
HELDOUT_SEED = 20_091_000  # seeds of the held-out plants; training never uses seeds this large
LOAD_SEED = 20_092_000  # seeds of the load plants (disjoint from the held-out ones)
TRACKING_SEED = 20_093_000  # seeds of the tracking plants
OUT_OF_BOX_SEED = 20_094_000  # seeds of the plants outside the box
LOAD_REFERENCE_RANGE = (30.0, 70.0)  # rad/s, |reference| of the load suite
LOAD_PULSE_TORQUE = 5.0  # N m, the paper's Fig 9 pulse height
LOAD_PULSE_SECONDS = 0.5  # s
LOAD_ONSET_RANGE = (1.5, 2.5)  # s: after the step has settled, and >= 1 s of run after the pulse
LOAD_EPISODE_SECONDS = 4.0  # s
TRACKING_EPISODE_SECONDS = 4.0  # s
OUT_OF_BOX_SPREAD = 0.5  # of the box's width: how far beyond the box the out_of_box plants reach
LIMIT_CYCLE_WINDOW_S = 0.5  # s, the end of the run over which the speed's peak-to-peak is measured
LIMIT_CYCLE_FRACTION = 0.05  # of |reference|: a peak-to-peak above it is a limit cycle
QUICK_EPISODES = 3  # episodes of each suite in the quick variant
SINE_SEED = 20_095_000  # seeds of the sine plants
SINE_EPISODE_SECONDS = 4.0  # s
DRIFT_SAG = 0.02  # 1/(N m): the pump loses 2 % of its speed per N m of load (10 % under the 5 N m pulse)
DRIFT_WALK = 5.0  # rad/s per sqrt(s): the pump speed's random walk
DRIFT_BOUND = 10.0  # rad/s: its bound
#: The delays of ``delayed`` [control steps], which the controller is not told of.
DELAYS = Conditions(measurement_delay=1, actuator_delay=1)
DEFAULT_SIZES = {
    "heldout": 100,
    "load": 50,
    "tracking": 50,
    "out_of_box": 50,
    "noisy": 100,
    "delayed": 100,
    "drift": 50,
    "sine": 50,
    "real_drive": 50,
}
SUITE_NAMES = (
    "nominal",
    "load_pulses",
    "reversal",
    "pump_250",
    "bulk_5e9",
    "listing_nominal",
    "heldout",
    "load",
    "tracking",
    "out_of_box",
    "noisy",
    "delayed",
    "drift",
    "sine",
    "real_drive",
)
GRIDS = {
    "full": ((120.0, 150.0, 183.3, 216.7, 250.0, 300.0), (0.6e9, 1.0e9, 1.45e9, 2.5e9, 5.0e9, 8.0e9)),
    "small": ((120.0, 183.3, 300.0), (0.6e9, 1.45e9, 8.0e9)),
}


# --------------------------------------------------------------------------- profiles (value objects)
@dataclass(frozen=True)
class PulseLoad:
    """A rectangular load-torque profile: ``torque`` [N m] over ``[t_on, t_on + width)`` [s], else 0."""

    torque: float
    t_on: float
    width: float

    def __call__(self, t: float) -> float:
        """The load torque at time ``t``."""
        return self.torque if self.t_on <= t < self.t_on + self.width else 0.0


@dataclass(frozen=True)
class PulseTrain:
    """Load-torque pulses ``((on [s], off [s], torque [N m]), ...)``; 0 outside them."""

    pulses: tuple[tuple[float, float, float], ...]

    def __call__(self, t: float) -> float:
        """The load torque at time ``t``."""
        for on, off, torque in self.pulses:
            if on <= t < off:
                return torque
        return 0.0


#: The paper's Fig 9 load: +5 N m from 2 to 3 s, -5 N m from 6 to 7 s.
FIG9_LOAD = PulseTrain(((2.0, 3.0, 5.0), (6.0, 7.0, -5.0)))


@dataclass(frozen=True)
class Reversal:
    """``level`` [rad/s] until ``at`` [s], then ``-level``."""

    level: float
    at: float

    def __call__(self, t: float) -> float:
        """The set value at time ``t``."""
        return self.level if t < self.at else -self.level


@dataclass(frozen=True)
class Staircase:
    """Set values ``levels`` [rad/s], each held for ``period`` [s] (the last one to the end)."""

    levels: tuple[float, ...]
    period: float

    def __call__(self, t: float) -> float:
        """The set value at time ``t``."""
        k = min(int(t // self.period), len(self.levels) - 1) if t > 0 else 0
        return self.levels[k]


@dataclass(frozen=True)
class Ramp:
    """A set value rising linearly from 0 to ``target`` [rad/s] over ``rise`` [s], then held."""

    target: float
    rise: float

    def __call__(self, t: float) -> float:
        """The set value at time ``t``."""
        return self.target * min(max(t, 0.0) / self.rise, 1.0)


@dataclass(frozen=True)
class Sine:
    """A set value ``offset + amplitude sin(2 pi frequency t + phase)`` [rad/s; Hz, rad]."""

    offset: float
    amplitude: float
    frequency: float
    phase: float = 0.0

    def __call__(self, t: float) -> float:
        """The set value at time ``t``."""
        return self.offset + self.amplitude * math.sin(2.0 * math.pi * self.frequency * t + self.phase)


# --------------------------------------------------------------------------- suites
@dataclass
class Suite:
    """One suite: env keywords, one reset-options dict and seed per episode, and metric windows.

    ``load_windows`` (one ``(on, off)`` per episode) replaces ``load_on``/``load_end`` where the pulse differs
    between episodes; ``pulse_metrics`` adds recovery and the limit-cycle flag after the pulse, ``cycle_metrics``
    the limit-cycle flag alone. ``told`` is the conditions the controller is built for (None: the env's), so a
    suite can hide a delay from it. ``preview`` offers each episode's reference profile to a controller that
    asks for it (``set_references``, :func:`hydro_gym.controllers.rollout`).
    """

    name: str
    description: str
    env_kwargs: dict[str, Any]
    episodes: list[dict[str, Any]]
    t_step: float = 0.0
    t_end: float | None = None
    load_on: float | None = None
    load_end: float | None = None
    seeds: list[int] = field(default_factory=list)
    load_windows: list[tuple[float, float]] | None = None
    pulse_metrics: bool = False
    cycle_metrics: bool = False
    told: Conditions | None = None
    preview: bool = False

    @property
    def config(self) -> TaskConfig:
        """The env configuration the suite runs on."""
        return TaskConfig.from_kwargs(self.env_kwargs)

    @property
    def controller_config(self) -> TaskConfig:
        """The env configuration a controller is built for: the suite's, with the conditions it is told of."""
        if self.told is None:
            return self.config
        return TaskConfig.from_kwargs({**self.env_kwargs, "conditions": self.told})

    def windows(self, i: int) -> dict[str, Any]:
        """Metric windows of episode ``i`` (keywords of :func:`hydro_gym.metrics.episode_metrics`)."""
        on, off = self.load_windows[i] if self.load_windows is not None else (self.load_on, self.load_end)
        return {"t_step": self.t_step, "t_end": self.t_end, "load_on": on, "load_end": off}

    def head(self, n: int) -> Suite:
        """The suite of its first ``n`` episodes (same seeds, options and windows)."""
        return replace(
            self,
            episodes=self.episodes[:n],
            seeds=self.seeds[:n],
            load_windows=None if self.load_windows is None else self.load_windows[:n],
        )

    def definition(self) -> dict[str, Any]:
        """Everything that decides the suite's numbers, as JSON-able data (profiles by their fields)."""

        def enc(v: Any) -> Any:
            if callable(v):
                return {"profile": type(v).__name__, **{k: enc(x) for k, x in vars(v).items()}}
            if isinstance(v, Conditions):
                return {"conditions": dataclasses.asdict(v)}
            if isinstance(v, (list, tuple)):
                return [enc(x) for x in v]
            if isinstance(v, dict):
                return {k: enc(x) for k, x in sorted(v.items())}
            return v

        return {
            "env_kwargs": enc(self.env_kwargs),
            "episodes": enc(self.episodes),
            "seeds": list(self.seeds),
            "windows": [self.windows(i) for i in range(len(self.episodes))],
            "pulse_metrics": self.pulse_metrics,
            # each only when on, so the digests of the suites without it (and the numbers shipped on them) stay valid
            **({"cycle_metrics": True} if self.cycle_metrics else {}),
            **({"told": dataclasses.asdict(self.told)} if self.told is not None else {}),
            **({"preview": True} if self.preview else {}),
        }

    def digest(self) -> str:
        """A short hash of :meth:`definition`: shipped numbers are compared only on the same episodes."""
        text = json.dumps(self.definition(), sort_keys=True, default=repr)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def _rest() -> list[float]:
    return [0.0] * State.SIZE


def _nominal_plant() -> dict[str, float]:
    p = TaskConfig().base_params
    return {"pump_speed": p.pump_speed_rad_s, "bulk_modulus": p.bulk_modulus_pa}


def in_training_box(pump_speed: float, bulk_modulus: float, cfg: TaskConfig | None = None) -> bool:
    """Whether a plant lies inside the env's randomisation box (``cfg``; default the env's defaults)."""
    c = TaskConfig() if cfg is None else cfg
    return (
        c.pump_speed_range[0] <= pump_speed <= c.pump_speed_range[1]
        and c.bulk_modulus_range[0] <= bulk_modulus <= c.bulk_modulus_range[1]
    )


def _draw_plant(rng: np.random.Generator, c: TaskConfig, ref_range: tuple[float, float]) -> dict[str, float]:
    """One plant uniform in ``c``'s box and a reference of random sign, in this order of draws."""
    pump = rng.uniform(*c.pump_speed_range)
    beta = rng.uniform(*c.bulk_modulus_range)
    ref = rng.uniform(*ref_range) * (1.0 if rng.uniform() < 0.5 else -1.0)
    return {"pump_speed": float(pump), "bulk_modulus": float(beta), "reference": float(ref)}


def heldout_plants(n: int, seed: int = HELDOUT_SEED, cfg: TaskConfig | None = None) -> list[dict[str, float]]:
    """``n`` held-out plants and references, uniform in the env's box and reference range, from ``seed``."""
    c = TaskConfig() if cfg is None else cfg
    rng = np.random.default_rng(seed)
    return [_draw_plant(rng, c, c.reference_range) for _ in range(n)]


def load_plants(n: int, seed: int = LOAD_SEED, cfg: TaskConfig | None = None) -> list[dict[str, float]]:
    """``n`` plants of the load suite: pump, bulk, reference and the pulse onset [s], from ``seed``."""
    c = TaskConfig() if cfg is None else cfg
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        plant = _draw_plant(rng, c, LOAD_REFERENCE_RANGE)
        out.append({**plant, "t_on": rng.uniform(*LOAD_ONSET_RANGE)})
    return out


def _outside(rng: np.random.Generator, lo: float, hi: float) -> float:
    """A value below or above ``[lo, hi]`` (equal odds), up to :data:`OUT_OF_BOX_SPREAD` of its width beyond."""
    reach = OUT_OF_BOX_SPREAD * (hi - lo)
    d = rng.uniform(0.05 * reach, reach)
    return float(lo - d if rng.uniform() < 0.5 else hi + d)


def _out_of_box_plants(n: int, seed: int, c: TaskConfig) -> list[dict[str, float]]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        pump = _outside(rng, *c.pump_speed_range)
        beta = _outside(rng, *c.bulk_modulus_range)
        ref = rng.uniform(*c.reference_range) * (1.0 if rng.uniform() < 0.5 else -1.0)
        out.append({"pump_speed": pump, "bulk_modulus": max(beta, 0.2e9), "reference": float(ref)})
    return out


def _tracking_references(n: int, seed: int, c: TaskConfig) -> list[tuple[dict[str, float], Any]]:
    rng = np.random.default_rng(seed)
    out: list[tuple[dict[str, float], Any]] = []
    for i in range(n):
        plant = _draw_plant(rng, c, c.reference_range)
        if i % 2 == 0:
            levels = tuple(float(rng.uniform(*c.reference_range) * rng.choice((-1.0, 1.0))) for _ in range(3))
            out.append((plant, Staircase((plant["reference"], *levels), 1.0)))
        else:
            out.append((plant, Ramp(plant["reference"], 2.0)))
    return out


def _sine_references(n: int, seed: int, c: TaskConfig) -> list[tuple[dict[str, float], Sine]]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        plant = _draw_plant(rng, c, c.reference_range)
        offset = math.copysign(rng.uniform(30.0, 50.0), plant["reference"])
        out.append((plant, Sine(float(offset), float(rng.uniform(10.0, 30.0)), float(rng.uniform(0.25, 0.5)))))
    return out


def _profile_episodes(refs: list[tuple[dict[str, float], Any]]) -> list[dict[str, Any]]:
    """Episodes from rest, without load, of each plant following its reference profile (tracking, sine)."""
    return [
        {
            "pump_speed": p["pump_speed"],
            "bulk_modulus": p["bulk_modulus"],
            "reference": ref,
            "load_torque": 0.0,
            "initial_state": _rest(),
        }
        for p, ref in refs
    ]


def _pulse_episodes(plants: list[dict[str, float]]) -> list[dict[str, Any]]:
    """The load suite's episodes of ``plants`` (:func:`load_plants`): hold the reference from rest, a pulse."""
    return [
        {
            "pump_speed": p["pump_speed"],
            "bulk_modulus": p["bulk_modulus"],
            "reference": p["reference"],
            "initial_state": _rest(),
            # positive torque opposes positive speed (Fig 9: +5 N m makes the speed dip)
            "load_torque": PulseLoad(math.copysign(LOAD_PULSE_TORQUE, p["reference"]), p["t_on"], LOAD_PULSE_SECONDS),
        }
        for p in plants
    ]


def _seeded(s: Suite, first: int) -> Suite:
    s.seeds = [first + i for i in range(len(s.episodes))]
    return s


def build_suites(
    sizes: dict[str, int] | None = None,
    heldout_seed: int = HELDOUT_SEED,
    load_seed: int = LOAD_SEED,
    tracking_seed: int = TRACKING_SEED,
    out_of_box_seed: int = OUT_OF_BOX_SEED,
    sine_seed: int = SINE_SEED,
) -> dict[str, Suite]:
    """Every suite (see the module docstring), in report order.

    Args:
        sizes: episodes of the random suites, ``{"heldout": 100, "load": 50, "tracking": 50, "out_of_box": 50}``
            by default; a size of 0 leaves the suite out.
        heldout_seed: the first seed of the held-out plants (design tools draw plants of their own seeds, so
            the benchmark's held-out plants stay unseen by every design choice).
        load_seed: the first seed of the load plants.
        tracking_seed: the first seed of the tracking plants (design tools give their own, as for ``heldout_seed``).
        out_of_box_seed: the first seed of the plants outside the box.
        sine_seed: the first seed of the sine plants.
    """
    n = {**DEFAULT_SIZES, **(sizes or {})}
    unknown = sorted(set(n) - set(DEFAULT_SIZES))
    if unknown or any(not isinstance(v, int) or v < 0 for v in n.values()):
        raise ValueError(f"sizes: keys must be among {sorted(DEFAULT_SIZES)} with counts >= 0, got {sizes!r}")
    cfg = TaskConfig()
    nom = _nominal_plant()
    step = {"reference": NOMINAL_REFERENCE, "load_torque": 0.0, "initial_state": _rest()}
    base = {"domain_randomization": False}
    sc = [
        Suite(
            "nominal",
            f"step 0 -> {NOMINAL_REFERENCE:g} rad/s, nominal plant, no load, 2 s",
            dict(base),
            [{**step, **nom}],
        ),
        Suite(
            "load_pulses",
            f"hold {NOMINAL_REFERENCE:g} rad/s from rest under the Fig 9 load (+5 N m 2-3 s, -5 N m 6-7 s), "
            "nominal plant, 8 s",
            {**base, "episode_seconds": 8.0},
            [{**step, **nom, "load_torque": FIG9_LOAD}],
            load_on=2.0,
            load_end=3.0,
        ),
        Suite(
            "reversal",
            f"+{NOMINAL_REFERENCE:g} rad/s, reversed to -{NOMINAL_REFERENCE:g} rad/s at 1 s; metrics of the "
            "reversal (1-2 s)",
            dict(base),
            [{**step, **nom, "reference": Reversal(NOMINAL_REFERENCE, 1.0)}],
            t_step=1.0,
        ),
        Suite(
            "pump_250",
            "nominal step with the pump at 250 rad/s (paper Fig 17)",
            dict(base),
            [{**step, **nom, "pump_speed": 250.0}],
        ),
        Suite(
            "bulk_5e9",
            "nominal step with the bulk modulus at 5 GPa (paper Fig 18)",
            dict(base),
            [{**step, **nom, "bulk_modulus": 5.0e9}],
        ),
        Suite(
            "listing_nominal",
            "nominal step on the paper's Appendix II model (plant_model='listing', docs/MODEL.md)",
            {**base, "plant_model": "listing"},
            [{**step, **nom}],
        ),
    ]
    sc = [_seeded(s, heldout_seed) for s in sc]
    if n["heldout"]:
        sc.append(
            _seeded(
                Suite(
                    "heldout",
                    f"{n['heldout']} plants uniform in pump {cfg.pump_speed_range} rad/s x bulk "
                    f"{cfg.bulk_modulus_range} Pa, reference +-U({cfg.reference_range[0]:g}, "
                    f"{cfg.reference_range[1]:g}) rad/s from rest, seed {heldout_seed}",
                    dict(base),
                    [
                        {**p, "load_torque": 0.0, "initial_state": _rest()}
                        for p in heldout_plants(n["heldout"], seed=heldout_seed, cfg=cfg)
                    ],
                ),
                heldout_seed,
            )
        )
    if n["load"]:
        plants = load_plants(n["load"], seed=load_seed, cfg=cfg)
        sc.append(
            _seeded(
                Suite(
                    "load",
                    f"{n['load']} plants uniform in the training box, hold +-U({LOAD_REFERENCE_RANGE[0]:g}, "
                    f"{LOAD_REFERENCE_RANGE[1]:g}) rad/s from rest, a {LOAD_PULSE_TORQUE:g} N m pulse opposing the "
                    f"motion from U({LOAD_ONSET_RANGE[0]:g}, {LOAD_ONSET_RANGE[1]:g}) s "
                    f"for {LOAD_PULSE_SECONDS:g} s, {LOAD_EPISODE_SECONDS:g} s, seed {load_seed}",
                    {**base, "episode_seconds": LOAD_EPISODE_SECONDS},
                    _pulse_episodes(plants),
                    load_windows=[(p["t_on"], LOAD_EPISODE_SECONDS) for p in plants],
                    pulse_metrics=True,
                ),
                load_seed,
            )
        )
    if n["tracking"]:
        refs = _tracking_references(n["tracking"], tracking_seed, cfg)
        sc.append(
            _seeded(
                Suite(
                    "tracking",
                    f"{n['tracking']} plants uniform in the training box following a moving set value: "
                    "a staircase of four random levels, one a second (even episodes), or a ramp from rest to a "
                    f"random level over 2 s (odd episodes), {TRACKING_EPISODE_SECONDS:g} s, seed {tracking_seed}",
                    {**base, "episode_seconds": TRACKING_EPISODE_SECONDS},
                    _profile_episodes(refs),
                    preview=True,
                ),
                tracking_seed,
            )
        )
    if n["out_of_box"]:
        sc.append(
            _seeded(
                Suite(
                    "out_of_box",
                    f"{n['out_of_box']} plants with pump speed and bulk modulus each outside the training box (up "
                    f"to {OUT_OF_BOX_SPREAD:g} of its width beyond it), references as heldout, seed {out_of_box_seed}",
                    dict(base),
                    [
                        {**p, "load_torque": 0.0, "initial_state": _rest()}
                        for p in _out_of_box_plants(n["out_of_box"], out_of_box_seed, cfg)
                    ],
                ),
                out_of_box_seed,
            )
        )
    sc += _real_drive_suites(n, cfg, heldout_seed, load_seed, sine_seed)
    return {s.name: s for s in sc}


def _real_drive_suites(
    n: dict[str, int], cfg: TaskConfig, heldout_seed: int, load_seed: int, sine_seed: int
) -> list[Suite]:
    """``noisy``, ``delayed``, ``drift``, ``sine`` and ``real_drive`` (see the module docstring)."""
    out = []
    base = {"domain_randomization": False}
    step_eps = [
        {**p, "load_torque": 0.0, "initial_state": _rest()}
        for p in heldout_plants(max(n["noisy"], n["delayed"]), seed=heldout_seed, cfg=cfg)
    ]
    if n["noisy"]:
        desc = "heldout's plants through the sensors of hydro_gym.envs.config.SENSORS (1 % noise, 1024-line encoder)"
        s = Suite("noisy", desc, {**base, "conditions": SENSORS}, step_eps[: n["noisy"]], cycle_metrics=True)
        out.append(_seeded(s, heldout_seed))
    if n["delayed"]:
        desc = (
            f"heldout's plants with {DELAYS.measurement_delay} step of measurement and {DELAYS.actuator_delay} of "
            "actuator delay, which the controller is not told of"
        )
        s = Suite(
            "delayed",
            desc,
            {**base, "conditions": DELAYS},
            step_eps[: n["delayed"]],
            cycle_metrics=True,
            told=Conditions(),
        )
        out.append(_seeded(s, heldout_seed))
    if n["drift"]:
        plants = load_plants(n["drift"], seed=load_seed, cfg=cfg)
        drift = Conditions(pump_sag=DRIFT_SAG, pump_walk=DRIFT_WALK, pump_walk_bound=DRIFT_BOUND)
        s = Suite(
            "drift",
            f"load's episodes with the pump sagging {100 * DRIFT_SAG:g} % per N m of load and wandering by "
            f"{DRIFT_WALK:g} rad/s per sqrt(s) within {DRIFT_BOUND:g} rad/s",
            {**base, "episode_seconds": LOAD_EPISODE_SECONDS, "conditions": drift},
            _pulse_episodes(plants),
            load_windows=[(p["t_on"], LOAD_EPISODE_SECONDS) for p in plants],
            pulse_metrics=True,
        )
        out.append(_seeded(s, load_seed))
    if n["sine"]:
        refs = _sine_references(n["sine"], sine_seed, cfg)
        s = Suite(
            "sine",
            f"{n['sine']} plants in the training box from rest following offset +-U(30, 50) + U(10, 30) "
            f"sin(2 pi U(0.25, 0.5) t) rad/s, {SINE_EPISODE_SECONDS:g} s, seed {sine_seed}",
            {**base, "episode_seconds": SINE_EPISODE_SECONDS},
            _profile_episodes(refs),
            preview=True,
        )
        out.append(_seeded(s, sine_seed))
    if n["real_drive"]:
        plants = load_plants(n["real_drive"], seed=load_seed, cfg=cfg)
        s = Suite(
            "real_drive",
            "load's episodes with every condition of hydro_gym.envs.config.REAL_DRIVE at once (the noisy, quantised "
            "sensors, one step of computation delay, the pump sagging 1 % per N m and wandering within 5 rad/s), "
            "which the controller is told of",
            {**base, "episode_seconds": LOAD_EPISODE_SECONDS, "conditions": REAL_DRIVE},
            _pulse_episodes(plants),
            load_windows=[(p["t_on"], LOAD_EPISODE_SECONDS) for p in plants],
            pulse_metrics=True,
        )
        out.append(_seeded(s, load_seed))
    return out


def grid_suite(grid: str = "full") -> Suite:
    """The nominal step over the robustness grid of pump speed x bulk modulus (row-major, pump outer)."""
    if grid not in GRIDS:
        raise ValueError(f"grid must be one of {sorted(GRIDS)}, got {grid!r}")
    pumps, betas = GRIDS[grid]
    return _seeded(
        Suite(
            "grid",
            "nominal step over the grid",
            {"domain_randomization": False},
            [
                {
                    "reference": NOMINAL_REFERENCE,
                    "load_torque": 0.0,
                    "initial_state": _rest(),
                    "pump_speed": p,
                    "bulk_modulus": b,
                }
                for p in pumps
                for b in betas
            ],
        ),
        HELDOUT_SEED,
    )

"""The report's scenarios: fixed plants, references and loads, all inside (or named against) the env's box.

Every range comes from :class:`hydro_gym.envs.TaskConfig` (the training randomisation box, the
reference range); nothing here restates the env's defaults, so a change of the env's box moves
the held-out plants with it (``tests/test_report_scenarios.py`` asserts that).

* ``nominal``: step from rest to ``NOMINAL_REFERENCE`` on the nominal plant, no load, 2 s.
* ``load_pulses``: the paper's Fig 9 load (+5 N m over 2-3 s, -5 N m over 6-7 s) while holding
  ``NOMINAL_REFERENCE`` on the nominal plant, 8 s; ITAE etc. over the whole run, ``max_dip`` and
  ``recovery_time_s`` for the first pulse.
* ``reversal``: ``+NOMINAL_REFERENCE`` then ``-NOMINAL_REFERENCE`` from 1 s, 2 s; step metrics of
  the reversal (window 1-2 s, step size 2 x reference).
* ``pump_250`` / ``bulk_5e9``: the nominal step with the pump at 250 rad/s (paper Fig 17) / the
  bulk modulus at 5 GPa (paper Fig 18).
* ``heldout_random``: ``n_plants`` plants with pump speed and bulk modulus uniform in the training
  box and a reference uniform in the env's reference range, of random sign, from rest, drawn
  from ``HELDOUT_SEED`` (training uses seeds < 100 000; these env seeds start at ``HELDOUT_SEED``).
* ``load_random``: ``n_load_plants`` (>= 50 by default) plants uniform in the training box, each
  holding ``+-U(LOAD_REFERENCE_RANGE)`` from rest, with a ``LOAD_PULSE_TORQUE`` pulse opposing the
  motion from a time uniform in ``LOAD_ONSET_RANGE`` for ``LOAD_PULSE_SECONDS``; drawn from
  ``LOAD_SEED``. Metrics of the pulse: ``max_dip``, ``recovery_time_s`` (2 % band), ``recovered``
  and the ``limit_cycle`` flag (peak-to-peak speed over the last ``LIMIT_CYCLE_WINDOW_S`` above
  ``LIMIT_CYCLE_FRACTION`` of the reference).

The open loop is the paper's 10 V step (Fig 7/8): a constant voltage cannot hold an intermediate
speed (the swashplate is statically unstable between its stops), so it is scored against its own
operating-point speed, in ``nominal`` and ``load_pulses`` only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from baselines.paper import fig9_load
from hydro_gym.dynamics import State
from hydro_gym.envs import TaskConfig

__all__ = [
    "ENV_ID",
    "NOMINAL_REFERENCE",
    "HELDOUT_SEED",
    "LOAD_SEED",
    "GRIDS",
    "Scenario",
    "PulseLoad",
    "build_scenarios",
    "grid_scenario",
    "heldout_plants",
    "load_plants",
    "in_training_box",
    "reversal_reference",
]

ENV_ID = "HydroSpeed-v0"
NOMINAL_REFERENCE = 60.0  # rad/s, mid-range of the training references (20-80 rad/s)
HELDOUT_SEED = 20_091_000  # seeds of the held-out plants; training never uses seeds this large
LOAD_SEED = 20_092_000  # seeds of the load_random plants (disjoint from the held-out ones)
LOAD_REFERENCE_RANGE = (30.0, 70.0)  # rad/s, |reference| of load_random
LOAD_PULSE_TORQUE = 5.0  # N m, the paper's Fig 9 pulse height
LOAD_PULSE_SECONDS = 0.5  # s
LOAD_ONSET_RANGE = (1.5, 2.5)  # s: after the step has settled, and >= 1 s of run after the pulse
LOAD_EPISODE_SECONDS = 4.0  # s
LIMIT_CYCLE_WINDOW_S = 0.5  # s, the end of the run over which the speed's peak-to-peak is measured
LIMIT_CYCLE_FRACTION = 0.05  # of |reference|: a peak-to-peak above it is a limit cycle
DEFAULT_LOAD_PLANTS = 50
GRIDS = {
    "full": ((120.0, 150.0, 183.3, 216.7, 250.0, 300.0), (0.6e9, 1.0e9, 1.45e9, 2.5e9, 5.0e9, 8.0e9)),
    "small": ((120.0, 183.3, 300.0), (0.6e9, 1.45e9, 8.0e9)),
}


@dataclass
class Scenario:
    """One scenario: env keywords, one reset-options dict and seed per episode, and metric windows.

    ``load_windows`` (one ``(on, off)`` per episode) replaces ``load_on``/``load_end`` where the
    pulse differs between episodes.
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
    #: pulse metrics as in ``load_random`` (recovery, limit cycle after the pulse)
    pulse_metrics: bool = False

    @property
    def config(self) -> TaskConfig:
        """The env configuration the scenario runs on."""
        return TaskConfig.from_kwargs(self.env_kwargs)

    def windows(self, i: int) -> dict[str, Any]:
        """Metric windows of episode ``i`` (keywords of :func:`hydro_gym.metrics.episode_metrics`)."""
        on, off = self.load_windows[i] if self.load_windows is not None else (self.load_on, self.load_end)
        return {"t_step": self.t_step, "t_end": self.t_end, "load_on": on, "load_end": off}


@dataclass(frozen=True)
class PulseLoad:
    """A rectangular load-torque profile: ``torque`` [N m] over ``[t_on, t_on + width)`` [s], else 0.

    A value object (not a lambda) so that a scenario's definition can be hashed for the cache.
    """

    torque: float
    t_on: float
    width: float

    def __call__(self, t: float) -> float:
        """The load torque at time ``t``."""
        return self.torque if self.t_on <= t < self.t_on + self.width else 0.0


def reversal_reference(t: float) -> float:
    """+NOMINAL_REFERENCE until 1 s, then -NOMINAL_REFERENCE [rad/s]."""
    return NOMINAL_REFERENCE if t < 1.0 else -NOMINAL_REFERENCE


def _rest() -> list[float]:
    return [0.0] * State.SIZE


def _nominal_plant() -> dict[str, float]:
    p = TaskConfig().base_params
    return {"pump_speed": p.pump_speed_rad_s, "bulk_modulus": p.bulk_modulus_pa}


def in_training_box(pump_speed: float, bulk_modulus: float, cfg: TaskConfig | None = None) -> bool:
    """Whether a plant lies inside the env's randomisation box."""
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
    """``n`` plants of ``load_random``: pump, bulk, reference and the pulse onset [s], from ``seed``."""
    c = TaskConfig() if cfg is None else cfg
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        plant = _draw_plant(rng, c, LOAD_REFERENCE_RANGE)
        out.append({**plant, "t_on": rng.uniform(*LOAD_ONSET_RANGE)})
    return out


def _seeded(s: Scenario, first: int = HELDOUT_SEED) -> Scenario:
    s.seeds = [first + i for i in range(len(s.episodes))]
    return s


def build_scenarios(
    n_plants: int = 100,
    n_load_plants: int = DEFAULT_LOAD_PLANTS,
    heldout_seed: int = HELDOUT_SEED,
    load_seed: int = LOAD_SEED,
) -> dict[str, Scenario]:
    """The scenarios of the report (see the module docstring), in report order.

    ``heldout_seed`` and ``load_seed`` draw other random plants (``report/design_eval.py`` designs on
    plants of its own seeds, so the report's held-out plants stay unseen by every design choice).
    """
    cfg = TaskConfig()
    nom = _nominal_plant()
    step = {"reference": NOMINAL_REFERENCE, "load_torque": 0.0, "initial_state": _rest()}
    base = {"domain_randomization": False}
    sc = [
        Scenario(
            "nominal",
            f"step 0 -> {NOMINAL_REFERENCE:g} rad/s, nominal plant, no load, 2 s",
            dict(base),
            [{**step, **nom}],
        ),
        Scenario(
            "load_pulses",
            f"hold {NOMINAL_REFERENCE:g} rad/s from rest under the Fig 9 load (+5 N m 2-3 s, "
            "-5 N m 6-7 s), nominal plant, 8 s",
            {**base, "episode_seconds": 8.0},
            [{**step, **nom, "load_torque": fig9_load}],
            load_on=2.0,
            load_end=3.0,
        ),
        Scenario(
            "reversal",
            f"+{NOMINAL_REFERENCE:g} rad/s, reversed to -{NOMINAL_REFERENCE:g} rad/s at 1 s; "
            "metrics of the reversal (1-2 s)",
            dict(base),
            [{**step, **nom, "reference": reversal_reference}],
            t_step=1.0,
        ),
        Scenario(
            "pump_250",
            "nominal step with the pump at 250 rad/s (paper Fig 17)",
            dict(base),
            [{**step, **nom, "pump_speed": 250.0}],
        ),
        Scenario(
            "bulk_5e9",
            "nominal step with the bulk modulus at 5 GPa (paper Fig 18)",
            dict(base),
            [{**step, **nom, "bulk_modulus": 5.0e9}],
        ),
        Scenario(
            "listing_nominal",
            "nominal step on the paper's Appendix II model (plant_model='listing', docs/MODEL.md): "
            "how much easier or harder each controller finds the paper's own plant",
            {**base, "plant_model": "listing"},
            [{**step, **nom}],
        ),
        Scenario(
            "heldout_random",
            f"{n_plants} plants uniform in pump {cfg.pump_speed_range} rad/s x bulk "
            f"{cfg.bulk_modulus_range} Pa, reference +-U({cfg.reference_range[0]:g}, {cfg.reference_range[1]:g}) rad/s "
            f"from rest, seed {heldout_seed}",
            dict(base),
            [
                {**p, "load_torque": 0.0, "initial_state": _rest()}
                for p in heldout_plants(n_plants, seed=heldout_seed, cfg=cfg)
            ],
        ),
    ]
    sc = [_seeded(s, heldout_seed) for s in sc]
    if n_load_plants > 0:
        plants = load_plants(n_load_plants, seed=load_seed, cfg=cfg)
        sc.append(
            _seeded(
                Scenario(
                    "load_random",
                    f"{n_load_plants} plants uniform in the training box, hold +-U({LOAD_REFERENCE_RANGE[0]:g}, "
                    f"{LOAD_REFERENCE_RANGE[1]:g}) rad/s from rest, a {LOAD_PULSE_TORQUE:g} N m pulse opposing the "
                    f"motion from U({LOAD_ONSET_RANGE[0]:g}, {LOAD_ONSET_RANGE[1]:g}) s "
                    f"for {LOAD_PULSE_SECONDS:g} s, {LOAD_EPISODE_SECONDS:g} s, seed {load_seed}",
                    {**base, "episode_seconds": LOAD_EPISODE_SECONDS},
                    [
                        {
                            "pump_speed": p["pump_speed"],
                            "bulk_modulus": p["bulk_modulus"],
                            "reference": p["reference"],
                            "initial_state": _rest(),
                            # positive torque opposes positive speed (Fig 9: +5 N m makes the speed dip)
                            "load_torque": PulseLoad(
                                math.copysign(LOAD_PULSE_TORQUE, p["reference"]), p["t_on"], LOAD_PULSE_SECONDS
                            ),
                        }
                        for p in plants
                    ],
                    load_windows=[(p["t_on"], LOAD_EPISODE_SECONDS) for p in plants],
                    pulse_metrics=True,
                ),
                load_seed,
            )
        )
    return {s.name: s for s in sc}


def grid_scenario(grid: str = "full") -> Scenario:
    """The nominal step over the robustness grid of pump speed x bulk modulus (row-major, pump outer)."""
    pumps, betas = GRIDS[grid]
    return _seeded(
        Scenario(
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
        )
    )

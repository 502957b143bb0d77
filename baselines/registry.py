"""The named baseline controllers: ``{name: Baseline}``, each built for a task by ``make(cfg, seed)``.

One registry for everything that builds a baseline by name: the report's rows (``report/registry.py`` makes its
entries from :data:`BASELINES`) and the residual agents' bases (``agents/residual.py``). A factory takes the task
the controller acts on (``cfg``, a :class:`hydro_gym.envs.TaskConfig`: its control period, voltage limit, plant
box) and a seed, so a controller is never built for a default task it does not run on.

A cascade PID whose gains come from a file of ``baselines/`` names that file (:attr:`Baseline.gains_file`): a
residual agent records the gains it trained with, and :func:`cascade` rebuilds its base from them whatever the
file says later. A factory that is a module's own function (the MPCs') is registered as it is, so the report's
cache key of its rows (the factory's module and what it imports) stays that module's. The roles are data:
``ceiling`` (the privileged controller every ceiling ratio divides by) and ``reference`` (the baseline a new
controller is first compared with).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from baselines import mpc
from hydro_gym.envs.config import TaskConfig

__all__ = ["Baseline", "BASELINES", "ROLES", "names", "get", "make", "cascade", "GAINS_DIR"]

Factory = Callable[[TaskConfig, int], Any]
#: The roles a baseline may have (None: none).
ROLES = ("ceiling", "reference")
#: Where the gains files of the tuned cascades live.
GAINS_DIR = Path(__file__).resolve().parent


@dataclass(frozen=True)
class Baseline:
    """One named baseline controller.

    Attributes:
        name: its name (the report's row, a residual agent's ``--residual`` base).
        family: "pid" (PID and LQI laws) | "mpc".
        make: ``make(cfg, seed)``: the controller built for the task ``cfg``.
        description: one line for the report.
        gains_file: a cascade PID's gains file in ``baselines/`` (None: the default gains, or not a cascade PID).
        role: None, "ceiling" or "reference" (:data:`ROLES`).
        residual_base: a residual agent may learn a correction on top of it (``train.py --residual``).
    """

    name: str
    family: str
    make: Factory
    description: str
    gains_file: str | None = None
    role: str | None = None
    residual_base: bool = False

    def __post_init__(self) -> None:
        """Check the family and the role."""
        if self.family not in ("pid", "mpc"):
            raise ValueError(f"baseline {self.name}: family must be 'pid' or 'mpc', got {self.family!r}")
        if self.role is not None and self.role not in ROLES:
            raise ValueError(f"baseline {self.name}: role must be one of {ROLES} or None, got {self.role!r}")

    @property
    def is_cascade(self) -> bool:
        """Whether it is a :class:`baselines.pid.CascadePID` (gains that a residual agent records)."""
        return self.name in _CASCADES

    def gains(self) -> dict[str, float] | None:
        """A cascade's current gains (from its file, else the default gains); None for another controller."""
        if not self.is_cascade:
            return None
        from baselines import pid

        if self.gains_file is None:
            return pid.CascadeGains().to_dict()
        return pid.CascadeGains.from_dict(self._gains_record()["gains"]).to_dict()

    def friction_compensation(self) -> float:
        """The friction-compensation fraction a cascade was tuned with (0 without, and for other controllers)."""
        if not self.is_cascade or self.gains_file is None:
            return 0.0
        from baselines import pid

        return pid.tuned_options(self._gains_record())["friction_compensation"]

    def speed_deadband(self) -> float:
        """The speed dead band [rad/s] a cascade was tuned with (0 without, and for other controllers)."""
        if not self.is_cascade or self.gains_file is None:
            return 0.0
        from baselines import pid

        return pid.tuned_options(self._gains_record())["speed_deadband"]

    def _gains_record(self) -> dict[str, Any]:
        assert self.gains_file is not None
        path = GAINS_DIR / self.gains_file
        try:
            return dict(json.loads(path.read_text()))
        except (OSError, ValueError) as exc:
            raise ValueError(f"baseline {self.name}: cannot read its gains file {path}: {exc}") from None


def cascade(
    cfg: TaskConfig,
    gains: Mapping[str, float] | None = None,
    friction_compensation: float = 0.0,
    speed_deadband: float = 0.0,
) -> Any:
    """A :class:`baselines.pid.CascadePID` with ``gains`` (None: the default gains) for ``cfg``: its period, voltage
    limit and state estimator (:meth:`baselines.pid.CascadePID.for_env`: the identity on an ideal drive); how every
    cascade of the registry is built, and a residual base from its recorded gains and options."""
    from baselines import pid

    g = pid.CascadeGains.from_dict(dict(gains)) if gains is not None else pid.CascadeGains()
    return pid.CascadePID.for_env(
        cfg, g, friction_compensation=float(friction_compensation), speed_deadband=float(speed_deadband)
    )


def _cascade_from(name: str) -> Factory:
    def factory(cfg: TaskConfig, seed: int = 0) -> Any:
        b = BASELINES[name]
        return cascade(cfg, b.gains(), b.friction_compensation(), b.speed_deadband())

    factory.__name__ = name
    return factory


def _paper_pid(cfg: TaskConfig, seed: int = 0) -> Any:
    from baselines import paper

    return paper.paper_pid(cfg, seed)


def _lqi_adaptive(cfg: TaskConfig, seed: int = 0) -> Any:
    from baselines import lqi  # imported when built: it designs gain tables

    return lqi.lqi_adaptive(cfg, seed)


#: The cascade PIDs and their gains files (None: :class:`baselines.pid.CascadeGains`' defaults).
_CASCADES: dict[str, tuple[str | None, str]] = {
    "tuned_pid": ("tuned_gains.json", "cascade PID tuned on the nominal plant"),
    "tuned_pid_robust": (
        "tuned_gains_robust.json",
        "cascade PID tuned over the nominal plant and a 4x4 grid of the box, with 5 N m load pulses and a 1.25 rad/s "
        "dead band on the speed error",
    ),
    "tuned_pid_fc": (
        "tuned_gains_fc.json",
        "the box-tuned cascade with a breakaway feedforward on the sticking swashplate (friction compensation)",
    ),
    "default_pid": (None, "cascade PID with the default gains of baselines.pid.CascadeGains"),
}

BASELINES: dict[str, Baseline] = {
    "paper_pid": Baseline(
        "paper_pid", "pid", _paper_pid, "the paper's cascade PID (Kp=0.1, KI=1 around the angle P loop)"
    ),
    **{
        name: Baseline(
            name,
            "pid",
            _cascade_from(name),
            text,
            gains_file=file,
            role="reference" if name == "tuned_pid_robust" else None,
            residual_base=True,
        )
        for name, (file, text) in _CASCADES.items()
    },  # fmt: skip
    "lqi_adaptive": Baseline(
        "lqi_adaptive",
        "pid",
        _lqi_adaptive,
        "the LQI with its gains and operating point scheduled on the plant identified online (pump, bulk, load)",
        residual_base=True,
    ),
    "mpc_adaptive": Baseline("mpc_adaptive", "mpc", mpc.mpc_adaptive, "sampled MPC identifying the plant online"),
    "mpc_oracle": Baseline(
        "mpc_oracle", "mpc", mpc.mpc_oracle, "sampled MPC told the true plant (the ceiling)", role="ceiling"
    ),
    "mpc_nominal": Baseline("mpc_nominal", "mpc", mpc.mpc_nominal, "sampled MPC on the nominal model"),
}


def names() -> list[str]:
    """Every baseline's name, sorted."""
    return sorted(BASELINES)


def get(name: str) -> Baseline:
    """The baseline ``name``; a ``ValueError`` naming the known ones otherwise."""
    try:
        return BASELINES[name]
    except KeyError:
        raise ValueError(f"unknown baseline {name!r}; choose one of {', '.join(names())}") from None


def make(name: str, cfg: TaskConfig, seed: int = 0) -> Any:
    """The baseline ``name`` built for the task ``cfg``."""
    return get(name).make(cfg, seed)

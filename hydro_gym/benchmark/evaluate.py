"""Score a controller as the benchmark does: :func:`evaluate` -> :class:`Scorecard`.

A controller is anything with the project's protocol (``predict(obs, state=None, episode_start=None,
deterministic=True) -> (action, state)``, optional ``reset(mask=None)``), an SB3 model (the same ``predict``),
or a factory ``make(cfg)`` / ``make(cfg, seed)`` that builds one for a task (a
:class:`hydro_gym.envs.TaskConfig`; a suite on another plant model gets its own build). Each suite is
scored on the true signals (``info``), and the ceiling ratio divides the controller's ITAE by the ceiling's
(the model-predictive oracle, told the true plant) on the same episodes, taken from the leaderboard shipped
with the package (:func:`leaderboard`), not recomputed.
"""

from __future__ import annotations

import functools
import inspect
import json
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from importlib import resources
from typing import Any

from hydro_gym.benchmark.scoring import aggregate, score_suite
from hydro_gym.benchmark.suites import QUICK_EPISODES, SUITE_NAMES, Suite, build_suites
from hydro_gym.envs import TaskConfig

__all__ = ["VARIANTS", "SuiteScore", "Scorecard", "suite_set", "leaderboard", "evaluate"]

#: ``standard``: every suite in full; ``quick``: the first :data:`QUICK_EPISODES` episodes of every suite.
VARIANTS = ("standard", "quick")
#: The headline metrics of a scorecard, in its table's column order.
HEADLINE = ("itae", "overshoot_pct", "settling_time_s", "rms_action_change", "recovered", "limit_cycle")


def suite_set(name: str = "standard") -> dict[str, Suite]:
    """The suites of the variant ``name`` (``standard`` or ``quick``), by name, in the benchmark's order."""
    if name not in VARIANTS:
        raise ValueError(f"variant must be one of {VARIANTS}, got {name!r}")
    full = build_suites()
    return full if name == "standard" else {n: s.head(QUICK_EPISODES) for n, s in full.items()}


def leaderboard() -> dict[str, Any]:
    """The shipped leaderboard, ``hydro_gym/benchmark/leaderboard.json`` (written by ``python -m report``).

    ``{"ceiling": name, "controllers": {name: {"family", "entry_point"}}, "suites": {variant: {suite: digest}},
    "rows": [...]}``, each row ``{"controller", "family", "variant", "suite", "metrics", "n", "n_seeds"}``.
    """
    return _read_leaderboard()


@functools.lru_cache(maxsize=1)
def _read_leaderboard() -> dict[str, Any]:
    """The file, read once per process (a scorecard looks it up for every suite and row)."""
    text = resources.files("hydro_gym.benchmark").joinpath("leaderboard.json").read_text()
    data: dict[str, Any] = json.loads(text)
    return data


@dataclass(frozen=True)
class SuiteScore:
    """One suite's aggregate: mean ``metrics``, their ``std`` over episodes, counts, and the ceiling ratio.

    ``ceiling_ratio`` is None when the shipped leaderboard has no ceiling row for these very episodes.
    """

    metrics: dict[str, float]
    std: dict[str, float]
    n: int
    n_seeds: int
    ceiling_ratio: float | None


@dataclass
class Scorecard:
    """A controller's scores, one :class:`SuiteScore` per suite, and the shipped rows to place it among."""

    controller: str
    variant: str
    suites: dict[str, SuiteScore] = field(default_factory=dict)

    def leaderboard(self, suite: str = "heldout") -> list[dict[str, Any]]:
        """The shipped rows of this variant on ``suite`` with this controller's row, best ITAE first."""
        rows = [
            {"controller": r["controller"], "family": r["family"], **{k: r["metrics"].get(k) for k in HEADLINE}}
            for r in _shipped_rows(self.variant, suite)
            if r["controller"] != self.controller
        ]
        if suite in self.suites:
            own = self.suites[suite]
            rows.append({"controller": self.controller, "family": "yours", **{k: own.metrics.get(k) for k in HEADLINE}})
        ceiling = _ceiling_itae(self.variant, suite)
        for r in rows:
            itae = r.get("itae")
            r["ceiling_ratio"] = itae / ceiling if ceiling and itae is not None and math.isfinite(itae) else None
        return sorted(rows, key=lambda r: math.inf if r.get("itae") is None else r["itae"])

    def to_dict(self) -> dict[str, Any]:
        """The scorecard as JSON-able data.

        ``{"controller", "variant", "suites": {name: {"metrics", "std", "n", "n_seeds", "ceiling_ratio"}},
        "leaderboard": [the rows on heldout, best first]}``.
        """
        return {
            "controller": self.controller,
            "variant": self.variant,
            "suites": {
                n: {
                    "metrics": s.metrics,
                    "std": s.std,
                    "n": s.n,
                    "n_seeds": s.n_seeds,
                    "ceiling_ratio": s.ceiling_ratio,
                }
                for n, s in self.suites.items()
            },
            "leaderboard": self.leaderboard("heldout") if "heldout" in self.suites else [],
        }

    def table(self) -> str:
        """A plain-text scorecard: one line per suite, then the user's row among the shipped ones on heldout."""
        lines = [f"{self.controller} ({self.variant})", ""]
        head = f"{'suite':<16}{'n':>5}{'ITAE':>11}{'overshoot %':>13}{'rms da':>10}{'x ceiling':>11}"
        lines += [head, "-" * len(head)]
        for name, s in self.suites.items():
            m = s.metrics
            lines.append(
                f"{name:<16}{s.n:>5}{_f(m.get('itae')):>11}{_f(m.get('overshoot_pct')):>13}"
                f"{_f(m.get('rms_action_change')):>10}{_f(s.ceiling_ratio):>11}"
            )
        board = self.leaderboard("heldout") if "heldout" in self.suites else []
        if board:
            lines += ["", "heldout, best first:", f"{'controller':<22}{'family':<8}{'ITAE':>11}{'x ceiling':>11}"]
            for r in board:
                mark = " <-" if r["controller"] == self.controller else ""
                lines.append(
                    f"{r['controller']:<22}{r['family']:<8}{_f(r['itae']):>11}{_f(r['ceiling_ratio']):>11}{mark}"
                )
        return "\n".join(lines)


def _f(v: float | None) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return f"{v:.3g}"


def _shipped_rows(variant: str, suite: str) -> list[dict[str, Any]]:
    try:
        board = leaderboard()
    except (FileNotFoundError, OSError, ValueError):
        return []
    digest = board.get("suites", {}).get(variant, {}).get(suite)
    if digest is None or digest != _digest(variant, suite):
        return []  # numbers of other episodes: not comparable
    return [r for r in board.get("rows", []) if r["variant"] == variant and r["suite"] == suite]


def _ceiling_itae(variant: str, suite: str) -> float | None:
    try:
        ceiling = leaderboard().get("ceiling")
    except (FileNotFoundError, OSError, ValueError):
        return None
    for r in _shipped_rows(variant, suite):
        if r["controller"] == ceiling:
            v = r["metrics"].get("itae")
            return float(v) if v is not None and math.isfinite(v) and v > 0 else None
    return None


_DIGESTS: dict[tuple[str, str], str] = {}


def _digest(variant: str, suite: str) -> str | None:
    key = (variant, suite)
    if key not in _DIGESTS:
        for n, s in suite_set(variant).items():
            _DIGESTS[(variant, n)] = s.digest()
    return _DIGESTS.get(key)


def _builder(controller: Any) -> tuple[Callable[[TaskConfig, int], Any], str]:
    """``(build(cfg, seed), name)`` for a controller instance, an SB3 model or a factory."""
    if callable(getattr(controller, "predict", None)):
        name = getattr(controller, "name", None) or type(controller).__name__
        return (lambda cfg, seed: controller), str(name)
    if callable(controller):
        try:
            n_args = len(inspect.signature(controller).parameters)
        except (TypeError, ValueError):
            n_args = 1
        name = getattr(controller, "__name__", type(controller).__name__)
        if n_args >= 2:
            return (lambda cfg, seed: controller(cfg, seed)), str(name)
        return (lambda cfg, seed: controller(cfg)), str(name)
    raise TypeError(
        f"controller must have predict(obs, state, episode_start, deterministic) or be a factory make(cfg), "
        f"got {type(controller).__name__}"
    )


def evaluate(
    controller: Any,
    suite: str | Iterable[str] = "standard",
    seeds: Iterable[int] = (0,),
    *,
    name: str | None = None,
    progress: Callable[[str], None] | None = None,
) -> Scorecard:
    """Score ``controller`` on the benchmark's suites.

    Args:
        controller: a protocol controller or SB3 model (scored once), or a factory ``make(cfg)`` /
            ``make(cfg, seed)`` (built for each suite's task and each seed, the seeds averaged).
        suite: ``"standard"`` (every suite in full), ``"quick"`` (the first episodes of every suite), a suite
            name (its standard episodes) or a list of names.
        seeds: the seeds a factory is built with (ignored for an instance, which is one controller).
        name: the row's label (default: the controller's ``name`` or class or function name).
        progress: called with a line after each suite (e.g. a progress bar's update).

    Raises:
        ValueError: an unknown suite; TypeError: not a controller.
    """
    build, default_name = _builder(controller)
    variant = suite if isinstance(suite, str) and suite in VARIANTS else "standard"
    pool = suite_set(variant)
    if isinstance(suite, str):
        names = list(pool) if suite in VARIANTS else [suite]
    else:
        names = list(suite)
    unknown = [n for n in names if n not in pool]
    if unknown:
        raise ValueError(f"unknown suite(s) {unknown}: choose from {[*VARIANTS, *SUITE_NAMES]}")
    seed_list = [int(s) for s in seeds] if not callable(getattr(controller, "predict", None)) else [0]
    if not seed_list:
        raise ValueError("seeds: give at least one seed")
    card = Scorecard(name or default_name, variant)
    for n in names:
        s = pool[n]
        per_seed = []
        for seed in seed_list:
            rows, _ = score_suite(build(s.controller_config, seed), s)
            per_seed.append(rows)
        agg = aggregate(per_seed)
        ceiling = _ceiling_itae(variant, n)
        itae = agg["metrics"].get("itae", math.nan)
        card.suites[n] = SuiteScore(
            metrics=agg["metrics"],
            std=agg["std"],
            n=agg["n"],
            n_seeds=agg["n_seeds"],
            ceiling_ratio=itae / ceiling if ceiling and math.isfinite(itae) else None,
        )
        if progress is not None:
            progress(n)
    return card

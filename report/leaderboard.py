"""The shipped leaderboard: the report's rows as package data for :mod:`hydro_gym.benchmark`.

``python -m report`` writes ``hydro_gym/benchmark/leaderboard.json`` from the rows it computed: for every
controller and suite, the standard aggregate and the quick one (the first
:data:`hydro_gym.benchmark.QUICK_EPISODES` episodes of each seed, the same episodes the benchmark's quick
variant runs), with each suite's digest so that a scorecard compares only with numbers of the very same
episodes. The rows are the report's numbers, not recomputed; the benchmark's CLI builds a shipped name
through :func:`report.registry.make_shipped`.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any

from hydro_gym.benchmark import suite_set

__all__ = ["LEADERBOARD_PATH", "ENTRY_POINT", "leaderboard_data", "write_leaderboard"]

ROOT = Path(__file__).resolve().parents[1]
LEADERBOARD_PATH = ROOT / "hydro_gym" / "benchmark" / "leaderboard.json"
ENTRY_POINT = "report.registry:make_shipped"
#: The metrics a shipped row keeps (the scorecard's columns and the targets' metrics).
KEPT = (
    "itae",
    "iae",
    "overshoot_pct",
    "settling_time_s",
    "rise_time_s",
    "steady_state_error",
    "settled",
    "rms_action_change",
    "recovered",
    "limit_cycle",
    "max_dip",
    "recovery_time_s",
)


def _clean(metrics: dict[str, float]) -> dict[str, float | None]:
    return {k: (None if not math.isfinite(metrics[k]) else metrics[k]) for k in KEPT if k in metrics}


def leaderboard_data(
    results: list[dict[str, Any]], quick: list[dict[str, Any]], families: dict[str, str], ceiling: str
) -> dict[str, Any]:
    """The leaderboard file's content from the report's standard ``results`` and ``quick`` rows."""
    digests = {v: {n: s.digest() for n, s in suite_set(v).items()} for v in ("standard", "quick")}
    rows = []
    for variant, source in (("standard", results), ("quick", quick)):
        for r in source:
            if r["scenario"] not in digests[variant]:
                continue
            rows.append(
                {
                    "controller": r["controller"],
                    "family": r["family"],
                    "variant": variant,
                    "suite": r["scenario"],
                    "metrics": _clean(r["metrics"]),
                    "n": r["n"],
                    "n_seeds": r["n_seeds"],
                }
            )
    return {
        "generated_by": "python -m report",
        "ceiling": ceiling,
        "controllers": {c: {"family": f, "entry_point": ENTRY_POINT} for c, f in families.items()},
        "suites": digests,
        "rows": rows,
    }


def write_leaderboard(data: dict[str, Any], path: Path = LEADERBOARD_PATH) -> Path:
    """Write ``data`` to ``path`` atomically (a temporary file renamed over it)."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as fh:
            json.dump(data, fh, indent=1, sort_keys=False)
            fh.write("\n")
        os.chmod(tmp, 0o644)  # package data: readable by everyone (mkstemp makes 0600)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path

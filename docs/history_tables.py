"""Print the tables of docs/HISTORY.md from the frozen report at the git tag notebook-0.3.

    python docs/history_tables.py

Reads ``reports/benchmark.json`` as it was at the tag (``git show notebook-0.3:reports/benchmark.json``,
so the working tree's report is never read) and prints two markdown tables: the rows that left the
leaderboard, then the ten that stay. Every value is the mean over the agent seeds of the report at the
tag; the held-out ITAE of an agent set also carries its standard deviation over the seeds (two figures).
A scenario a controller was not run on prints as "-". The output is pasted verbatim into
docs/HISTORY.md between ``<!-- history-table: python docs/history_tables.py -->`` and
``<!-- /history-table -->``. Standard library only.
"""

import json
import math
import subprocess
import sys
from pathlib import Path

TAG = "notebook-0.3"
REPORT = "reports/benchmark.json"
ROOT = Path(__file__).resolve().parents[1]

LEAVING = [
    "open_loop",
    "tuned_pid",
    "lqi",
    "lqi_adaptive_fast",
    "lqi_adaptive_trim",
    "sac_const",
    "ppo_v0",
    "sac_v0",
    "ppo_residual",
    "ppo_hist",
    "ppo_hist8",
    "ppo_residual_lqi",
    "ppo_residual_fast",
]
STAYING = [
    "paper_pid",
    "tuned_pid_robust",
    "tuned_pid_fc",
    "lqi_adaptive",
    "mpc_adaptive",
    "mpc_oracle",
    "mpc_nominal",
    "ppo",
    "sac",
    "ppo_residual_trim",
]

HEADER = (
    "| controller | family at the tag | held-out ITAE [rad s] | held-out OS % | held-out rms du "
    "| nominal ITAE [rad s] | load_random ITAE [rad s] | load recovered % | load limit cycle % | seeds |"
)
RULE = "|---|---|---|---|---|---|---|---|---|---|"


def load_results() -> list[dict]:
    """The report's ``results`` list at the tag."""
    text = subprocess.run(
        ["git", "-C", str(ROOT), "show", f"{TAG}:{REPORT}"], check=True, capture_output=True, text=True
    ).stdout
    return json.loads(text)["results"]


def num(x: float | None, digits: int = 3) -> str:
    """``digits`` significant figures in fixed-point notation (integers from 10 ** digits up)."""
    if x is None:
        return "-"
    if x == 0:
        return "0"
    decimals = digits - 1 - math.floor(math.log10(abs(x)))
    return f"{x:.{max(decimals, 0)}f}"


def pct(x: float | None) -> str:
    """A fraction as a percentage with one decimal."""
    return "-" if x is None else f"{100 * x:.1f}"


def row(name: str, by: dict[tuple[str, str], dict]) -> str:
    """One controller's table row from its scenario rows."""
    held = by.get((name, "heldout_random"))
    nominal = by.get((name, "nominal"))
    load = by.get((name, "load_random"))
    any_row = held or nominal or load
    if any_row is None:
        raise SystemExit(f"history_tables: no row for {name!r} in {TAG}:{REPORT}")

    def metric(r: dict | None, key: str) -> float | None:
        """A mean metric of one scenario row, or None."""
        return None if r is None else r["metrics"].get(key)

    itae = num(metric(held, "itae"))
    if held is not None and held["n_seeds"] > 1:
        itae += f" ± {num(held['std_over_seeds']['itae'], 2)}"
    cells = [
        f"`{name}`",
        any_row["family"],
        itae,
        num(metric(held, "overshoot_pct")),
        num(metric(held, "rms_action_change")),
        num(metric(nominal, "itae")),
        num(metric(load, "itae")),
        pct(metric(load, "recovered")),
        pct(metric(load, "limit_cycle")),
        str(any_row["n_seeds"]),
    ]
    return "| " + " | ".join(cells) + " |"


def table(names: list[str], by: dict[tuple[str, str], dict]) -> list[str]:
    """The header, the rule and one row per controller."""
    return [HEADER, RULE, *(row(n, by) for n in names)]


def main() -> int:
    """Print both tables."""
    by = {(r["controller"], r["scenario"]): r for r in load_results()}
    lines = [
        f"Rows that left the leaderboard ({TAG}:{REPORT}):",
        "",
        *table(LEAVING, by),
        "",
        f"The leaderboard at {TAG}, the ten rows that stay (same file):",
        "",
        *table(STAYING, by),
    ]
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""README's two result tables, printed from a report's ``benchmark.json``.

    python -m report.readme_tables                       # reports/benchmark.json
    python -m report.readme_tables /tmp/report/benchmark.json

Table 1: ITAE / mean overshoot per controller and scenario, held-out rms action change and ceiling ratio;
table 2: the ``load_random`` recovery. Every number is read from the file, none is computed here.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any

__all__ = ["SCENARIOS", "tables", "main"]

#: The scenarios of table 1, in its column order.
SCENARIOS = ("nominal", "load_pulses", "reversal", "pump_250", "bulk_5e9", "listing_nominal", "heldout_random")


def _g(x: Any) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "nan"
    return f"{x:.3g}"


def tables(d: dict[str, Any]) -> str:
    """Both tables (markdown) from a loaded ``benchmark.json``."""
    res = {(r["controller"], r["scenario"]): r for r in d["results"]}
    order = [c for fam in d["families"].values() for c in fam]
    fam_of = {c: f for f, cs in d["families"].items() for c in cs}
    out = ["| controller | family | " + " | ".join(SCENARIOS) + " | heldout rms Δa | ceiling ratio (heldout) |"]
    out.append("|" + "---|" * (len(SCENARIOS) + 4))
    for c in order:
        cells = []
        for s in SCENARIOS:
            r = res.get((c, s))
            cells.append(f"{_g(r['metrics']['itae'])} / {_g(r['metrics']['overshoot_pct'])}" if r else "")
        h = res.get((c, "heldout_random"))
        cells.append(_g(h["metrics"]["rms_action_change"]) if h else "")
        cells.append(_g(h["ceiling_ratio"]) if h and h.get("ceiling_ratio") is not None else "")
        out.append(f"| `{c}` | {fam_of[c]} | " + " | ".join(cells) + " |")
    out += ["", "| controller | load_random: recovered | limit cycles | worst dip [rad/s] | recovery [s] |"]
    out.append("|---|---|---|---|---|")
    for c in order:
        r = res.get((c, "load_random"))
        if not r:
            continue
        m = r["metrics"]
        out.append(
            f"| `{c}` | {_g(m['recovered'])} | {_g(m['limit_cycle'])} | {_g(r['worst']['max_dip'])} | "
            f"{_g(m['recovery_time_s'])} |"
        )
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    path = Path(args[0] if args else "reports/benchmark.json")
    try:
        d = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        print(f"readme_tables: error: {path}: {exc}", file=sys.stderr)
        return 2
    print(tables(d))
    return 0


if __name__ == "__main__":
    sys.exit(main())

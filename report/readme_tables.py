"""README's leaderboard, generated from a report's ``benchmark.json`` into README.md between markers.

    python -m report.readme_tables            # rewrite the block in README.md from reports/benchmark.json
    python -m report.readme_tables --check    # exit 1 if README.md's block is not what the report gives
    python -m report.readme_tables --print    # print the block

One row per controller, best held-out ITAE first: family, held-out ITAE (mean ± seed sd for agents),
mean overshoot, rms action change, the ceiling ratio, nominal ITAE, load pulses recovered and limit cycles.
Every number is read from the file, none is computed here.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
from pathlib import Path
from typing import Any

__all__ = ["BEGIN", "END", "tables", "render_into", "main"]

ROOT = Path(__file__).resolve().parents[1]
BEGIN = "<!-- leaderboard: python -m report.readme_tables -->"
END = "<!-- /leaderboard -->"


def _g(x: Any) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    return f"{x:.3g}"


def tables(d: dict[str, Any]) -> str:
    """The leaderboard (markdown) from a loaded ``benchmark.json``."""
    res = {(r["controller"], r["scenario"]): r for r in d["results"]}
    fam_of = {c: f for f, cs in d["families"].items() for c in cs}

    def itae(c: str) -> float:
        r = res.get((c, "heldout"))
        return r["metrics"]["itae"] if r else math.inf

    out = [
        "| controller | family | held-out ITAE [rad s] | overshoot [%] | rms Δa | × ceiling | noisy: rms error "
        "[rad/s] | noisy: rms Δa | delayed ITAE | load recovered | load limit cycles | real drive: ITAE | real drive: "
        "recovered |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c in sorted(fam_of, key=itae):
        h, ld = res.get((c, "heldout")), res.get((c, "load"))
        nz, dl, rd = res.get((c, "noisy")), res.get((c, "delayed")), res.get((c, "real_drive"))
        if h is None:
            continue
        m = h["metrics"]
        sd = h.get("std_over_seeds", {}).get("itae") if h.get("n_seeds", 1) > 1 else None
        cells = [
            _g(m["itae"]) + (f" ± {_g(sd)}" if sd is not None else ""),
            _g(m["overshoot_pct"]),
            _g(m.get("rms_action_change")),
            _g(h.get("ceiling_ratio")),
            _g(nz["metrics"].get("rms_error_settled")) if nz else "-",
            _g(nz["metrics"].get("rms_action_change")) if nz else "-",
            _g(dl["metrics"]["itae"]) if dl else "-",
            _g(ld["metrics"].get("recovered")) if ld else "-",
            _g(ld["metrics"].get("limit_cycle")) if ld else "-",
            _g(rd["metrics"]["itae"]) if rd else "-",
            _g(rd["metrics"].get("recovered")) if rd else "-",
        ]
        out.append(f"| `{c}` | {fam_of[c]} | " + " | ".join(cells) + " |")
    return "\n".join(out)


def render_into(text: str, block: str) -> str:
    """``text`` with the lines between :data:`BEGIN` and :data:`END` replaced by ``block``."""
    if BEGIN not in text or END not in text:
        raise ValueError(f"README.md has no {BEGIN} ... {END} block")
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    return f"{head}{BEGIN}\n{block}\n{END}{tail}"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m report.readme_tables", description=__doc__.splitlines()[0])
    p.add_argument("report", nargs="?", default=str(ROOT / "reports" / "benchmark.json"), help="benchmark.json")
    p.add_argument("--readme", default=str(ROOT / "README.md"), help="the README to rewrite or check")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--check", action="store_true", help="exit 1 if the README's block is out of date")
    g.add_argument("--print", action="store_true", help="print the block instead of writing it")
    args = p.parse_args(argv)
    path, readme = Path(args.report), Path(args.readme)
    try:
        block = tables(json.loads(path.read_text()))
        if args.print:
            print(block)
            return 0
        text = readme.read_text()
        new = render_into(text, block)
    except (OSError, ValueError, KeyError) as exc:
        print(f"readme_tables: error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 2
    if args.check:
        if new != text:
            print(f"readme_tables: {readme} is out of date with {path}: run python -m report.readme_tables")
            return 1
        return 0
    fd, tmp = tempfile.mkstemp(dir=readme.parent, prefix=".README.", suffix=".tmp")
    with os.fdopen(fd, "w") as fh:
        fh.write(new)
    os.chmod(tmp, 0o644)  # mkstemp makes 0600
    os.replace(tmp, readme)
    return 0


if __name__ == "__main__":
    sys.exit(main())

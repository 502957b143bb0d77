"""``python -m report``: regenerate reports/benchmark.{md,json} and the figures.

    python -m report                                   # the registered baselines and the shipped agents
    python -m report --n-plants 5 --grid small --out /tmp/report     # a quick look
    python -m report --ppo runs/my_ppo_run --sac path/to/model.zip   # your own agents
    python -m report --controllers tuned_pid tuned_pid_robust        # only some rows

The shipped agents are the sets of ``agents/pretrained/manifest.json``; a set with a seed missing
is refused unless ``--allow-partial`` (the report then names the seeds it used). Errors are one
line on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from report.registry import PRETRAINED, REGISTRY, ReportError, agent_entry, manifest_entries, read_manifest
from report.run import ROOT, run
from report.scenarios import DEFAULT_LOAD_PLANTS, GRIDS

#: command-line agent options and the algorithm and label each accepts
AGENT_OPTIONS = {"ppo": ("ppo", "ppo"), "sac": ("sac", "sac"), "ppo_residual": ("ppo", "ppo_residual")}


def main(argv: list[str] | None = None) -> int:
    """Run the report; returns the exit code (0, or 2 with a one-line error on stderr)."""
    parser = argparse.ArgumentParser(
        prog="python -m report", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    for name in AGENT_OPTIONS:
        parser.add_argument(
            f"--{name.replace('_', '-')}",
            nargs="*",
            default=None,
            metavar="RUN",
            help=f"{name} agents: run folders or model.zip files (default: the manifest's {name} set)",
        )
    parser.add_argument("--out", default=str(ROOT / "reports"), help="output directory (default: reports/)")
    parser.add_argument("--n-plants", type=int, default=100, help="heldout_random plants (default: 100)")
    parser.add_argument(
        "--n-load-plants", type=int, default=DEFAULT_LOAD_PLANTS, help="load_random plants (default: 50; 0: skip)"
    )
    parser.add_argument("--grid", choices=sorted(GRIDS), default="full", help="robustness grid (default: full 6x6)")
    parser.add_argument("--controllers", nargs="*", default=None, help="only these controllers")
    parser.add_argument("--allow-partial", action="store_true", help="report agent sets with seeds missing")
    parser.add_argument("--no-cache", action="store_true", help="recompute the cached (MPC) rows")
    parser.add_argument("--pretrained", default=str(PRETRAINED), help=argparse.SUPPRESS)
    a = parser.parse_args(argv)
    cmd = "python -m report " + " ".join(sys.argv[1:] if argv is None else argv)
    try:
        if a.n_plants < 1 or a.n_load_plants < 0:
            raise ReportError("--n-plants must be >= 1 and --n-load-plants >= 0")
        pretrained = Path(a.pretrained)
        wanted = None if a.controllers is None else list(dict.fromkeys(a.controllers))
        given = {n: getattr(a, n) for n in AGENT_OPTIONS if getattr(a, n)}
        try:
            manifest = list(read_manifest(pretrained))
        except ReportError:
            manifest = []
        known = list(REGISTRY) + list(dict.fromkeys([*manifest, *given]))
        if wanted is not None:
            unknown = [c for c in wanted if c not in known]
            if unknown:
                raise ReportError(f"unknown controller(s) {unknown}; known: {known}")
        entries = [e for n, e in REGISTRY.items() if wanted is None or n in wanted]
        agents = []
        for name, paths in given.items():
            if wanted is None or name in wanted:
                algo, label = AGENT_OPTIONS[name]
                agents.append(agent_entry(paths, name=label, algo=algo))
        shipped = [n for n in (manifest or list(AGENT_OPTIONS)) if n not in given and (wanted is None or n in wanted)]
        seeds_info: dict[str, dict[str, Any]] = {}
        if shipped:
            shipped_entries, seeds_info = manifest_entries(
                shipped, allow_partial=a.allow_partial, pretrained=pretrained
            )
            agents += shipped_entries
        rep = run(
            entries + agents,
            Path(a.out),
            n_plants=a.n_plants,
            grid=a.grid,
            command=cmd.strip(),
            n_load_plants=a.n_load_plants,
            use_cache=not a.no_cache,
            agent_seeds=seeds_info,
            progress=lambda line: print(line, file=sys.stderr, flush=True),
        )
    except ReportError as exc:
        print(f"report: error: {exc}", file=sys.stderr)
        return 2
    print("\n".join(rep["verdict"]))
    print(f"wrote {Path(a.out) / 'benchmark.md'} in {rep['wall_time_s']['total']:.0f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

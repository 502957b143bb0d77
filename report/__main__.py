"""``python -m report``: regenerate reports/benchmark.{md,json} and the figures.

    python -m report                                   # the registered baselines and the shipped agents
    python -m report --n-plants 5 --grid small --out /tmp/report     # a quick look
    python -m report --ppo runs/my_ppo_run --sac path/to/model.zip   # your own agents
    python -m report --controllers tuned_pid_robust tuned_pid_fc --out /tmp/pids   # only some rows
    python -m report --verify-cache 3                  # recompute the 3 cheapest cached rows, compare

The shipped agents are the sets of ``agents/pretrained/manifest.json``; a set with a seed missing
is refused unless ``--allow-partial`` (the report then names the seeds it used). Only the full
default report is written into the committed reports/ by default: any other selection (controllers,
agents, plants, grid) needs ``--out DIR`` (``--out reports`` to overwrite the committed report on
purpose). The files appear together or not at all. Errors are one line on stderr and exit code 2;
``--verify-cache`` exits 1 on a cached row that differs from its recomputation.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

from hydro_gym.benchmark.suites import DEFAULT_SIZES, GRIDS, SUITE_NAMES
from report.leaderboard import leaderboard_data, write_leaderboard
from report.registry import PRETRAINED, REGISTRY, ReportError, agent_entry, manifest_entries, read_manifest
from report.run import ROOT, CacheMismatch, baseline_entries, run, verify_cache

#: command-line agent options and the algorithm and label each accepts
#: Each agent option: the algorithm it takes, and the agent kinds (``AgentFiles.label``) its row accepts.
AGENT_OPTIONS = {
    "ppo": ("ppo", ("ppo",)),
    "sac": ("sac", ("sac", "sac_residual")),
    "ppo_residual": ("ppo", ("ppo_residual",)),
}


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
    parser.add_argument(
        "--out",
        default=None,
        help="output directory (default: reports/, for the full default report only; a subset needs --out)",
    )
    parser.add_argument("--n-plants", type=int, default=100, help="heldout plants (default: 100)")
    parser.add_argument(
        "--n-load-plants", type=int, default=DEFAULT_SIZES["load"], help="load plants (default: 50; 0: skip)"
    )
    parser.add_argument("--grid", choices=sorted(GRIDS), default="full", help="robustness grid (default: full 6x6)")
    parser.add_argument("--controllers", nargs="*", default=None, help="only these controllers")
    parser.add_argument("--suites", nargs="*", default=None, help="only these suites (a partial report: needs --out)")
    parser.add_argument("--allow-partial", action="store_true", help="report agent sets with seeds missing")
    parser.add_argument("--no-cache", action="store_true", help="recompute the cached (MPC) rows")
    parser.add_argument(
        "--jobs",
        type=int,
        default=min(4, os.cpu_count() or 1),
        help="worker processes computing the rows (default: the cores, at most 4; the numbers do not depend on it)",
    )
    parser.add_argument(
        "--verify-cache",
        type=int,
        nargs="?",
        const=1,
        default=None,
        metavar="N",
        help="recompute the N (default 1) cheapest cached rows and compare them with the cache; writes no report",
    )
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
        if a.jobs < 1:
            raise ReportError(f"--jobs takes a number of worker processes >= 1, got {a.jobs}")
        if a.suites is not None and (not a.suites or set(a.suites) - set(SUITE_NAMES)):
            raise ReportError(f"--suites: unknown or no suite in {a.suites}; known: {list(SUITE_NAMES)}")
        if a.verify_cache is not None:
            line = verify_cache(
                baseline_entries([n for n in REGISTRY if wanted is None or n in wanted]),
                a.verify_cache,
                n_plants=a.n_plants,
                grid=a.grid,
                n_load_plants=a.n_load_plants,
            )
            print(line)
            return 0
        subset = _subset(a, parser, wanted, set(REGISTRY) | set(manifest), given)
        if subset and a.out is None:
            raise ReportError(
                f"a partial report ({subset}) is not written into the committed reports/: "
                "pass --out DIR (--out reports to overwrite it)"
            )
        out = Path(a.out) if a.out is not None else ROOT / "reports"
        entries = [e for n, e in REGISTRY.items() if wanted is None or n in wanted]
        agents = []
        for name, paths in given.items():
            if wanted is None or name in wanted:
                algo, kinds = AGENT_OPTIONS[name]
                agents.append(agent_entry(paths, name=name, algo=algo, kinds=kinds))
        shipped = [n for n in (manifest or list(AGENT_OPTIONS)) if n not in given and (wanted is None or n in wanted)]
        seeds_info: dict[str, dict[str, Any]] = {}
        if shipped:
            shipped_entries, seeds_info = manifest_entries(
                shipped, allow_partial=a.allow_partial, pretrained=pretrained
            )
            agents += shipped_entries
        dropped = sorted(k for k, v in seeds_info.items() if v.get("missing"))
        if dropped and a.out is None:
            raise ReportError(
                f"a partial report (agent sets {dropped} with seeds missing) is not written into the committed "
                "reports/: pass --out DIR (--out reports to overwrite it)"
            )
        rep = run(
            entries + agents,
            out,
            n_plants=a.n_plants,
            grid=a.grid,
            command=cmd.strip(),
            n_load_plants=a.n_load_plants,
            use_cache=not a.no_cache,
            agent_seeds=seeds_info,
            jobs=a.jobs,
            suites=a.suites,
            progress=lambda line: print(line, file=sys.stderr, flush=True),
        )
    except CacheMismatch as exc:
        print(f"report: error: {exc}", file=sys.stderr)
        return 1
    except ReportError as exc:
        print(f"report: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # a write that failed half way: the old report is untouched (report.write.staged)
        print(f"report: error: {exc} (the report folder is unchanged)", file=sys.stderr)
        return 2
    committed = out.resolve() == (ROOT / "reports").resolve()
    if committed and not subset and not dropped and "quick_results" in rep:
        # the full committed report: its rows are the benchmark's shipped leaderboard (package data)
        ceiling = next((e.name for e in entries if e.ceiling), "mpc_oracle")
        families = {c: f for f, names in rep["families"].items() for c in names}
        path = write_leaderboard(leaderboard_data(rep["results"], rep["quick_results"], families, ceiling))
        print(f"wrote {path}", file=sys.stderr)
    print("\n".join(rep["verdict"]))
    print(f"wrote {out / 'benchmark.md'} in {rep['wall_time_s']['total']:.0f} s", file=sys.stderr)
    return 0


def _subset(
    a: argparse.Namespace,
    parser: argparse.ArgumentParser,
    wanted: list[str] | None,
    default_rows: set[str],
    given: dict[str, list[str]],
) -> str:
    """What makes this run other than the full default report (``""`` if nothing): the rows or settings."""
    why = []
    if wanted is not None and set(wanted) != default_rows:
        why.append("--controllers")
    why += [f"--{n.replace('_', '-')}" for n in given]
    if a.suites is not None and set(a.suites) != set(SUITE_NAMES):
        why.append("--suites")
    for name in ("n_plants", "n_load_plants", "grid", "pretrained"):
        if getattr(a, name) != parser.get_default(name):
            why.append(f"--{name.replace('_', '-')}")
    return ", ".join(why)


if __name__ == "__main__":
    raise SystemExit(main())

"""One-time conversion of the report's pickled cache (``reports/cache/<sha256>.pkl``) to JSON entries.

Not product code: nothing imports it. It unpickles the committed pickles, which are trusted (the
project's own, written by ``python -m report``); the report itself no longer reads pickles.

For every row the default ``python -m report`` asks of a cached controller, it computes the key the
old report used (the SHA-256 of the definition below, as in the pickle-cache ``report.run.cache_key``)
and the new key parts, reads the old pickle and writes the new entry; then it reads each new entry
back through ``report.cache.Cache`` (every check, the first episode rescored). It refuses if a row
has no pickle, if the installed numpy, numba or hydro_gym versions differ from those recorded in
``reports/benchmark.json`` (the versions the pickles were computed with), or if a pickle is left
over that no row asks for.

    PYTHONPATH=. python experiments/convert_report_cache.py   # then: git rm reports/cache/*.pkl
"""

from __future__ import annotations

import hashlib
import json
import pickle
import sys

import numpy as np

from hydro_gym.benchmark.suites import DEFAULT_SIZES, build_suites, grid_suite
from hydro_gym.provenance import versions
from report import run as R
from report.cache import Cache
from report.registry import REGISTRY

OLD_VERSION = 2


def old_key(entry, seed, scenario, override) -> str:  # noqa: ANN001
    """The pickle cache's key (report/run.py before the JSON cache)."""
    definition = {
        "version": OLD_VERSION,
        "plant_code": R._plant_code_digest(),
        "controller": {"name": entry.name, "seed": seed, "source": R._controller_digest(entry)},
        "scoring": R._scoring_digest(),
        "scenario": R._scenario_definition(scenario, override),
    }
    return hashlib.sha256(json.dumps(definition, sort_keys=True, default=repr).encode()).hexdigest()


def main() -> int:
    """Convert every row the default report asks for; 1 with a one-line reason if any is refused."""
    folder = R.default_cache_dir()
    recorded = json.loads((R.ROOT / "reports" / "benchmark.json").read_text())["versions"]
    now = versions()
    for k in R.CACHE_VERSIONS:
        if recorded[k] != now[k]:
            print(f"refused: {k} {now[k]} installed, the pickles were computed with {recorded[k]}", file=sys.stderr)
            return 1
    scenarios = build_suites({"heldout": 100, "load": DEFAULT_SIZES["load"]})
    grid = grid_suite("full")
    cache = Cache(folder)
    used = set()
    for e in REGISTRY.values():
        if not e.cached:
            continue
        for sc in R._scenarios_of(e, scenarios) + ([grid] if e.in_grid else []):
            override = None
            for seed in e.seeds:
                pkl = folder / f"{old_key(e, seed, sc, override)}.pkl"
                if not pkl.is_file():
                    print(f"refused: no pickle for {e.name} / {sc.name} / seed {seed} ({pkl.name})", file=sys.stderr)
                    return 1
                with pkl.open("rb") as fh:
                    old = pickle.load(fh)  # trusted: the project's own committed entries
                key = R.cache_key(e, seed, sc, override)
                cache.write(key, old["metrics"], old["first"])
                back = cache.read(key, len(sc.episodes), lambda s, sc=sc: R.score(s, sc, 0))
                same_series = back is not None and list(back[1]) == list(old["first"])
                same_series = same_series and all(
                    np.array_equal(back[1][k], v, equal_nan=True) for k, v in old["first"].items()
                )
                if back is None or json.dumps(back[0]) != json.dumps(old["metrics"]) or not same_series:
                    print(f"refused: {cache.path(key).name} does not read back as its pickle", file=sys.stderr)
                    return 1
                used.add(pkl.name)
                print(f"{pkl.name} -> {cache.path(key).name}")
    left = sorted({p.name for p in folder.glob("*.pkl")} - used)
    if left:
        print(f"refused: pickles no row asks for: {left}", file=sys.stderr)
        return 1
    print(f"{len(used)} entries converted; remove the pickles: git rm {folder}/*.pkl")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Run the report: every registered controller through every scenario, scored, aggregated, written.

One rollout serves everything: :func:`hydro_gym.controllers.rollout` on a
:class:`~hydro_gym.envs.HydroSpeedVectorEnv` with one sub-env per episode of a scenario (per-env
seeds and reset options), so one ``predict`` call per step serves every plant of a scenario.
Rows of slow controllers (``Entry.cached``: the MPC) are cached as JSON text (:mod:`report.cache`)
keyed on the plant and env code, the controller's source and seed, the scoring code, the scenario as
the env will see it (every option, every profile sampled at every control instant, the metric
windows) and the versions of numpy, numba and hydro_gym; any change recomputes them,
``use_cache=False`` forces it, :func:`verify_cache` recomputes some and compares. The report's files
are written into a staging folder and moved into place together (:func:`report.write.staged`).

:func:`run` makes the report of a list of entries; :func:`report_for_agent` the report of one
trained agent against the baselines (what ``train.py`` writes after training).
"""

from __future__ import annotations

import ast
import dataclasses
import functools
import hashlib
import inspect
import json
import math
import multiprocessing
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

import hydro_gym
from hydro_gym import metrics
from hydro_gym.benchmark import scoring
from hydro_gym.benchmark.scoring import aggregate, run_suite, score
from hydro_gym.benchmark.suites import (
    DEFAULT_SIZES,
    GRIDS,
    HELDOUT_SEED,
    LOAD_SEED,
    NOMINAL_REFERENCE,
    QUICK_EPISODES,
    Suite,
    build_suites,
    grid_suite,
    in_training_box,
)
from hydro_gym.envs import TaskConfig
from hydro_gym.provenance import versions
from report import verdict as V
from report import write
from report.cache import Cache, same_metrics
from report.registry import FAMILIES, REGISTRY, Entry, ReportError, agent_entry

__all__ = ["run", "report_for_agent", "cache_key", "verify_cache"]

ROOT = Path(__file__).resolve().parents[1]
#: The env whose plant and episodes the suites run (every HydroSpeed version shares them; the reward plays no part).
ENV_ID = "HydroSpeed-v0"
#: The cache entry format (part of every key: a new format recomputes every row).
_CACHE_VERSION = 3
#: The package versions a cached row is keyed on (beside the code digests).
CACHE_VERSIONS = ("numpy", "numba", "hydro_gym")
Series = dict[str, np.ndarray]


def default_cache_dir() -> Path:
    """``reports/cache`` in the checkout (committed, so a fresh clone's reports reuse the MPC rows), or
    ``$HYDRO_GYM_REPORT_CACHE``. An entry is used only when its key parts match (plant code, controller
    source, scoring, scenario, versions) and it passes the checks of :class:`report.cache.Cache`;
    ``python -m report --no-cache`` recomputes every row."""
    env = os.environ.get("HYDRO_GYM_REPORT_CACHE")
    return Path(env) if env else ROOT / "reports" / "cache"


# --------------------------------------------------------------------------- rollouts and scores
# --------------------------------------------------------------------------- cache
def _file_digest(paths: list[Path]) -> str:
    h = hashlib.sha256()
    for p in sorted(paths):
        h.update(p.name.encode())
        h.update(p.read_bytes())
    return h.hexdigest()


def _module_closure(path: Path) -> list[Path]:
    """``path`` and every module of its package that it imports, transitively (read from the source, not run).

    The controller part of a cache key: the MPC's rows depend on ``baselines/mpc.py`` and what it imports
    from ``baselines``, not on the PID or LQI modules beside it.
    """
    return _package_modules([path], path.parent)


def _sizes(n_plants: int, n_load_plants: int | None) -> dict[str, int]:
    """The random suites' sizes of a report: ``n_plants`` held-out plants (and at most as many, 50 by default, on
    the tracking, out-of-box, drift, sine and real_drive suites; noisy and delayed run the held-out plants),
    ``n_load_plants`` load plants (default 50)."""
    sizes = {"heldout": n_plants, "noisy": n_plants, "delayed": n_plants}
    for name in ("tracking", "out_of_box", "drift", "sine", "real_drive"):
        sizes[name] = min(DEFAULT_SIZES[name], n_plants)
    return sizes if n_load_plants is None else {**sizes, "load": n_load_plants}


def _package_modules(start: list[Path], pkg_dir: Path) -> list[Path]:
    """``start`` and every module of the package at ``pkg_dir`` they import, transitively, at any depth (read
    from the source, not run); a name that is no module of the package comes from its package's ``__init__``."""
    root = pkg_dir.parent

    def resolve(name: str) -> Path | None:
        if name.split(".")[0] != pkg_dir.name:
            return None
        mod = root.joinpath(*name.split("."))
        for f in (mod.with_suffix(".py"), mod / "__init__.py"):
            if f.is_file():
                return f
        return None

    seen: set[Path] = set()
    todo = list(start)
    while todo:
        p = todo.pop()
        if p in seen or not p.is_file():
            continue
        seen.add(p)
        for node in ast.walk(ast.parse(p.read_text(), filename=str(p))):
            found: list[Path | None] = []
            if isinstance(node, ast.Import):
                found = [resolve(a.name) for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                module = node.module or ""
                if node.level:  # relative: from . import x / from .x import y (one package deep)
                    module = f"{pkg_dir.name}.{module}" if module else pkg_dir.name
                # each name is a module of the package, or a name its module (or package __init__) defines
                found = [resolve(f"{module}.{a.name}") or resolve(module) for a in node.names]
            todo += [f for f in found if f is not None]
    return sorted(seen)


def _plant_code_digest() -> str:
    """The plant, env and scoring code: the modules of ``hydro_gym`` that a suite's rollout and its scores import
    (the dynamics, the envs, the controllers' loop, the metrics, the suites), not the rest of the package."""
    pkg = Path(hydro_gym.__file__).parent
    start = [pkg / "benchmark" / "scoring.py", pkg / "benchmark" / "suites.py", pkg / "envs" / "__init__.py"]
    return _file_digest(_package_modules(start, pkg))


def _scenario_definition(scenario: Suite, reference_override: Any) -> dict[str, Any]:
    """The scenario as the env sees it: options with every profile sampled at every control instant."""
    cfg = scenario.config
    t = np.arange(cfg.n_steps + 1) * cfg.dt
    episodes = []
    for e in scenario.episodes:
        e = {**e, "reference": reference_override} if reference_override is not None else e
        episodes.append({k: ([float(v(float(x))) for x in t] if callable(v) else v) for k, v in sorted(e.items())})
    task = {k: v for k, v in dataclasses.asdict(cfg).items() if k != "params"}
    task["base_params"] = dataclasses.asdict(cfg.base_params)
    return {
        "task": task,
        "episodes": episodes,
        "seeds": scenario.seeds,
        "windows": [scenario.windows(i) for i in range(len(scenario.episodes))],
        "pulse_metrics": scenario.pulse_metrics,
        "cycle_metrics": scenario.cycle_metrics,
        "told": None if scenario.told is None else dataclasses.asdict(scenario.told),
        "preview": scenario.preview,
    }


#: The source of the scoring module (read once, so a test that replaces ``run_suite`` to count rollouts does
#: not change the key).
_SCORING_SOURCE = inspect.getsource(scoring)


def _scoring_digest() -> str:
    """The scoring: the source of :mod:`hydro_gym.benchmark.scoring` (run, score, aggregate), and ``hydro_gym.metrics``.

    Only the code a cached row depends on (not, say, the learning-curve code of this module), so a change
    of the report's figures or text does not throw away the MPC rows, while a change of a metric does.
    """
    h = hashlib.sha256()
    h.update(_SCORING_SOURCE.encode())
    h.update(Path(metrics.__file__).read_bytes())
    return h.hexdigest()


def _digest(obj: Any) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=repr).encode()).hexdigest()


def _controller_digest(entry: Entry) -> str:
    """The factory's module and the modules of its package it imports (``baselines/mpc.py`` for the MPC)."""
    src = inspect.getsourcefile(entry.make)
    return _file_digest(_module_closure(Path(src))) if src else entry.make.__qualname__


def cache_key(entry: Entry, seed: int, scenario: Suite, reference_override: Any = None) -> dict[str, Any]:
    """The key parts of a row: controller and seed, the scenario's definition, the code, the versions.

    The code is three digests: the plant (every module of ``hydro_gym``), the controller (its factory's
    module and the package modules it imports) and the scoring (:func:`_scoring_digest`); the scenario
    is what the env will see (:func:`_scenario_definition`); the versions are those of numpy, numba
    and hydro_gym. Any change of one is a different entry (:func:`report.cache.entry_name`).
    """
    v = versions()
    return {
        "format": _CACHE_VERSION,
        "controller": entry.name,
        "seed": int(seed),
        "scenario": scenario.name,
        "scenario_digest": _digest(_scenario_definition(scenario, reference_override)),
        "code": {"plant": _plant_code_digest(), "controller": _controller_digest(entry), "scoring": _scoring_digest()},
        "versions": {k: v[k] for k in CACHE_VERSIONS},
    }


def _compute(
    entry: Entry, seed: int, scenario: Suite, reference_override: Any
) -> tuple[list[dict[str, float]], Series]:
    series = run_suite(entry.make(scenario.controller_config, seed), scenario)
    return [score(s, scenario, i) for i, s in enumerate(series)], series[0]


#: The rows of a report being prefetched by worker processes (set before they fork, read by index).
_PREFETCH: list[tuple[Entry, int, Suite, Cache | None]] = []


def _prefetch_one(i: int) -> tuple[int, tuple[list[dict[str, float]], Series], float]:
    e, seed, sc, cache = _PREFETCH[i]
    t0 = time.time()
    rows = _rows(e, seed, sc, None, cache)
    return i, rows, time.time() - t0


def _prefetch(
    tasks: list[tuple[Entry, int, Suite]], cache: Cache | None, jobs: int
) -> tuple[dict[tuple[str, int, str], tuple[list[dict[str, float]], Series]], dict[str, float]]:
    """Every row of ``tasks`` computed (or read from the cache) by ``jobs`` forked worker processes, and the
    seconds the workers spent on each entry's rows (summed over its rows).

    Each row is one controller instance on one suite, so the rows are independent and their numbers do not
    depend on the process that computes them or the order; the costliest are started first.
    """
    global _PREFETCH
    if jobs <= 1 or len(tasks) < 2:
        return {}, {}
    order = sorted(range(len(tasks)), key=lambda i: -len(tasks[i][2].episodes) * tasks[i][2].config.n_steps)
    _PREFETCH = [(*tasks[i], cache) for i in order]
    out = {}
    seconds: dict[str, float] = {}
    try:
        with multiprocessing.get_context("fork").Pool(jobs) as pool:
            for i, rows, dt in pool.imap_unordered(_prefetch_one, range(len(_PREFETCH)), chunksize=1):
                e, seed, sc, _ = _PREFETCH[i]
                out[(e.name, seed, sc.name)] = rows
                seconds[e.name] = seconds.get(e.name, 0.0) + dt
    finally:
        _PREFETCH = []
    return out, seconds


def _rows(
    entry: Entry, seed: int, scenario: Suite, reference_override: Any, cache: Cache | Path | None
) -> tuple[list[dict[str, float]], Series]:
    """Per-episode metrics and the first episode's series of one seed on one scenario (cached if asked).

    An entry is used only if it passes every check of :meth:`report.cache.Cache.read` (the first
    episode's metrics rescored from its series); else the row is computed and the entry replaced.
    """
    if not entry.cached or cache is None:
        return _compute(entry, seed, scenario, reference_override)
    if not isinstance(cache, Cache):
        cache = Cache(cache)
    key = cache_key(entry, seed, scenario, reference_override)
    hit = cache.read(key, len(scenario.episodes), functools.partial(_score_first, scenario=scenario))
    if hit is not None:
        return hit
    ms, first = _compute(entry, seed, scenario, reference_override)
    cache.write(key, ms, first)
    return ms, first


class CacheMismatch(ReportError):
    """A cached row that is invalid or differs from its recomputation (``python -m report --verify-cache``)."""


#: What wall time decides: not compared by :func:`verify_cache` (the series' per-step controller time
#: and its median, a metric).
TIMING = ("controller_ms", "controller_ms_per_step")


def _score_first(series: Series, scenario: Suite) -> dict[str, float]:
    return score(series, scenario, 0)


def _scenarios_of(e: Entry, scenarios: dict[str, Suite]) -> list[Suite]:
    """The scenarios an entry runs (all, or those it names)."""
    return [sc for sc in scenarios.values() if e.scenarios is None or sc.name in e.scenarios]


def verify_cache(
    entries: list[Entry],
    n: int = 1,
    cache_dir: Path | None = None,
    n_plants: int = 100,
    grid: str = "full",
    n_load_plants: int | None = None,
) -> str:
    """Recompute ``n`` cached rows of the report these arguments make and compare them with their entries.

    Every entry the report would read is checked as a read checks it (parse, key parts, episodes, the
    first episode rescored); then the ``n`` cheapest (episodes x steps, then by file name: the same
    rows on every call) are recomputed and must equal their entries bit for bit, but for the wall
    times (:data:`TIMING`).

    Returns:
        A one-line summary: the rows recomputed, the rows cached, and the entries in the folder for no row
        asked (stale ones after a change of the code, or rows of other settings).

    Raises:
        CacheMismatch: naming the first entry that is invalid or differs (and how), or no row is cached.
    """
    if n < 1:
        raise ReportError(f"--verify-cache takes a number of rows >= 1, got {n}")
    cache = Cache(cache_dir or default_cache_dir(), write=False)
    scenarios = build_suites(_sizes(n_plants, n_load_plants))
    grid_sc = grid_suite(grid)
    present: list[tuple[int, str, Entry, int, Suite, tuple[list[dict[str, float]], Series]]] = []
    asked: set[str] = set()
    for e in entries:
        if not e.cached:
            continue
        for sc in _scenarios_of(e, scenarios) + ([grid_sc] if e.in_grid else []):
            for seed in e.seeds:
                key = cache_key(e, seed, sc)
                asked.add(cache.path(key).name)
                got = cache.problem(key, len(sc.episodes), functools.partial(_score_first, scenario=sc))
                if isinstance(got, str):
                    raise CacheMismatch(f"cache entry {cache.path(key)} {got}")
                if got is not None:
                    cost = len(sc.episodes) * sc.config.n_steps
                    present.append((cost, cache.path(key).name, e, seed, sc, got))
    if not present:
        raise CacheMismatch(
            f"no cached row in {cache.folder} matches the current code and versions ({len(asked)} row(s) asked): "
            "run python -m report to refresh the cache"
        )
    present.sort(key=lambda p: (p[0], p[1]))
    done = []
    for _, name, e, seed, sc, (ms, first) in present[:n]:
        new_ms, new_first = _compute(e, seed, sc, None)
        for i, (a, b) in enumerate(zip(ms, new_ms, strict=True)):
            diff = same_metrics(a, b, skip=TIMING)
            if diff is not None:
                raise CacheMismatch(f"cache entry {cache.folder / name}: episode {i}: cached {diff} recomputed")
        for k in sorted((set(first) | set(new_first)) - set(TIMING)):
            if k not in first or k not in new_first or not np.array_equal(first[k], new_first[k], equal_nan=True):
                raise CacheMismatch(f"cache entry {cache.folder / name}: the first episode's {k!r} differs recomputed")
        done.append(name)
    others = len({p.name for p in cache.folder.glob("*.json")} - asked)
    return (
        f"cache verified: {len(done)} row(s) recomputed and equal ({', '.join(done)}); "
        f"{len(present)} of {len(asked)} row(s) cached, each read and rescored"
        + (f"; {others} other entr{'y' if others == 1 else 'ies'} in the folder, for no row asked" if others else "")
    )


# --------------------------------------------------------------------------- the report
def _rel(p: str | Path) -> str:
    """``p`` relative to the repository root when it lies inside it."""
    try:
        return str(Path(p).resolve().relative_to(ROOT))
    except ValueError:
        return str(p)


def _json_default(o: Any) -> Any:
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


#: The convergence test of a learning curve: the last fifth of training improves the evaluation ITAE by
#: less than this fraction (the curve has flattened: more steps would not help).
FLAT_FRACTION = 0.05


def last_fifth_improvement(timesteps: Any, itae: Any) -> float | None:
    """``1 - min(ITAE over the last fifth) / ITAE at 80 % of training``: what the last fifth gained.

    The reference is the last evaluation at or before 80 % of the final step count; the minimum over
    the evaluations after it counts any gain, however brief (so a noisy curve has to be flat to pass).
    ``None`` without ITAE records or with fewer than two evaluations on either side.
    """
    t = np.asarray(timesteps, dtype=float)
    v = np.asarray(itae, dtype=float)
    if t.size < 2 or v.size != t.size or not np.isfinite(v).all():
        return None
    cut = 0.8 * t[-1]
    before, after = np.flatnonzero(t <= cut), np.flatnonzero(t > cut)
    if before.size == 0 or after.size == 0:
        return None
    ref = v[before[-1]]
    return float(1.0 - v[after].min() / ref) if ref > 0 else None


def learning_curves(entries: list[Entry]) -> dict[str, Any]:
    """Evaluation returns (and ITAE, if recorded) against steps from each agent's ``evaluations.npz``."""
    out: dict[str, Any] = {}
    for e in entries:
        curves = []
        for p in e.paths:
            f = Path(p).parent / "evaluations.npz"
            if f.is_file():
                with np.load(f) as d:
                    c: dict[str, Any] = {
                        "run": Path(p).parent.name,
                        "timesteps": d["timesteps"].tolist(),
                        "mean_return": d["results"].mean(axis=1).tolist(),
                    }
                    if "itae" in d.files:
                        c["itae"] = d["itae"].tolist()
                        c["last_fifth_improvement"] = last_fifth_improvement(d["timesteps"], d["itae"])
                        gain = c["last_fifth_improvement"]
                        c["flat"] = gain is not None and gain < FLAT_FRACTION
                    curves.append(c)
        if curves:
            out[e.name] = curves
    return out


def _add_ratios(results: list[dict[str, Any]]) -> None:
    """``ceiling_ratio`` (ITAE / the ceiling controller's) and ``ratio_to_mpc_adaptive`` on every row."""
    ceilings = [n for n, e in REGISTRY.items() if e.ceiling]
    by = {(r["controller"], r["scenario"]): r for r in results}
    for r in results:
        for key, ref_name in (
            ("ceiling_ratio", ceilings[0] if ceilings else None),
            ("ratio_to_mpc_adaptive", "mpc_adaptive"),
        ):
            ref = by.get((ref_name, r["scenario"])) if ref_name else None
            if ref is None:
                r[key] = None
                continue
            a, b = r["metrics"].get("itae", math.nan), ref["metrics"].get("itae", math.nan)
            r[key] = float(a / b) if np.isfinite(a) and np.isfinite(b) and b > 0 else None


def run(entries: list[Entry], out: str | Path, *args: Any, **kwargs: Any) -> dict[str, Any]:
    """Run ``entries`` through the scenarios and write the report into ``out``; see :func:`_run` for the arguments.

    The files are written into a temporary folder inside ``out`` and moved into place only when all of
    them are written (:func:`report.write.staged`): a failure leaves the old report untouched. A
    destination that cannot be written is a ``ReportError`` before any row is computed.

    Torch runs single-threaded meanwhile (restored after): the policies see at most a few hundred
    observations per call, where one thread is fastest, and torch's default (one per core) spins
    against every other process on a shared machine (9x slower measured on a loaded 2-core box).
    """
    if not entries:
        raise ReportError("no controllers to report on")
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        with write.staged(Path(out)) as stage:
            return _run(entries, stage, *args, **kwargs)
    finally:
        torch.set_num_threads(threads)


def _run(
    entries: list[Entry],
    out: Path,
    n_plants: int = 100,
    grid: str = "full",
    command: str = "",
    n_load_plants: int | None = None,
    use_cache: bool = True,
    cache_dir: Path | None = None,
    agent_seeds: dict[str, dict[str, Any]] | None = None,
    title: str | None = None,
    scope: str = "",
    progress: Callable[[str], None] | None = None,
    jobs: int = 1,
    suites: list[str] | None = None,
) -> dict[str, Any]:
    """Run ``entries`` through the scenarios and write benchmark.json, benchmark.md and the figures into ``out``.

    Args:
        entries: the controllers (see :mod:`report.registry`).
        out: the folder the files are written into (:func:`run` passes its staging folder).
        n_plants: plants of ``heldout``.
        grid: the robustness grid, "full" (6 x 6) or "small" (3 x 3).
        command: the command line recorded in the report.
        n_load_plants: plants of ``load`` (default 50; 0 leaves the scenario out).
        use_cache: read and write cached rows of slow controllers (:mod:`report.cache`).
        cache_dir: where (default :func:`default_cache_dir`).
        agent_seeds: per agent set, the seeds used and those its manifest lists.
        title: the report's title (default: from the entries).
        scope: one sentence on what the report holds (e.g. "one trained agent against the baselines").
        progress: called with a line per finished controller.
        jobs: worker processes that compute the rows (forked; the numbers do not depend on it).
        suites: only these suites (None: every one).

    Returns:
        The report dict (the contents of benchmark.json).
    """
    if not entries:
        raise ReportError("no controllers to report on")
    t_start = time.time()
    cdir = (cache_dir or default_cache_dir()) if use_cache else None
    # probed (a one-line warning if it cannot be written) only when a row would be cached
    cache = Cache(cdir) if cdir is not None and any(e.cached for e in entries) else None
    scenarios = build_suites(_sizes(n_plants, n_load_plants))
    if suites is not None:
        scenarios = {k: v for k, v in scenarios.items() if k in suites}
    pumps, betas = GRIDS[grid]
    grid_sc = grid_suite(grid)
    tasks = [(e, seed, sc) for e in entries for sc in _scenarios_of(e, scenarios) for seed in e.seeds]
    tasks += [(e, seed, grid_sc) for e in entries if e.in_grid for seed in e.seeds]
    done, worker_s = _prefetch(tasks, cache, jobs)

    def rows(e: Entry, seed: int, sc: Suite) -> tuple[list[dict[str, float]], Series]:
        hit = done.get((e.name, seed, sc.name))
        return hit if hit is not None else _rows(e, seed, sc, None, cache)

    wall: dict[str, float] = {"rows": round(time.time() - t_start, 1)} if done else {}
    results: list[dict[str, Any]] = []
    quick: list[dict[str, Any]] = []  # the same rows on each suite's first QUICK_EPISODES (the benchmark's quick)
    traces: dict[str, dict[str, Series]] = {}
    for e in entries:
        t0 = time.time()
        for sc in _scenarios_of(e, scenarios):
            per_seed = []
            for k, seed in enumerate(e.seeds):
                ms, first = rows(e, seed, sc)
                per_seed.append(ms)
                if k == 0 and sc.name not in ("heldout", "load"):
                    traces.setdefault(sc.name, {})[e.name] = first
            results.append({"controller": e.name, "family": e.family, "scenario": sc.name, **aggregate(per_seed)})
            head = aggregate([ms[:QUICK_EPISODES] for ms in per_seed])
            quick.append({"controller": e.name, "family": e.family, "scenario": sc.name, **head})
        # with --jobs, the rows were computed by the workers: their seconds on this entry's rows, summed
        wall[e.name] = round(time.time() - t0 + worker_s.get(e.name, 0.0), 1)
        if progress is not None:
            progress(f"{e.name}: {wall[e.name]:.1f} s")
    _add_ratios(results)

    # robustness map: the nominal step over pump speed x bulk modulus
    t0 = time.time()
    rob: dict[str, Any] = {
        "pump_speed": list(pumps),
        "bulk_modulus": list(betas),
        "itae": {},
        "overshoot_pct": {},
        "summary": {},
    }
    inside = np.array([[in_training_box(p, b) for b in betas] for p in pumps])
    for e in entries:
        if not e.in_grid:
            continue
        mats, overs = [], []
        for seed in e.seeds:
            ms, _ = rows(e, seed, grid_sc)
            mats.append(np.array([m["itae"] for m in ms]).reshape(len(pumps), len(betas)))
            overs.append(np.array([m["overshoot_pct"] for m in ms]).reshape(len(pumps), len(betas)))
        itae = np.mean(mats, axis=0)
        rob["itae"][e.name] = itae.tolist()
        rob["overshoot_pct"][e.name] = np.mean(overs, axis=0).tolist()
        rob["summary"][e.name] = {
            "inside": float(itae[inside].mean()) if inside.any() else math.nan,
            "outside": float(itae[~inside].mean()) if (~inside).any() else math.nan,
            "worst": float(itae.max()),
        }
    wall["robustness"] = round(time.time() - t0, 1)

    curves = learning_curves([e for e in entries if e.family in ("rl", "hybrid")])
    checks = V.check(results)
    lines = [*V.verdict_table(checks), "", *V.effort_lines(results), *V.ceiling_lines(results)]
    goal = {"targets": checks, "all_met": all(c["met"] for c in checks)}
    wall["total"] = round(time.time() - t_start, 1)

    task = {k: v for k, v in dataclasses.asdict(TaskConfig()).items() if k != "params"}
    agents_info: dict[str, list[str]] = {}
    training: dict[str, Any] = {}
    for e in entries:
        if not e.paths:
            continue
        agents_info[e.name] = [_rel(p) for p in e.paths]
        run_file = Path(e.paths[0]).parent / "run.json"
        if run_file.is_file():
            run_info = json.loads(run_file.read_text())
            cfg = run_info.get("config", {})
            training[e.name] = {
                "env_kwargs": cfg.get("env_kwargs"),
                "itae_weight": cfg.get("itae_weight"),
                "num_timesteps": run_info.get("num_timesteps"),
                "residual": run_info.get("residual"),
                **({"trim": "baselines.trim.StictionTrim (added after training)"} if e.trim else {}),
            }
    families = {f: [e.name for e in entries if e.family == f] for f in FAMILIES}
    report = {
        "title": title or write.title_for(families),
        "scope": scope,
        "command": command or "python -m report",
        "generated_utc": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()),
        "env": {"id": ENV_ID, "task_defaults": task},
        "scenarios": {
            n: {
                "description": s.description,
                "n_episodes": len(s.episodes),
                "env_kwargs": s.env_kwargs,
                "seeds": s.seeds[:5] + (["..."] if len(s.seeds) > 5 else []),
                "plants": [
                    {
                        k: v
                        for k, v in ep.items()
                        if k in ("pump_speed", "bulk_modulus", "reference") and not callable(v)
                    }
                    for ep in s.episodes
                ],
            }
            for n, s in scenarios.items()
        },
        "nominal_reference": NOMINAL_REFERENCE,
        "heldout_seed": HELDOUT_SEED,
        "load_seed": LOAD_SEED,
        "families": families,
        "controllers": {
            e.name: {"family": e.family, "description": e.description, "seeds": list(e.seeds)} for e in entries
        },
        "agents": agents_info,
        "agent_seeds": agent_seeds or {},
        "agent_training": training,
        "results": results,
        "quick_results": quick,
        "robustness": rob,
        "learning_curves": curves,
        "verdict": lines,
        "goal": goal,
        "cache": {"used": cdir is not None, "dir": str(cdir) if cdir is not None else None},
        "versions": versions(),
        "wall_time_s": wall,
    }
    (out / "benchmark.json").write_text(json.dumps(report, indent=1, default=_json_default) + "\n")
    write.plot_traces(traces, {e.name: e.family for e in entries}, out / "traces.png")
    write.plot_robustness(rob, out / "robustness.png", {e.name: e.family for e in entries})
    if curves:
        write.plot_learning_curves(curves, out / "learning_curves.png")
    write.write_markdown(report, out)
    return report


def baseline_entries(names: list[str] | None = None) -> list[Entry]:
    """The registered controllers (open loop, PIDs, MPCs), or only ``names``; an unknown name raises ``ReportError``."""
    if names is None:
        return list(REGISTRY.values())
    unknown = sorted(set(names) - set(REGISTRY))
    if unknown:
        raise ReportError(f"unknown baseline(s) {unknown}; registered: {sorted(REGISTRY)}")
    return [REGISTRY[n] for n in names]


def report_for_agent(run_dir: str | Path, out_dir: str | Path, n_plants: int = 100, **kwargs: Any) -> dict[str, Any]:
    """The report of ONE trained agent against the baselines (what ``train.py`` writes after training).

    The agent is labelled by what it is (``ppo``, ``sac``, ``ppo_residual``, ... from its model
    file and ``run.json``); the other rows are the registered baselines (PIDs, and the MPCs when
    registered); no shipped agent is included.

    Args:
        run_dir: the agent's run folder or model ``.zip``.
        out_dir: where benchmark.{md,json} and the figures go.
        n_plants: plants of ``heldout``.
        **kwargs: passed to :func:`run` (``grid``, ``n_load_plants``, ``command``, ...); ``baselines``
            (a list of registered names) limits the baselines.

    Raises:
        ReportError: the agent cannot be loaded (missing statistics, unreadable model, ...).
    """
    baselines = kwargs.pop("baselines", None)
    agent = agent_entry([str(run_dir)])
    kwargs.setdefault("command", f"report_for_agent({_rel(run_dir)!r})")
    return run(
        [*baseline_entries(baselines), agent],
        Path(out_dir),
        n_plants=n_plants,
        title=f"HydroSpeed: the trained {agent.name} agent ({_rel(run_dir)}) against the baselines",
        scope=f"This report shows one trained agent, `{agent.name}` from `{_rel(agent.paths[0])}`, against the "
        "registered baselines; no shipped agent is included.",
        **kwargs,
    )

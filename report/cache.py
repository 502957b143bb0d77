"""Cached report rows as JSON text: one file per (controller, seed, scenario), readable in a diff.

A slow controller's rows (``Entry.cached``: the MPC) are stored so that a fresh clone's report reuses
them and a reviewer sees every number that changed. One entry is one file::

    {
     "key": {"controller": "mpc_adaptive", "seed": 0, "scenario": "nominal", "scenario_digest": "...",
             "code": {"plant": "...", "controller": "...", "scoring": "..."},
             "versions": {"numpy": "...", "numba": "...", "hydro_gym": "..."}, "format": 3},
     "metrics": [
      {"itae": 0.032941808329587034, ...},        one line per episode
     ],
     "first_episode": {
      "time": [0.0, 0.005, ...],                  one line per signal (float64)
     }
    }

named ``<controller>.<scenario>.seed<seed>.<sha256 of the key parts>.json``. Floats are written by
``repr`` (shortest round trip), so a read gives back the computed values bit for bit; NaN is
Python's ``NaN`` token, as in ``benchmark.json``.

What a read checks, and what it cannot:

* the file parses as JSON of that shape, with numbers where numbers belong (no pickle, no code:
  a read never runs anything);
* its key parts equal the ones the report asks for (the code, the scenario, the versions), so an
  entry renamed or edited to pose as another is recomputed;
* it holds one metrics row per episode of the scenario (an empty list or a missing episode is
  recomputed);
* the first episode's metrics equal the score of its stored series (the caller's ``check``).

An entry that fails any of these is recomputed with a one-line note and never published. A number
edited consistently under a correct key (an episode other than the first, or the first with its
series) passes every read check: only recomputing it (``python -m report --verify-cache``) finds it.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import os
import re
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["Cache", "entry_name", "encode", "decode"]

log = logging.getLogger("report")
Series = dict[str, np.ndarray]
Rows = tuple[list[dict[str, float]], Series]
_NAME_PART = re.compile(r"[A-Za-z0-9_-]+")


def digest(key: dict[str, Any]) -> str:
    """SHA-256 of the key parts as canonical JSON (sorted keys, no spaces)."""
    return hashlib.sha256(json.dumps(key, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def entry_name(key: dict[str, Any]) -> str:
    """``<controller>.<scenario>.seed<seed>.<digest>.json``: readable in a listing, unique by the digest."""
    controller, scenario, seed = str(key["controller"]), str(key["scenario"]), int(key["seed"])
    for part in (controller, scenario):
        if not _NAME_PART.fullmatch(part):
            raise ValueError(f"cache key part {part!r} is not a file-name word ([A-Za-z0-9_-]+)")
    return f"{controller}.{scenario}.seed{seed}.{digest(key)}.json"


def encode(key: dict[str, Any], metrics: list[dict[str, float]], first: Series) -> str:
    """The entry's text: the key parts, one line per episode's metrics, one line per signal of the first.

    Metrics and signals keep their order, so a read gives back the very dicts that were written.
    """
    lines = ["{", ' "key": ' + json.dumps(key, sort_keys=True) + ",", ' "metrics": [']
    lines += [
        "  " + json.dumps({k: float(v) for k, v in m.items()}) + ("," if i < len(metrics) - 1 else "")
        for i, m in enumerate(metrics)
    ]
    lines += [" ],", ' "first_episode": {']
    names = list(first)
    for i, name in enumerate(names):
        v = np.asarray(first[name])
        if v.ndim != 1:
            raise ValueError(f"series {name!r} has shape {v.shape}; a cache entry stores 1-D signals")
        values = json.dumps([float(x) for x in v.astype(np.float64)])
        lines.append(f"  {json.dumps(name)}: {values}" + ("," if i < len(names) - 1 else ""))
    lines += [" }", "}", ""]
    return "\n".join(lines)


def _is_number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def decode(text: str, key: dict[str, Any], n_episodes: int) -> Rows:
    """The rows of an entry's text, or ``ValueError`` saying what is wrong (shape, key parts, episodes)."""
    try:
        d = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"does not parse ({exc.msg} at line {exc.lineno})") from None
    if not isinstance(d, dict) or set(d) != {"key", "metrics", "first_episode"}:
        raise ValueError("is not a cache entry (want the fields key, metrics, first_episode)")
    if d["key"] != key:
        stored = d["key"] if isinstance(d["key"], dict) else {}
        diff = sorted(k for k in set(key) | set(stored) if stored.get(k) != key.get(k))
        raise ValueError(f"has key parts that differ from its name ({', '.join(diff)})")
    ms = d["metrics"]
    if not isinstance(ms, list) or len(ms) != n_episodes:
        got = len(ms) if isinstance(ms, list) else type(ms).__name__
        raise ValueError(f"holds {got} episode(s) of metrics; the scenario has {n_episodes}")
    for i, m in enumerate(ms):
        if not isinstance(m, dict) or not m or not all(isinstance(k, str) and _is_number(v) for k, v in m.items()):
            raise ValueError(f"episode {i}'s metrics are not a non-empty map of names to numbers")
    first = d["first_episode"]
    if not isinstance(first, dict) or not first:
        raise ValueError("has no first-episode series")
    series: Series = {}
    for name, values in first.items():
        if not isinstance(values, list) or not values or not all(_is_number(x) for x in values):
            raise ValueError(f"series {name!r} is not a non-empty list of numbers")
        series[name] = np.array(values, dtype=np.float64)
    return [{k: float(v) for k, v in m.items()} for m in ms], series


def same_metrics(a: dict[str, float], b: dict[str, float], skip: tuple[str, ...] = ()) -> str | None:
    """``None`` if ``a`` and ``b`` hold the same names and bit-equal values (NaN equals NaN), else the first
    difference, e.g. ``itae 0.0329 != 0.00123``; names in ``skip`` are not compared."""
    ka, kb = set(a) - set(skip), set(b) - set(skip)
    if ka != kb:
        return f"metric names differ ({', '.join(sorted(ka ^ kb))})"
    for k in sorted(ka):
        x, y = a[k], b[k]
        if not (x == y or (math.isnan(x) and math.isnan(y))):
            return f"{k} {x!r} != {y!r}"
    return None


class Cache:
    """A folder of cache entries: read with every check above, written atomically (temp file, rename).

    A folder that cannot be created or written is reported once (a one-line warning) and then only
    read: the report still runs, computing what it cannot find, and keeps its rows in memory.
    """

    def __init__(self, folder: Path, write: bool = True) -> None:
        self.folder = Path(folder)
        self.writable = write and self._probe()

    def _probe(self) -> bool:
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(prefix=".probe-", dir=self.folder)
            os.close(fd)
            os.unlink(tmp)
        except OSError as exc:
            self._warn(exc)
            return False
        return True

    def _warn(self, exc: OSError) -> None:
        log.warning(
            f"report: warning: cache folder {self.folder} is not writable ({exc.strerror or exc}): "
            "computed rows are not cached"
        )

    def path(self, key: dict[str, Any]) -> Path:
        """Where the entry of ``key`` lives."""
        return self.folder / entry_name(key)

    def read(
        self, key: dict[str, Any], n_episodes: int, check: Callable[[Series], dict[str, float]] | None = None
    ) -> Rows | None:
        """The rows of ``key``, or ``None`` (missing, or invalid: then a one-line note says why).

        ``check`` scores the stored first episode; its metrics must equal the stored first row.
        """
        reason = self.problem(key, n_episodes, check)
        if isinstance(reason, str):
            log.warning(f"report: note: cache entry {self.path(key).name} {reason}: recomputed")
            return None
        return reason

    def problem(
        self, key: dict[str, Any], n_episodes: int, check: Callable[[Series], dict[str, float]] | None = None
    ) -> Rows | str | None:
        """The rows of ``key``; ``None`` if there is no entry; a string saying what is wrong with it."""
        path = self.path(key)
        try:
            raw = path.read_bytes()
        except (FileNotFoundError, NotADirectoryError):  # no entry, or no cache folder at all
            return None
        except OSError as exc:
            return f"cannot be read ({exc.strerror or exc})"
        try:
            rows = decode(raw.decode("utf-8"), key, n_episodes)
        except UnicodeDecodeError:
            return "does not parse (not UTF-8 text)"
        except ValueError as exc:
            return str(exc)
        if check is not None:
            try:
                scored = check(rows[1])
            except Exception as exc:  # a signal missing or of the wrong length: the series is not an episode
                return f"has a first-episode series that cannot be scored ({type(exc).__name__}: {exc})"
            diff = same_metrics(scored, rows[0][0])
            if diff is not None:
                return f"has first-episode metrics that differ from the score of its series ({diff})"
        return rows

    def write(self, key: dict[str, Any], metrics: list[dict[str, float]], first: Series) -> None:
        """Store the rows of ``key`` (temp file in the folder, then rename); a failure warns once and stops writing."""
        if not self.writable:
            return
        text = encode(key, metrics, first)
        path = self.path(key)
        tmp = None
        try:
            fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=self.folder)
            with os.fdopen(fd, "w", encoding="utf-8") as fh:
                fh.write(text)
            os.replace(tmp, path)
        except OSError as exc:
            if tmp is not None:
                Path(tmp).unlink(missing_ok=True)
            self.writable = False
            self._warn(exc)

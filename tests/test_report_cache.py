"""The report's cache of slow rows (report.cache): crafted entries in temporary cache folders.

What each check catches, honestly:

* a pickle (with a payload) at an entry's name, an entry cut short, an empty metrics list, a missing
  episode, a non-number, a series that cannot be scored: caught on read (it does not parse or lacks
  rows), recomputed with a one-line note; nothing in it runs;
* key parts edited (another version, another controller's entry renamed): caught on read (the key
  parts differ from the name), recomputed;
* the first episode's metrics edited: caught on read (they differ from the score of the stored series);
* another episode's metrics edited, under a correct key: a read cannot tell; the edited number is
  used, and only ``verify_cache`` (``python -m report --verify-cache``), which recomputes, finds it.

The MPC itself is slow; the cached controller here is the tuned PID declared ``cached``.
"""

from __future__ import annotations

import ast
import dataclasses
import json
import logging
import os
import pickle
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from hydro_gym.benchmark.suites import DEFAULT_SIZES, build_suites
from report import cache as C
from report import run as R
from report.__main__ import main
from report.registry import REGISTRY

SLOW = dataclasses.replace(REGISTRY["tuned_pid_robust"], name="slow_pid", family="mpc", cached=True, in_grid=False)
HELDOUT = build_suites({"heldout": 2, "load": 0})["heldout"]  # two plants: an episode besides the first


class Payload:
    """Unpickling it creates the folder ``marker``: proof that a read ran code."""

    def __init__(self, marker: Path) -> None:
        self.marker = str(marker)

    def __reduce__(self) -> tuple[object, tuple[str]]:
        return (os.mkdir, (self.marker,))


@pytest.fixture
def rollouts(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """The scenarios rolled out (a cache hit rolls out nothing)."""
    seen: list[str] = []
    real = R.run_suite

    def counted(controller: object, scenario: object, *args: object) -> object:
        seen.append(scenario.name)  # type: ignore[attr-defined]
        return real(controller, scenario, *args)  # type: ignore[arg-type]

    monkeypatch.setattr(R, "run_suite", counted)
    return seen


def _entry(folder: Path) -> tuple[Path, dict]:
    """A valid entry of SLOW on HELDOUT in ``folder``: its path and its parsed text."""
    R._rows(SLOW, 0, HELDOUT, None, folder)
    path = C.Cache(folder).path(R.cache_key(SLOW, 0, HELDOUT))
    return path, json.loads(path.read_text())


def _untimed(ms: list[dict]) -> str:
    """The rows as JSON without the controller's wall time (it differs between two computations)."""
    return json.dumps([{k: v for k, v in m.items() if k not in R.TIMING} for m in ms])


def _notes(caplog: pytest.LogCaptureFixture) -> list[str]:
    return [r.getMessage() for r in caplog.records if r.name == "report"]


def test_an_entry_is_text_that_reads_back_bit_for_bit(tmp_path: Path) -> None:
    ms, first = R._rows(SLOW, 0, HELDOUT, None, tmp_path)
    (path,) = tmp_path.iterdir()
    key = R.cache_key(SLOW, 0, HELDOUT)
    assert path.name == f"slow_pid.heldout.seed0.{C.digest(key)}.json"
    text = path.read_text()
    assert text.count("\n") == 3 + len(ms) + 2 + len(first) + 2  # a line per episode and per signal
    assert json.loads(text)["key"] == key
    assert set(key["versions"]) == {"numpy", "numba", "hydro_gym"} and set(key["code"]) == {
        "plant",
        "controller",
        "scoring",
    }
    ms2, first2 = C.Cache(tmp_path).read(key, 2, lambda s: R.score(s, HELDOUT, 0))  # type: ignore[misc]
    assert json.dumps(ms2) == json.dumps(ms)  # same names, order and values (NaN included)
    assert list(first2) == list(first)
    for k in first:
        assert first2[k].dtype == np.float64 and np.array_equal(first2[k], first[k], equal_nan=True), k
    # the key holds what the brief keys on: another numpy or numba is another entry
    installed = R.versions()
    with pytest.MonkeyPatch.context() as m:
        m.setattr(R, "versions", lambda: {**installed, "numba": "0.0"})
        assert C.entry_name(R.cache_key(SLOW, 0, HELDOUT)) != path.name


def test_report_imports_no_unpickler() -> None:
    unsafe = {"pickle", "cloudpickle", "dill", "joblib", "shelve", "marshal"}
    for f in sorted(Path(R.__file__).parent.glob("*.py")):
        for node in ast.walk(ast.parse(f.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else []
            if isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            assert not {n.split(".")[0] for n in names} & unsafe, f"{f.name} imports {names}"


def test_a_pickle_in_the_cache_never_runs(
    tmp_path: Path, rollouts: list[str], caplog: pytest.LogCaptureFixture
) -> None:
    marker = tmp_path / "payload_ran"
    pickle.loads(pickle.dumps(Payload(tmp_path / "probe")))
    assert (tmp_path / "probe").is_dir()  # the payload is live: unpickling it would leave the marker
    folder = tmp_path / "cache"
    folder.mkdir()
    blob = pickle.dumps(Payload(marker))
    name = C.entry_name(R.cache_key(SLOW, 0, HELDOUT))
    (folder / name).write_bytes(blob)  # at the entry's own name
    (folder / (name[: -len(".json")] + ".pkl")).write_bytes(blob)  # and as the old cache named its files
    (folder / f"{C.digest(R.cache_key(SLOW, 0, HELDOUT))}.pkl").write_bytes(blob)
    with caplog.at_level(logging.WARNING, logger="report"):
        ms, _ = R._rows(SLOW, 0, HELDOUT, None, folder)
    assert not marker.exists()
    assert rollouts == ["heldout"]  # recomputed
    (note,) = _notes(caplog)
    assert note == f"report: note: cache entry {name} does not parse (not UTF-8 text): recomputed"
    # the bad entry is replaced by the computed rows; the stray pickles are never opened
    assert json.dumps(json.loads((folder / name).read_text())["metrics"]) == json.dumps(ms)
    R._rows(SLOW, 0, HELDOUT, None, folder)
    assert rollouts == ["heldout"] and not marker.exists()


def _truncated(text: str, d: dict) -> str:
    return text[: len(text) // 2]


def _empty_metrics(text: str, d: dict) -> str:
    return json.dumps({**d, "metrics": []})


def _missing_episode(text: str, d: dict) -> str:
    return json.dumps({**d, "metrics": d["metrics"][:1]})


def _string_number(text: str, d: dict) -> str:
    return json.dumps({**d, "metrics": [{**d["metrics"][0], "itae": "0.00123"}, d["metrics"][1]]})


def _no_speed(text: str, d: dict) -> str:
    first = {k: v for k, v in d["first_episode"].items() if k != "motor_speed"}
    return json.dumps({**d, "first_episode": first})


def _other_version(text: str, d: dict) -> str:
    return json.dumps({**d, "key": {**d["key"], "versions": {**d["key"]["versions"], "numpy": "1.0.0"}}})


def _first_itae(text: str, d: dict) -> str:
    return json.dumps({**d, "metrics": [{**d["metrics"][0], "itae": 0.00123, "overshoot_pct": 0.0}, d["metrics"][1]]})


@pytest.mark.parametrize(
    ("edit", "reason"),
    [
        (lambda t, d: "", "does not parse (Expecting value at line 1)"),
        (_truncated, "does not parse"),
        (_empty_metrics, "holds 0 episode(s) of metrics; the scenario has 2"),
        (_missing_episode, "holds 1 episode(s) of metrics; the scenario has 2"),
        (_string_number, "episode 0's metrics are not a non-empty map of names to numbers"),
        (_no_speed, "has a first-episode series that cannot be scored (KeyError: 'motor_speed')"),
        (_other_version, "has key parts that differ from its name (versions)"),
        (_first_itae, "has first-episode metrics that differ from the score of its series (itae "),
    ],
    ids=["empty_file", "truncated", "empty_metrics", "missing_episode", "string", "no_speed", "version", "itae"],
)
def test_a_bad_entry_is_recomputed_with_a_note(
    tmp_path: Path, rollouts: list[str], caplog: pytest.LogCaptureFixture, edit: object, reason: str
) -> None:
    path, d = _entry(tmp_path)
    good = _untimed(d["metrics"])
    path.write_text(edit(path.read_text(), d))  # type: ignore[operator]
    rollouts.clear()
    with caplog.at_level(logging.WARNING, logger="report"):
        ms, _ = R._rows(SLOW, 0, HELDOUT, None, tmp_path)
    assert rollouts == ["heldout"]  # recomputed, not published
    assert _untimed(ms) == good
    (note,) = _notes(caplog)
    assert note.startswith(f"report: note: cache entry {path.name} {reason}") and note.endswith(": recomputed")
    assert "\n" not in note
    assert _untimed(json.loads(path.read_text())["metrics"]) == good  # the entry is whole again
    # and verify_cache names a bad entry too (it reads as the report does)
    path.write_text(edit(path.read_text(), d))  # type: ignore[operator]
    with pytest.raises(R.CacheMismatch, match=re.escape(f"cache entry {path} {reason[:20]}")):
        R.verify_cache([SLOW], 1, tmp_path, n_plants=2, grid="small", n_load_plants=0)


def test_another_controllers_entry_under_this_name_is_recomputed(
    tmp_path: Path, rollouts: list[str], caplog: pytest.LogCaptureFixture
) -> None:
    other = dataclasses.replace(SLOW, name="other_pid")
    R._rows(other, 0, HELDOUT, None, tmp_path)
    (theirs,) = tmp_path.iterdir()
    mine = C.Cache(tmp_path).path(R.cache_key(SLOW, 0, HELDOUT))
    shutil.copy(theirs, mine)
    rollouts.clear()
    with caplog.at_level(logging.WARNING, logger="report"):
        R._rows(SLOW, 0, HELDOUT, None, tmp_path)
    assert rollouts == ["heldout"]
    assert "key parts that differ from its name (controller)" in _notes(caplog)[0]


def _edit_second_episode(path: Path) -> None:
    d = json.loads(path.read_text())
    d["metrics"][1] = {**d["metrics"][1], "itae": 0.00123, "overshoot_pct": 0.0}
    path.write_text(json.dumps(d))


def test_an_edit_under_a_correct_key_is_found_only_by_verify(tmp_path: Path, rollouts: list[str]) -> None:
    path, d = _entry(tmp_path)
    assert R.verify_cache([SLOW], 1, tmp_path, n_plants=2, grid="small", n_load_plants=0).startswith(
        f"cache verified: 1 row(s) recomputed and equal ({path.name}); 1 of 14 row(s) cached"
    )
    _edit_second_episode(path)
    rollouts.clear()
    ms, _ = R._rows(SLOW, 0, HELDOUT, None, tmp_path)
    assert rollouts == [] and ms[1]["itae"] == 0.00123  # what a read cannot see: the reason verify exists
    with pytest.raises(R.CacheMismatch) as err:
        R.verify_cache([SLOW], 1, tmp_path, n_plants=2, grid="small", n_load_plants=0)
    assert str(err.value) == (
        f"cache entry {path}: episode 1: cached itae 0.00123 != {d['metrics'][1]['itae']!r} recomputed"
    )


def test_verify_takes_the_cheapest_rows_and_compares_the_series(tmp_path: Path, rollouts: list[str]) -> None:
    scenarios = build_suites({"heldout": 2, "load": 0})
    for name in ("heldout", "nominal", "reversal"):
        R._rows(SLOW, 0, scenarios[name], None, tmp_path)
    (tmp_path / f"slow_pid.nominal.seed0.{'0' * 64}.json").write_text("stale")  # of another code: not read
    rollouts.clear()
    line = R.verify_cache([SLOW], 2, tmp_path, n_plants=2, grid="small", n_load_plants=0)
    # one-episode scenarios before the two plants, equal costs by file name
    assert rollouts == ["nominal", "reversal"] and "3 of 14 row(s) cached" in line
    assert line.endswith("; 1 other entry in the folder, for no row asked")
    # a series edited with its first-episode metrics rescored passes a read; the recomputation finds it
    path = C.Cache(tmp_path).path(R.cache_key(SLOW, 0, scenarios["nominal"]))
    original = path.read_text()
    for signal, delta, found in (
        ("motor_speed", 1e-9, "episode 0: cached "),
        ("reward", 1.0, "the first episode's 'reward'"),
    ):
        # the reward is read by no metric: every metric agrees and only the series comparison finds it
        d = json.loads(original)
        d["first_episode"][signal][-1] += delta
        d["metrics"][0] = R.score({k: np.array(v) for k, v in d["first_episode"].items()}, scenarios["nominal"], 0)
        path.write_text(json.dumps(d))
        assert C.Cache(tmp_path).read(
            R.cache_key(SLOW, 0, scenarios["nominal"]), 1, lambda s: R.score(s, scenarios["nominal"], 0)
        )
        with pytest.raises(R.CacheMismatch, match=r"nominal\.seed0\.[0-9a-f]{64}\.json: " + re.escape(found)):
            R.verify_cache([SLOW], 1, tmp_path, n_plants=2, grid="small", n_load_plants=0)
    with pytest.raises(R.CacheMismatch, match=r"no cached row in .* matches the current code and versions \(14 row"):
        R.verify_cache([SLOW], 1, tmp_path / "empty", n_plants=2, grid="small", n_load_plants=0)


def test_verify_on_the_command_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    for name in [n for n in REGISTRY if REGISTRY[n].cached]:
        monkeypatch.delitem(REGISTRY, name)
    monkeypatch.setitem(REGISTRY, "slow_pid", SLOW)
    monkeypatch.setenv("HYDRO_GYM_REPORT_CACHE", str(tmp_path))
    path, _ = _entry(tmp_path)
    argv = ["--verify-cache", "--n-plants", "2", "--n-load-plants", "0", "--grid", "small"]
    assert main(argv) == 0
    assert capsys.readouterr().out.startswith("cache verified: 1 row(s) recomputed and equal (slow_pid.heldout")
    _edit_second_episode(path)
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert err.startswith(f"report: error: cache entry {path}: episode 1: cached itae 0.00123") and err.count("\n") == 1
    assert main(["--verify-cache", "0"]) == 2


def test_a_cache_folder_that_cannot_be_written(
    tmp_path: Path, rollouts: list[str], caplog: pytest.LogCaptureFixture, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Not creatable (its parent is a file: refused even to root), or failing on a write after a row is computed:
    one warning, the rows computed and returned, the report goes on."""
    (tmp_path / "file").write_text("")
    with caplog.at_level(logging.WARNING, logger="report"):
        cache = C.Cache(tmp_path / "file" / "cache")
        ms, _ = R._rows(SLOW, 0, HELDOUT, None, cache)
        R._rows(SLOW, 1, HELDOUT, None, cache)
    assert len(ms) == 2 and rollouts == ["heldout", "heldout"]
    (note,) = _notes(caplog)
    assert note.startswith(f"report: warning: cache folder {tmp_path / 'file' / 'cache'} is not writable (")
    assert note.endswith("): computed rows are not cached")
    caplog.clear()

    def full(*args: object) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(C.os, "replace", full)
    with caplog.at_level(logging.WARNING, logger="report"):
        cache = C.Cache(tmp_path / "cache")  # writable when probed
        assert cache.writable
        R._rows(SLOW, 0, HELDOUT, None, cache)
        R._rows(SLOW, 1, HELDOUT, None, cache)
    assert len(_notes(caplog)) == 1 and "(No space left on device)" in _notes(caplog)[0]
    assert list((tmp_path / "cache").iterdir()) == []  # no temp file left behind


def test_a_report_publishes_no_bad_entry_and_survives_a_read_only_cache(tmp_path: Path) -> None:
    """End to end, with an edited first episode in the cache (recomputed), then with a cache that cannot be written."""
    path, d = _entry(tmp_path / "cache")
    fresh = R.aggregate([R._compute(SLOW, 0, HELDOUT, None)[0]])["metrics"]["itae"]
    path.write_text(_first_itae(path.read_text(), d))
    rep = R.run([SLOW], tmp_path / "out", n_plants=2, n_load_plants=0, grid="small", cache_dir=tmp_path / "cache")
    row = next(r for r in rep["results"] if r["scenario"] == "heldout")
    assert row["metrics"]["itae"] == fresh and row["n"] == 2
    published = json.loads((tmp_path / "out" / "benchmark.json").read_text())
    assert next(r for r in published["results"] if r["scenario"] == "heldout")["metrics"]["itae"] == fresh
    (tmp_path / "file").write_text("")
    rep = R.run([SLOW], tmp_path / "out2", n_plants=2, n_load_plants=0, grid="small", cache_dir=tmp_path / "file" / "c")
    assert (tmp_path / "out2" / "benchmark.md").is_file() and rep["cache"]["used"]


def _committed_cache_is_current() -> None:
    """Skip (with the reason in pytest's summary) while the committed MPC rows are of other code or versions:
    ``python -m report --verify-cache`` fails then, and ``python -m report`` recomputes them."""
    nominal = build_suites({"heldout": 100, "load": DEFAULT_SIZES["load"]})["nominal"]
    if not C.Cache(R.default_cache_dir(), write=False).path(R.cache_key(REGISTRY["mpc_nominal"], 0, nominal)).is_file():
        pytest.skip("reports/cache holds no entry for the current code and versions: run python -m report")


@pytest.mark.slow
def test_verify_a_copy_of_the_committed_cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The committed MPC rows: the cheapest verifies (as CI runs it), and fails once its ITAE is edited."""
    _committed_cache_is_current()
    copy = tmp_path / "cache"
    shutil.copytree(R.default_cache_dir(), copy)
    entries = [e for e in REGISTRY.values() if e.cached]
    line = R.verify_cache(entries, 1, copy)
    (name,) = re.findall(r"\(([\w.]+\.json)\)", line)
    path = copy / name
    d = json.loads(path.read_text())
    d["metrics"][0]["itae"] *= 1.0 + 1e-12
    path.write_text(json.dumps(d))
    with pytest.raises(R.CacheMismatch, match=re.escape(f"cache entry {path} has first-episode metrics that differ")):
        R.verify_cache(entries, 1, copy)


@pytest.mark.slow
def test_the_edited_mpc_entry_is_not_published(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The reproduction: mpc_nominal's nominal ITAE 0.0329 edited to 0.00123 and its overshoot to 0 in a copy of
    the committed cache; the report recomputes that row (the first episode rescored differs) and publishes 0.0329."""
    _committed_cache_is_current()
    copy = tmp_path / "cache"
    shutil.copytree(R.default_cache_dir(), copy)
    (path,) = copy.glob("mpc_nominal.nominal.seed0.*.json")
    d = json.loads(path.read_text())
    true_itae = d["metrics"][0]["itae"]
    assert true_itae != 0.00123  # 0.0329 when this was written
    d["metrics"][0] = {**d["metrics"][0], "itae": 0.00123, "overshoot_pct": 0.0}
    path.write_text(json.dumps(d))
    monkeypatch.setenv("HYDRO_GYM_REPORT_CACHE", str(copy))
    assert main(["--controllers", "mpc_nominal", "--out", str(tmp_path / "out")]) == 0
    rep = json.loads((tmp_path / "out" / "benchmark.json").read_text())
    row = next(r for r in rep["results"] if r["controller"] == "mpc_nominal" and r["scenario"] == "nominal")
    assert row["metrics"]["itae"] == true_itae and row["metrics"]["overshoot_pct"] > 0.0
    assert "0.00123" not in (tmp_path / "out" / "benchmark.md").read_text()
    assert json.loads(path.read_text())["metrics"][0]["itae"] == true_itae  # the entry is whole again

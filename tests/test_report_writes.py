"""Report writes: all files or none (report.write.staged), a destination checked before any work, and a
partial report kept out of the committed reports/ unless asked."""

from __future__ import annotations

import collections
from pathlib import Path
from typing import Any

import pytest

import report.__main__ as M
from report import run as R
from report import write as W
from report.registry import REGISTRY, ReportError, read_manifest

PID = REGISTRY["tuned_pid_robust"]
SMALL = {"n_plants": 1, "n_load_plants": 0, "grid": "small", "use_cache": False}


def _old_report(out: Path) -> dict[str, bytes]:
    """A previous report in ``out`` (every output), a file of someone else's and a cache folder beside it."""
    out.mkdir()
    for name in W.OUTPUTS:
        (out / name).write_bytes(f"old {name}".encode())
    (out / "notes.txt").write_text("mine")
    (out / "cache").mkdir()
    (out / "cache" / "entry.json").write_text("{}")
    return _snapshot(out)


def _snapshot(out: Path) -> dict[str, bytes]:
    return {str(p.relative_to(out)): p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()}


def _no_work(*args: object, **kwargs: object) -> None:
    raise AssertionError("a row was computed")


def test_a_report_replaces_its_files_together_and_nothing_else(tmp_path: Path) -> None:
    out = tmp_path / "out"
    before = _old_report(out)
    R.run([PID], out, **SMALL)
    after = _snapshot(out)
    assert after["notes.txt"] == b"mine" and after["cache/entry.json"] == b"{}"  # not the report's: untouched
    for name in ("benchmark.json", "benchmark.md", "traces.png", "robustness.png"):
        assert after[name] != before[name], name
    assert "learning_curves.png" not in after  # no RL row: the old figure does not stay beside the new markdown
    assert [p.name for p in out.iterdir() if p.name.startswith(".")] == []  # the staging folder is gone


@pytest.mark.parametrize(
    ("target", "error"),
    [("write_markdown", RuntimeError("markdown writer failed")), ("plot_robustness", OSError(28, "No space left"))],
    ids=["md_writer_raises", "disk_full_at_a_figure"],
)
def test_a_failure_while_writing_leaves_the_old_report(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, target: str, error: Exception
) -> None:
    out = tmp_path / "out"
    before = _old_report(out)

    def fail(*args: object, **kwargs: object) -> None:
        raise error

    monkeypatch.setattr(W, target, fail)
    with pytest.raises(type(error)):
        R.run([PID], out, **SMALL)
    assert _snapshot(out) == before  # json, md and figures: all old
    assert [p.name for p in out.iterdir() if p.name.startswith(".")] == []


def test_a_failure_on_the_command_line_is_one_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    before = _old_report(out)

    def full(*args: object, **kwargs: object) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(W, "write_markdown", full)
    argv = ["--controllers", "tuned_pid_robust", "--n-plants", "1", "--n-load-plants", "0", "--grid", "small"]
    assert M.main([*argv, "--no-cache", "--out", str(out)]) == 2
    progress, err = capsys.readouterr().err.splitlines()
    assert progress.startswith("tuned_pid_robust: ")
    assert err == "report: error: [Errno 28] No space left on device (the report folder is unchanged)"
    assert _snapshot(out) == before


def test_a_destination_that_cannot_be_written_is_refused_before_any_work(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(R, "_rows", _no_work)
    (tmp_path / "file").write_text("")
    with pytest.raises(ReportError, match=r"^cannot write the report into .*file/out: Not a directory$"):
        R.run([PID], tmp_path / "file" / "out", **SMALL)
    # a read-only folder (simulated: as root a chmod does not stop a write)
    out = tmp_path / "ro"
    before = _old_report(out)

    def denied(*args: object, **kwargs: object) -> str:
        raise PermissionError(13, "Permission denied")

    with monkeypatch.context() as m:
        m.setattr(W.tempfile, "mkdtemp", denied)
        assert M.main(["--controllers", "tuned_pid_robust", "--out", str(out)]) == 2
    assert capsys.readouterr().err == f"report: error: cannot write the report into {out}: Permission denied\n"
    assert _snapshot(out) == before
    # too little space: refused as well, before the rollouts
    usage = collections.namedtuple("usage", "total used free")
    with monkeypatch.context() as m:
        m.setattr(W.shutil, "disk_usage", lambda p: usage(10**9, 10**9 - 2**20, 2**20))
        with pytest.raises(ReportError, match=r"1\.0 MiB free of the 16 MiB it needs"):
            R.run([PID], out, **SMALL)
    assert _snapshot(out) == before


@pytest.fixture
def calls(monkeypatch: pytest.MonkeyPatch) -> list[Path]:
    """The ``out`` of every report the command line starts (none runs); the shipped agents are not loaded."""
    outs: list[Path] = []

    def fake_run(entries: list, out: Path, **kwargs: Any) -> dict[str, Any]:
        outs.append(Path(out))
        return {"verdict": [], "wall_time_s": {"total": 0.0}}

    monkeypatch.setattr(M, "run", fake_run)
    monkeypatch.setattr(M, "manifest_entries", lambda names, **kw: ([], {}))
    return outs


@pytest.mark.parametrize(
    "argv",
    [
        ["--controllers", "tuned_pid_robust"],
        ["--n-plants", "5"],
        ["--n-load-plants", "0"],
        ["--grid", "small"],
        ["--ppo", "runs/mine"],
        ["--pretrained", "elsewhere"],
        ["--suites", "nominal", "heldout"],
    ],
    ids=["controllers", "plants", "load_plants", "grid", "own_agent", "other_agents", "suites"],
)
def test_a_partial_report_needs_an_out(
    argv: list[str], calls: list[Path], capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(M, "agent_entry", lambda *a, **k: None)
    assert M.main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("report: error: a partial report (--") and err.count("\n") == 1
    assert err.endswith("is not written into the committed reports/: pass --out DIR (--out reports to overwrite it)\n")
    assert calls == []


def test_a_report_of_some_suites_runs_only_those(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["--controllers", "paper_pid", "--grid", "small", "--out", str(tmp_path), "--jobs", "1"]
    assert M.main([*argv, "--suites", "nominal", "reversal"]) == 0
    import json

    rep = json.loads((tmp_path / "benchmark.json").read_text())
    assert {r["scenario"] for r in rep["results"]} == {"nominal", "reversal"}
    assert M.main([*argv, "--suites", "hard"]) == 2
    assert "--suites: unknown or no suite in ['hard']" in capsys.readouterr().err


def test_each_row_has_its_wall_time_with_worker_processes_too(tmp_path: Path) -> None:
    """--jobs 2: the rows are computed in workers, and each controller's wall time is their seconds, not 0."""
    argv = ["--controllers", "paper_pid", "tuned_pid_robust", "--grid", "small", "--out", str(tmp_path)]
    assert M.main([*argv, "--jobs", "2", "--suites", "nominal", "reversal"]) == 0
    import json

    wall = json.loads((tmp_path / "benchmark.json").read_text())["wall_time_s"]
    assert wall["paper_pid"] > 0.0 and wall["tuned_pid_robust"] > 0.0, wall


def test_a_report_of_the_random_suites_only_writes_every_file(tmp_path: Path) -> None:
    """heldout and load draw no traces: the report still writes all its files, the traces figure saying so."""
    argv = ["--controllers", "paper_pid", "--grid", "small", "--out", str(tmp_path), "--jobs", "1"]
    assert M.main([*argv, "--suites", "heldout", "--n-plants", "2", "--n-load-plants", "0"]) == 0
    assert (tmp_path / "traces.png").is_file() and (tmp_path / "benchmark.md").is_file()


def test_the_full_report_and_an_explicit_out_write_reports(
    calls: list[Path], monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    assert M.main([]) == 0
    everything = [*REGISTRY, *read_manifest(M.PRETRAINED)]
    assert M.main(["--controllers", *reversed(everything)]) == 0  # every row, in another order: the full report
    assert M.main(["--controllers", "tuned_pid_robust", "--out", "reports"]) == 0
    assert M.main(["--no-cache"]) == 0  # the same rows, recomputed
    assert calls == [R.ROOT / "reports", R.ROOT / "reports", Path("reports"), R.ROOT / "reports"]
    # a shipped set with a seed missing (--allow-partial) is a partial report too
    monkeypatch.setattr(M, "manifest_entries", lambda names, **kw: ([], {"sac": {"seeds": [2], "missing": [0]}}))
    assert M.main(["--allow-partial"]) == 2
    assert "a partial report (agent sets ['sac'] with seeds missing)" in capsys.readouterr().err
    assert len(calls) == 4

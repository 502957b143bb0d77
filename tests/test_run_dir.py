"""agents/run_dir.py through train.py: one run per folder (a lock), a clean-up that removes only its own
files, and a read-only or full destination as a one-line error with run.json marked failed."""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

import train
from agents import checkpoint as ck
from agents import run_dir

ROOT = Path(__file__).resolve().parents[1]
TINY_PPO = ["--hp", "n_steps=64", "--hp", "batch_size=64", "--hp", "n_epochs=1", "--n-envs", "2", "--vec", "dummy"]
QUIET = ["--no-report", "--no-progress"]
ENV = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}


def _one_line_error(capsys: pytest.CaptureFixture[str], *needles: str) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith("train.py: error: "), err
    for n in needles:
        assert n in err, (n, err)
    return err


def _tree(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


# --------------------------------------------------------------------------- the lock
def test_a_running_run_refuses_a_second_run_a_resume_and_a_force(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Reproduction: --force on a folder whose run was training moved it aside under the running run, and a
    second run on the same --out replaced the first one's files, both exiting 0."""
    out = tmp_path / "run"
    cmd = [sys.executable, str(ROOT / "train.py"), "--out", str(out), "--timesteps", "512", "--checkpoint-freq",
           "128", "--eval-freq", "0", *TINY_PPO, *QUIET]  # fmt: skip
    proc = subprocess.Popen(cmd, cwd=ROOT, env=ENV, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.time() + 300
        while not (out / "checkpoints" / ck.LATEST).exists():  # training, past its first checkpoint
            assert proc.poll() is None and time.time() < deadline, proc.stderr.read() if proc.stderr else ""
            time.sleep(0.02)
        proc.send_signal(signal.SIGSTOP)  # alive and holding its folder while the others try
        before = _tree(out)
        for extra in ([], ["--force"], ["--resume"], ["--resume", "--force"]):
            rc = train.main(["--out", str(out), "--timesteps", "128", "--eval-freq", "0", *extra, *TINY_PPO, *QUIET])
            assert rc == 2, extra
            _one_line_error(capsys, f"--out {out} is in use by process {proc.pid}", str(run_dir.lock_path(out)))
            assert _tree(out) == before, extra  # nothing changed
            assert sorted(p.name for p in tmp_path.iterdir()) == ["run", "run.lock"], extra  # nothing moved aside
    finally:
        proc.send_signal(signal.SIGCONT)
    assert proc.wait(timeout=300) == 0, proc.stderr.read() if proc.stderr else ""
    run = json.loads((out / "run.json").read_text())
    assert run["num_timesteps"] == 512 and [s["status"] for s in run["sessions"]] == ["finished"]
    assert not run_dir.lock_path(out).exists()  # removed when the run ended


def test_the_lock_of_a_killed_process_does_not_block(tmp_path: Path) -> None:
    out = tmp_path / "run"
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys, time; from pathlib import Path; from agents import run_dir\n"
         f"with run_dir.hold(Path({str(out)!r})):\n    print('held', flush=True); time.sleep(600)"],
        cwd=ROOT, env=ENV, stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    assert holder.stdout is not None and holder.stdout.readline().strip() == "held"
    with pytest.raises(run_dir.UsageError, match=f"in use by process {holder.pid}"), run_dir.hold(out):
        pass
    holder.send_signal(signal.SIGKILL)
    holder.wait(timeout=60)
    assert run_dir.lock_path(out).exists()  # the stale file of the dead holder
    rc = train.main(["--out", str(out), "--timesteps", "128", "--eval-freq", "0", *TINY_PPO, *QUIET])
    assert rc == 0
    assert json.loads((out / "run.json").read_text())["sessions"][-1]["status"] == "finished"
    assert not run_dir.lock_path(out).exists()


def test_hold_is_reentrant_in_one_process_and_removes_its_file(tmp_path: Path) -> None:
    out = tmp_path / "deep" / "run"
    with run_dir.hold(out):
        with run_dir.hold(out):
            assert run_dir.lock_path(out).read_text().split()[0] == str(os.getpid())
        assert run_dir.lock_path(out).exists()  # the outer block still holds it
    assert not run_dir.lock_path(out).exists() and not out.exists()


# --------------------------------------------------------------------------- the clean-up of a failed run
def test_a_failed_run_removes_only_what_it_created(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Reproduction: a run failing before its first checkpoint rmtree'd the folder it had created, even when
    that path was by then another run's folder (``--force`` had moved the failing run's folder aside)."""
    out = tmp_path / "run"

    def broken(*a: object, **k: object) -> None:
        os.replace(out, tmp_path / "run.old")  # what --force did under a running run
        out.mkdir()
        (out / "model.zip").write_bytes(b"the other run's")
        raise RuntimeError("boom")

    monkeypatch.setattr(train, "make_model", broken)
    with pytest.raises(RuntimeError, match="boom"):
        train.main(["--out", str(out), *TINY_PPO, *QUIET])
    assert _tree(out) == {"model.zip": b"the other run's"}
    assert not run_dir.lock_path(out).exists()
    # the folder this run did make, and the parents it made, go; a parent that held something stays
    (tmp_path / "keep").mkdir()
    (tmp_path / "keep" / "notes.txt").write_text("mine")
    monkeypatch.setattr(train, "make_model", lambda *a, **k: (_ for _ in ()).throw(RuntimeError("boom")))
    with pytest.raises(RuntimeError, match="boom"):
        train.main(["--out", str(tmp_path / "keep" / "a" / "b" / "run"), *TINY_PPO, *QUIET])
    assert _tree(tmp_path / "keep") == {"notes.txt": b"mine"} and not (tmp_path / "keep" / "a").exists()


def test_a_force_run_that_fails_moves_the_old_run_back(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "run"
    out.mkdir()
    (out / "model.zip").write_bytes(b"precious")

    def broken(*a: object, **k: object) -> None:
        raise RuntimeError("boom")

    monkeypatch.setattr(train, "make_model", broken)
    with pytest.raises(RuntimeError, match="boom"):
        train.main(["--out", str(out), "--force", *TINY_PPO, *QUIET])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"] and _tree(out) == {"model.zip": b"precious"}


# --------------------------------------------------------------------------- read-only and full destinations
@pytest.fixture
def tmpfs(tmp_path: Path) -> Iterator[Path]:
    """An 8 MiB tmpfs mounted at a fresh folder (root only: the test of a real file system's errors)."""
    mnt = tmp_path / "mnt"
    mnt.mkdir()
    if os.geteuid() != 0 or subprocess.run(["mount", "-t", "tmpfs", "-o", "size=8m", "tmpfs", str(mnt)]).returncode:
        pytest.skip("mounting a tmpfs needs root")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], check=False)


def _remount_read_only(mnt: Path) -> None:
    subprocess.run(["mount", "-o", "remount,ro", str(mnt)], check=True)


def test_a_read_only_out_is_a_one_line_error(tmpfs: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Reproduction: a read-only --out gave chained tracebacks."""
    _remount_read_only(tmpfs)
    argv = ["--timesteps", "128", "--eval-freq", "0", *TINY_PPO, *QUIET]
    assert train.main(["--out", str(tmpfs), *argv]) == 2  # the folder itself read-only
    _one_line_error(capsys, f"--out {tmpfs} is not writable (read-only file system or permissions)")
    assert train.main(["--out", str(tmpfs / "a" / "run"), *argv]) == 2  # to be made in a read-only folder
    _one_line_error(capsys, f"--out {tmpfs / 'a' / 'run'} cannot be made: {tmpfs} is not writable")
    assert not list(tmpfs.iterdir())


def test_a_full_disk_is_a_one_line_error_and_the_run_is_marked_failed(
    tmpfs: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Reproduction: a disk that filled during training gave three chained tracebacks and left run.json at
    "running". Here a run that has checkpointed resumes on a disk with room for its run.json only."""
    out = tmpfs / "run"
    argv = ["--out", str(out), "--timesteps", "128", "--checkpoint-freq", "128", "--eval-freq", "0", *TINY_PPO]
    assert train.main([*argv, *QUIET]) == 0
    filler = tmpfs / "filler"
    with filler.open("wb", buffering=0) as fh:  # fill the disk, then free 16 KiB: run.json fits, a checkpoint not
        try:
            while True:
                fh.write(b"\0" * 4096)
        except OSError as exc:
            assert exc.errno == errno.ENOSPC
    os.truncate(filler, filler.stat().st_size - 16384)
    capsys.readouterr()
    assert train.main([*argv[:2], "--resume", "--timesteps", "512", *QUIET]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert lines[0].startswith("resuming from ") and len(lines) == 2, lines  # the note, then one line, no traceback
    assert lines[1].startswith(f"train.py: error: --out {out}: No space left on device"), lines
    assert "marked failed in run.json" in lines[1]
    run = json.loads((out / "run.json").read_text())
    assert [s["status"] for s in run["sessions"]] == ["finished", "failed"]


def test_a_write_that_fails_marks_run_json_failed_in_place(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """The same without root: every write fails with ENOSPC once the first checkpoint is being written, so
    run.json can only be marked failed by patching its bytes in place."""
    out = tmp_path / "run"
    real = ck.atomic_write_bytes
    full = []

    def writes_until_full(path: Path, data: bytes) -> None:
        if full or (".tmp" in str(path.parent) and ck.checkpoint_folders(out / "checkpoints")):
            full.append(path)
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        real(path, data)

    monkeypatch.setattr(ck, "atomic_write_bytes", writes_until_full)
    argv = ["--out", str(out), "--timesteps", "512", "--checkpoint-freq", "128", "--eval-freq", "0", *TINY_PPO]
    assert train.main([*argv, *QUIET]) == 2
    _one_line_error(capsys, f"--out {out}", "No space left on device", "marked failed in run.json")
    assert any(p.name == "run.json" for p in full)  # the atomic rewrite of run.json failed too
    run = json.loads((out / "run.json").read_text())
    assert [s["status"] for s in run["sessions"]] == ["failed"]

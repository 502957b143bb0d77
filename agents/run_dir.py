"""The output folder of a training run: planned, locked for the run's life, cleaned up after a failure.

One run per folder. :func:`hold` takes an OS lock (``filelock``; ``flock`` on Unix) on ``<out>.lock``
beside the folder, so the lock stays put while ``--force`` moves the folder aside. A second run, a
``--resume`` or a ``--force`` on a folder whose lock is held is refused with a one-line
:class:`UsageError` naming the process that holds it, before anything is changed. The kernel drops the
lock when its process dies (``kill -9`` included), so a stale lock file never blocks; filelock removes
the file on release.

:func:`plan_folder` decides what a run does with its folder (start, resume, move aside) and writes
nothing; :class:`RunFolder` does it under the lock and, when a new run fails before its first
checkpoint, removes exactly what it created (files, folders it made) and moves a moved-aside run back.
:class:`RunRecord` is ``run.json``, marked ``failed`` even on a full disk.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import shutil
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from filelock import FileLock, Timeout

from agents import checkpoint as ckpt_lib

__all__ = [
    "UsageError",
    "FolderPlan",
    "plan_folder",
    "lock_path",
    "hold",
    "check_unchanged",
    "RunFolder",
    "RunRecord",
    "read_run_json",
    "storage_error",
]

#: errno values of a destination that cannot take the run (full, read-only, not ours): one-line errors.
STORAGE_ERRNOS = {errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EPERM, errno.EFBIG}


class UsageError(Exception):
    """A mistake in the command line or the output folder: one line on stderr, exit code 2."""


# --------------------------------------------------------------------------- planning (writes nothing)
@dataclass
class FolderPlan:
    """What a run does with ``--out``: resume from a checkpoint, move an old run aside, or start in place."""

    resume_from: Path | None = None
    move_aside: bool = False
    notes: list[str] = field(default_factory=list)


def read_run_json(out: Path) -> dict[str, Any]:
    """``<out>/run.json``; an unreadable one is a :class:`UsageError` (a run cannot resume without it)."""
    path = out / "run.json"
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise UsageError(f"cannot resume {out}: {path} is unreadable ({type(exc).__name__}: {exc})") from None


def plan_folder(out: Path | None, resume: bool, force: bool) -> FolderPlan:
    """What ``--out`` / ``--resume`` / ``--force`` mean for the folder as it is now; raises :class:`UsageError`.

    A folder whose lock another process holds is refused first, whatever the flags.
    """
    if out is not None:
        check_free(out)
        check_writable(out)
    if out is not None and out.exists() and not out.is_dir():
        raise UsageError(f"--out {out} is a file, not a folder")
    occupied = out is not None and out.exists() and any(out.iterdir())
    if resume and out is None:
        raise UsageError("--resume needs --out, the folder of the run to continue")
    if resume and occupied:
        assert out is not None
        ckpt_dir = out / "checkpoints"
        found, note = ckpt_lib.find_checkpoint(ckpt_dir)
        notes = [note] if note else []
        if found is not None:
            return FolderPlan(found, False, notes)
        if not force:
            have = [p.name for _, p in ckpt_lib.checkpoint_folders(ckpt_dir)]
            what = f"no complete checkpoint among {have}" if have else "no checkpoint"
            raise UsageError(
                f"--resume: {out} holds {what} (the run stopped before its first one); "
                "--force moves it aside and starts a new run"
            )
        return FolderPlan(None, True, notes)
    if resume:
        return FolderPlan(None, False, [f"--resume: nothing to resume in {out}; starting a new run there"])
    if occupied:
        if not force:
            raise UsageError(
                f"--out {out} is not empty; pass --resume to continue that run or --force to move it aside"
            )
        return FolderPlan(None, True)
    return FolderPlan()


# --------------------------------------------------------------------------- the lock
def lock_path(out: Path) -> Path:
    """The lock file of the run folder ``out``: ``<out>.lock`` beside it (it stays when ``--force`` moves ``out``)."""
    return out.with_name(out.name + ".lock")


_depth: dict[Path, int] = {}  # the locks this process holds, by path: how many hold() blocks are open


def _write_owner(fd: int) -> None:
    """Record who holds the lock (pid and command) in the lock file, for the message of a refused run."""
    owner = f"{os.getpid()} {' '.join(sys.argv)[:300]}\n".encode()
    os.ftruncate(fd, 0)
    os.pwrite(fd, owner, 0)


def _owner(path: Path) -> str:
    try:
        pid, _, command = path.read_text().strip().partition(" ")
    except OSError:
        return "another process"
    return f"process {pid} ({command})" if pid.isdigit() else "another process"


def check_writable(out: Path) -> None:
    """:class:`UsageError` if ``out`` (or, when missing, the folder it would be made in) cannot be written."""
    where = out
    while not where.exists() and where != where.parent:
        where = where.parent
    if not os.access(where, os.W_OK | os.X_OK):
        what = f"--out {out} " + ("is not writable" if where == out else f"cannot be made: {where} is not writable")
        raise UsageError(f"{what} (read-only file system or permissions)")


def check_free(out: Path) -> None:
    """:class:`UsageError` if another process holds the lock of ``out``; creates and changes nothing.

    Probes an existing lock file with a shared ``flock`` that conflicts with the holder's exclusive one.
    """
    path = lock_path(out)
    if _depth.get(path) or not path.exists():
        return
    try:
        import fcntl
    except ImportError:  # no flock probe (Windows): hold() refuses instead
        return
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        raise UsageError(_in_use(out, path)) from None
    finally:
        os.close(fd)  # closing drops the probe's own shared lock


def _in_use(out: Path, path: Path) -> str:
    return f"--out {out} is in use by {_owner(path)}, which holds {path}; wait for it to end or choose another --out"


@contextlib.contextmanager
def hold(out: Path) -> Iterator[None]:
    """Hold the lock of the run folder ``out`` (re-entrant in one process); :class:`UsageError` if it is held.

    The lock file's folder (``out``'s parent) is created if missing. When the outermost block ends the file is
    removed while still locked (filelock's acquire checks that the inode it locked is still linked), then
    released; if the process dies first the kernel releases it and the next run takes the file over.
    """
    path = lock_path(out)
    if _depth.get(path):
        _depth[path] += 1
        try:
            yield
        finally:
            _depth[path] -= 1
        return
    made: list[Path] = []  # parents made for the lock file, removed again if the run leaves them empty
    folder = path.parent
    while not folder.exists():
        made.insert(0, folder)
        folder = folder.parent
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        lock = FileLock(path, blocking=False, on_acquired=_write_owner)
        lock.acquire()
    except Timeout:
        raise UsageError(_in_use(out, path)) from None
    except OSError as exc:
        raise UsageError(f"--out {out}: cannot create its lock {path} ({exc.strerror or exc})") from None
    _depth[path] = 1
    try:
        yield
    finally:
        _depth.pop(path, None)
        with contextlib.suppress(OSError):
            path.unlink()
        lock.release()
        for made_folder in reversed(made):
            with contextlib.suppress(OSError):
                made_folder.rmdir()


def check_unchanged(out: Path, resume: bool, force: bool, planned: FolderPlan) -> None:
    """Under the lock: the folder is still as :func:`plan_folder` found it (no run changed it in between)."""
    now = plan_folder(out, resume, force)
    if (now.resume_from, now.move_aside) != (planned.resume_from, planned.move_aside):
        raise UsageError(
            f"--out {out} changed while this run was starting (another run wrote to it); run the command again"
        )


# --------------------------------------------------------------------------- the folder of one run
class RunFolder:
    """The folder of one session, prepared under the lock; :meth:`clean_up` undoes exactly what it did.

    A new run finds ``out`` absent, empty, or (``--force``) moves it aside to ``<out>.old-<time>``; it records
    the folders it creates (``out`` and missing parents) and the entries ``out`` already held, so that a
    failure before the first checkpoint removes only what this run wrote, never another run's files.
    """

    def __init__(self, out: Path, move_aside: bool) -> None:
        self.out = out
        self.aside: Path | None = None
        if out.exists() and not os.access(out, os.W_OK | os.X_OK):
            raise UsageError(f"--out {out} is not writable (read-only file system or permissions)")
        if move_aside:
            stamp = time.strftime("%Y%m%d-%H%M%S")
            aside = out.with_name(f"{out.name}.old-{stamp}")
            for k in range(2, 1000):  # two --force runs within a second get distinct siblings
                if not aside.exists():
                    break
                aside = out.with_name(f"{out.name}.old-{stamp}-{k}")
            try:
                os.replace(out, aside)
            except OSError as exc:
                raise UsageError(f"--force: cannot move {out} aside to {aside} ({exc.strerror or exc})") from None
            self.aside = aside
            print(f"moved the previous run in {out} aside to {aside}", file=sys.stderr)
        self.created: list[Path] = []  # folders this run made, outermost first
        missing = out
        while not missing.exists():
            self.created.insert(0, missing)
            missing = missing.parent
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            self._restore_aside()
            raise UsageError(f"--out {out}: cannot create the folder ({exc.strerror or exc})") from None
        self.before = {p.name for p in out.iterdir()}
        st = out.stat()
        self.identity = (st.st_dev, st.st_ino)

    def clean_up(self) -> None:
        """Remove what this run created in and around ``out``; move a moved-aside run back.

        Only in the folder this run made or found: if ``out`` is now another folder (moved or replaced behind
        the lock's back), nothing is touched. Entries ``out`` held at the start stay.
        """
        if not self._same_folder():
            print(f"{self.out} is no longer the folder this run started in; it is left as it is", file=sys.stderr)
            return
        for child in self.out.iterdir():
            if child.name in self.before:
                continue
            if child.is_dir() and not child.is_symlink():
                shutil.rmtree(child, ignore_errors=True)
            else:
                child.unlink(missing_ok=True)
        for folder in reversed(self.created):
            with contextlib.suppress(OSError):  # not empty: someone else's files, kept
                folder.rmdir()
        self._restore_aside()

    def _same_folder(self) -> bool:
        try:
            st = self.out.stat()
        except OSError:
            return False
        return (st.st_dev, st.st_ino) == self.identity

    def _restore_aside(self) -> None:
        if self.aside is None:
            return
        if self.out.exists():
            print(f"{self.out} is not empty; the previous run stays in {self.aside}", file=sys.stderr)
            return
        os.replace(self.aside, self.out)
        print(f"moved the previous run back from {self.aside} to {self.out}", file=sys.stderr)
        self.aside = None


def storage_error(exc: BaseException, out: Path) -> UsageError | None:
    """A :class:`UsageError` for a full, read-only or forbidden destination anywhere in ``exc``'s chain, else None.

    Libraries wrap the ``OSError`` (torch's zip writer raises ``RuntimeError``), so the chain is searched.
    """
    seen: set[int] = set()
    e: BaseException | None = exc
    while e is not None and id(e) not in seen:
        seen.add(id(e))
        if isinstance(e, OSError) and e.errno in STORAGE_ERRNOS:
            where = f" ({e.filename})" if e.filename else ""
            return UsageError(f"--out {out}: {e.strerror or e}{where}; the run is marked failed in run.json")
        if isinstance(e, RuntimeError) and "file write failed" in str(e).lower():
            return UsageError(f"--out {out}: a file write failed ({e}); the run is marked failed in run.json")
        e = e.__cause__ or e.__context__
    return None


# --------------------------------------------------------------------------- run.json
class RunRecord:
    """``run.json``: settings, provenance and one entry per session (start, steps, wall time, how it ended).

    Rewritten atomically at the start, at every checkpoint and evaluation, and at most every 10 s otherwise,
    so the wall time of a session that was killed is known to within that.
    """

    def __init__(self, path: Path, base: dict[str, Any], previous: dict[str, Any] | None, from_steps: int) -> None:
        self.path = path
        st = path.parent.stat()
        self.folder = (st.st_dev, st.st_ino)  # fail() writes only into this folder, not one put in its place
        self.t0 = time.time()
        self.last_write = 0.0
        sessions = list((previous or {}).get("sessions", []))
        for sess in sessions:
            if sess.get("status") == "running":
                sess["status"] = "killed"
        self.data = {**(previous or {}), **base, "sessions": sessions}
        self.session: dict[str, Any] = {
            "started_utc": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime(self.t0)),
            "from_steps": from_steps,
            "to_steps": from_steps,
            "wall_time_s": 0.0,
            "status": "running",
        }
        sessions.append(self.session)
        self.write(from_steps)

    def earlier_wall_time(self) -> float:
        return float(sum(s["wall_time_s"] for s in self.data["sessions"] if s is not self.session))

    def write(self, steps: int, force: bool = True, **fields: Any) -> None:
        now = time.time()
        if not force and now - self.last_write < 10.0:
            return
        self.session["to_steps"] = int(steps)
        self.session["wall_time_s"] = round(now - self.t0, 1)
        self.data.update(fields)
        self.data["num_timesteps"] = int(steps)
        self.data["wall_time_s"] = round(self.earlier_wall_time() + now - self.t0, 1)
        ckpt_lib.atomic_json(self.path, self.data)
        self.last_write = now

    def fail(self) -> None:
        """Record this session as ``failed``; on a full disk, by patching ``"running"`` in place (same length).

        The atomic rewrite needs room for a second copy; overwriting the status bytes of the file that is
        there needs none, so a run that died of a full disk never stays ``running``.
        """
        self.session["status"] = "failed"
        try:
            st = self.path.parent.stat()
        except OSError:
            return
        if (st.st_dev, st.st_ino) != self.folder:
            return
        try:
            self.write(int(self.session["to_steps"]))
            return
        except OSError:
            pass
        tmp = self.path.with_name("." + self.path.name + ".tmp")
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)  # the failed rewrite's half file
        with contextlib.suppress(OSError), self.path.open("r+b") as fh:
            text = fh.read()
            at = text.rfind(b'"status": "running"')
            if at >= 0:
                fh.seek(at)
                fh.write(b'"status": "failed" ')  # JSON allows the trailing blank
                fh.flush()
                os.fsync(fh.fileno())

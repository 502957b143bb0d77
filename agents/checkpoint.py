"""Checkpoints that resume a run exactly: atomic files, complete-or-absent folders, every random state.

A checkpoint is a folder ``<out>/checkpoints/<steps>_steps/`` holding

    model.zip                 SB3 model: weights, optimiser states, counters, ``_last_obs`` (SB3's own format)
    model.vecnormalize.pkl    VecNormalize statistics, if the run normalises (SB3's own format)
    replay_buffer.pkl         SAC's replay buffer (SB3's own format)
    state.pkl                 what SB3 does not save: the envs (pickled, with their random generators and
                              wrapper memories such as the residual PID's integrator), VecNormalize's running
                              return, torch/numpy/python/action-space generators, callback counters, wall time
    model.safetensors         the policy's weights, ``model.vecnormalize.json`` its statistics and
    model.policy.json         the record that rebuilds it: the safe format of :mod:`agents.safe`, so a checkpoint
                              is also an agent that ``agents.policy.load_agent`` loads without unpickling
    checkpoint.json           manifest: size and sha256 of each file above; written last

Resuming (``train.py --resume``) unpickles ``model.zip``'s fields, ``replay_buffer.pkl`` and ``state.pkl``: it
is for the run's own checkpoints only, never for a folder from elsewhere.

The folder is first written as ``.<steps>_steps.tmp`` (each file itself via a temporary name and
``os.replace``), then renamed, so a folder named ``<steps>_steps`` with a matching manifest is complete; only
then is ``latest.json`` replaced. :func:`find_checkpoint` trusts ``latest.json`` only when it names the newest
complete folder, and otherwise scans.

Checkpoints are taken at the start of a rollout (SB3's ``on_rollout_start``): after the previous gradient
update and before the next env step, the one point where the model, the envs and the generators are all
consistent. For PPO that is a rollout boundary (every ``n_steps * n_envs`` env steps), so a checkpoint is
written at the first boundary at or after ``checkpoint_freq`` steps since the last one; for SAC
(``train_freq=1``) every env step is a boundary.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import pickle
import random
import shutil
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
import torch
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv, VecEnvWrapper

__all__ = [
    "StateSnapshot",
    "atomic_write_bytes",
    "atomic_json",
    "capture_env_state",
    "restore_env_state",
    "capture_rng",
    "restore_rng",
    "CheckpointCallback",
    "checkpoint_folders",
    "is_complete",
    "find_checkpoint",
    "load_state",
    "resume_model",
    "prune",
    "MANIFEST",
    "LATEST",
]

MANIFEST = "checkpoint.json"
LATEST = "latest.json"


# --------------------------------------------------------------------------- atomic files
def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` via a temporary sibling and ``os.replace`` (readers never see half a file)."""
    tmp = path.with_name("." + path.name + ".tmp")
    with tmp.open("wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def atomic_json(path: Path, obj: Any) -> None:
    """:func:`atomic_write_bytes` of ``obj`` as indented JSON."""
    atomic_write_bytes(path, (json.dumps(obj, indent=2, default=str) + "\n").encode())


# --------------------------------------------------------------------------- env and RNG state
class StateSnapshot(gymnasium.Wrapper):
    """Outermost wrapper of each training env: hands its whole wrapped stack out as bytes and back.

    ``VecEnv.env_method("get_state")`` then works the same in a ``DummyVecEnv`` and in the worker
    processes of a ``SubprocVecEnv`` (where the envs cannot be pickled from the outside).
    """

    def get_state(self) -> bytes:
        """The pickled inner env: plant state, episode, ``np_random``, wrapper memories."""
        return pickle.dumps(self.env)

    def set_state(self, blob: bytes) -> None:
        """Replace the inner env by a pickled one from :meth:`get_state`."""
        self.env = pickle.loads(blob)


def _chain(venv: VecEnv) -> list[VecEnv]:
    """``venv`` and every VecEnv it wraps, outermost first."""
    out = [venv]
    while isinstance(out[-1], VecEnvWrapper):
        out.append(out[-1].venv)
    return out


def capture_env_state(venv: VecEnv) -> dict[str, Any]:
    """Everything of a VecEnv stack that the next step depends on (VecNormalize's dict, the envs)."""
    chain = _chain(venv)
    base = chain[-1]
    wrappers = [{k: v for k, v in w.__dict__.items() if k not in ("venv", "class_attributes")} for w in chain[:-1]]
    if isinstance(base, (DummyVecEnv, SubprocVecEnv)):
        envs: Any = {"per_env": base.env_method("get_state"), "seeds": base._seeds, "options": base._options}
    else:  # a batched native VecEnv: its own pickle holds all its state
        envs = {"pickled": pickle.dumps(base)}
    return {"wrappers": pickle.dumps(wrappers), "envs": envs}


def restore_env_state(venv: VecEnv, state: dict[str, Any]) -> None:
    """Put a state from :func:`capture_env_state` back into a VecEnv stack built the same way."""
    chain = _chain(venv)
    base = chain[-1]
    for w, d in zip(chain[:-1], pickle.loads(state["wrappers"]), strict=True):
        w.__dict__.update(d)
    envs = state["envs"]
    if "per_env" in envs:
        for i, blob in enumerate(envs["per_env"]):
            base.env_method("set_state", blob, indices=[i])
        base._seeds, base._options = list(envs["seeds"]), list(envs["options"])
    else:
        base.__dict__.update(pickle.loads(envs["pickled"]).__dict__)


def capture_rng(model: BaseAlgorithm) -> dict[str, Any]:
    """The generators that training draws from: torch (action noise), numpy (minibatches, replay samples),
    python, and the action space's own (SAC's warm-up actions)."""
    return {
        "torch": torch.get_rng_state(),
        "numpy": np.random.get_state(),
        "python": random.getstate(),
        "action_space": model.action_space.np_random.bit_generator.state,
    }


def restore_rng(model: BaseAlgorithm, state: dict[str, Any]) -> None:
    """Inverse of :func:`capture_rng`; call it last before ``learn`` (loading a model reseeds everything)."""
    torch.set_rng_state(state["torch"])
    np.random.set_state(state["numpy"])
    random.setstate(state["python"])
    model.action_space.np_random.bit_generator.state = state["action_space"]


# --------------------------------------------------------------------------- folders
def _steps_of(folder: Path) -> int | None:
    head, _, tail = folder.name.partition("_")
    return int(head) if tail == "steps" and head.isdigit() else None


def checkpoint_folders(directory: Path) -> list[tuple[int, Path]]:
    """``(steps, folder)`` of every ``<steps>_steps`` folder, sorted by step count (not by name)."""
    if not directory.is_dir():
        return []
    found = [(_steps_of(p), p) for p in directory.iterdir() if p.is_dir()]
    return sorted((s, p) for s, p in found if s is not None)


def _digest(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def is_complete(folder: Path) -> bool:
    """True if ``folder`` has a readable manifest and every file it lists, with the listed size and hash."""
    try:
        manifest = json.loads((folder / MANIFEST).read_text())
        files = manifest["files"]
        return bool(files) and all(
            (folder / name).is_file()
            and (folder / name).stat().st_size == meta["bytes"]
            and _digest(folder / name) == meta["sha256"]
            for name, meta in files.items()
        )
    except (OSError, ValueError, KeyError, TypeError):
        return False


def find_checkpoint(directory: Path) -> tuple[Path | None, str | None]:
    """The newest complete checkpoint under ``directory``, and a note when ``latest.json`` was not trusted.

    ``latest.json`` is used when it names the newest complete folder; when it is missing, unreadable,
    names a missing or incomplete folder, or an older one than a scan finds, the scan wins and the note
    says why (naming the file).
    """
    complete = [p for _, p in checkpoint_folders(directory) if is_complete(p)]
    newest = complete[-1] if complete else None
    latest = directory / LATEST
    if not latest.is_file():
        if newest is None:
            return None, None
        return newest, f"{latest} is missing; scanned {directory}: newest complete checkpoint is {newest.name}"
    try:
        named = directory / str(json.loads(latest.read_text())["folder"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        return newest, f"{latest} is unreadable ({type(exc).__name__}: {exc}); scanned {directory}: " + (
            f"newest complete checkpoint is {newest.name}" if newest else "no complete checkpoint"
        )
    if newest is not None and named == newest:
        return newest, None
    why = "an incomplete or missing folder" if named not in complete else "an older checkpoint"
    return newest, f"{latest} names {named.name}, {why}; scanned {directory}: " + (
        f"newest complete checkpoint is {newest.name}" if newest else "no complete checkpoint"
    )


def load_state(folder: Path) -> dict[str, Any]:
    """The ``state.pkl`` of a checkpoint folder (unpickled: only a run's own checkpoints)."""
    with (folder / "state.pkl").open("rb") as fh:
        return pickle.load(fh)


def resume_model(cls: type[BaseAlgorithm], folder: Path, venv: VecEnv, state: dict[str, Any]) -> BaseAlgorithm:
    """The model of the checkpoint ``folder`` on ``venv``, with what SB3 does not save itself put back: the
    replay buffer (SAC) and the envs' state. The generators are restored later (:func:`restore_rng`, last)."""
    model = cls.load(folder / "model.zip", env=venv, device="cpu", force_reset=False)
    if (folder / "replay_buffer.pkl").is_file():
        model.load_replay_buffer(folder / "replay_buffer.pkl")  # type: ignore[attr-defined]
    restore_env_state(venv, state["train_env"])
    return model


def prune(directory: Path, keep: int) -> None:
    """Keep the ``keep`` newest complete checkpoints by step count; remove older ones and older debris.

    The newest complete checkpoint is never removed, nor any folder newer than it (a folder being written).
    """
    folders = checkpoint_folders(directory)
    complete = [(s, p) for s, p in folders if is_complete(p)]
    if not complete:
        return
    kept = {p for _, p in complete[-max(keep, 1) :]}
    newest_steps = complete[-1][0]
    for s, p in folders:
        if p not in kept and s < newest_steps:
            shutil.rmtree(p, ignore_errors=True)


# --------------------------------------------------------------------------- the callback
class CheckpointCallback(BaseCallback):
    """Write an exact-resume checkpoint every ``save_freq`` env steps (at a rollout start) and at the end.

    Args:
        directory: ``<out>/checkpoints``.
        save_freq: env steps (summed over envs) between checkpoints; the checkpoint falls on the first
            rollout start at or after that many steps since the previous one.
        extra_state: returns what the training script adds to ``state.pkl`` (callback counters,
            the evaluation env, wall time); called at each save.
        keep: complete checkpoints kept (by step count).
        on_saved: called with the folder after each checkpoint (the script updates ``run.json``).
    """

    def __init__(
        self,
        directory: Path,
        save_freq: int,
        extra_state: Callable[[], dict[str, Any]] | None = None,
        keep: int = 2,
        on_saved: Callable[[Path], None] | None = None,
    ) -> None:
        super().__init__()
        self.directory = Path(directory)
        self.save_freq = int(save_freq)
        self.extra_state = extra_state
        self.keep = int(keep)
        self.on_saved = on_saved
        self.last_saved = -1

    def _on_training_start(self) -> None:
        self.last_saved = self.num_timesteps

    def _on_rollout_start(self) -> None:
        if self.num_timesteps - self.last_saved >= self.save_freq:
            self.save()

    def _on_step(self) -> bool:
        return True

    def _on_training_end(self) -> None:
        if self.num_timesteps != self.last_saved:
            self.save()

    def save(self) -> Path:
        """Write the checkpoint of the current state; returns its folder."""
        steps = int(self.num_timesteps)
        self.directory.mkdir(parents=True, exist_ok=True)
        final = self.directory / f"{steps}_steps"
        tmp = self.directory / f".{steps}_steps.tmp"
        shutil.rmtree(tmp, ignore_errors=True)  # debris of a run killed while writing this step's folder
        tmp.mkdir()
        files: dict[str, bytes] = {}
        buf = io.BytesIO()
        self.model.save(buf)
        files["model.zip"] = buf.getvalue()
        vn = self.model.get_vec_normalize_env()
        if vn is not None:
            files["model.vecnormalize.pkl"] = pickle.dumps(vn)
        from agents.safe import safe_files

        files.update(safe_files(self.model.policy, vn, "model"))
        if getattr(self.model, "replay_buffer", None) is not None:
            buf = io.BytesIO()
            self.model.save_replay_buffer(buf)  # type: ignore[attr-defined]
            files["replay_buffer.pkl"] = buf.getvalue()
        state = {
            "num_timesteps": steps,
            "train_env": capture_env_state(self.model.get_env()),  # type: ignore[arg-type]
            "rng": capture_rng(self.model),
            "checkpoint_last_saved": steps,
            **(self.extra_state() if self.extra_state is not None else {}),
        }
        files["state.pkl"] = pickle.dumps(state)
        for name, data in files.items():
            atomic_write_bytes(tmp / name, data)
        manifest = {
            "num_timesteps": steps,
            "written_utc": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()),
            "files": {n: {"bytes": len(d), "sha256": hashlib.sha256(d).hexdigest()} for n, d in files.items()},
        }
        atomic_json(tmp / MANIFEST, manifest)
        if final.exists():  # an incomplete folder of a killed run at the same step: replaced, not merged
            trash = self.directory / f".{steps}_steps.old"
            shutil.rmtree(trash, ignore_errors=True)
            os.replace(final, trash)
            shutil.rmtree(trash, ignore_errors=True)
        os.replace(tmp, final)
        atomic_json(self.directory / LATEST, {"folder": final.name, "num_timesteps": steps})
        self.last_saved = steps
        prune(self.directory, self.keep)
        if self.on_saved is not None:
            self.on_saved(final)
        return final

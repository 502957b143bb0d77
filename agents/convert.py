"""Write the safe format beside the models of old agent folders (one time, for folders you made).

    python -m agents.convert agents/pretrained/*_seed*            # every shipped agent folder
    python -m agents.convert runs/my_run --force                  # rewrite existing safe files
    python -m agents.convert --spec agents/pretrained/*_seed*     # write agent.json from run.json (no unpickling)

For each model ``<stem>.zip`` in a folder (``model``, rl-zoo3's ``<env id>``, ``best_model``) it loads the model
with SB3 and its statistics from their pickle, THE UNSAFE WAY (both unpickle: run it only on folders you made),
and writes beside it ``<stem>.safetensors``, ``<stem>.vecnormalize.json`` (if the agent normalised) and
``<stem>.policy.json`` (:mod:`agents.safe`), each atomically, the record last. It refuses to overwrite an
existing safe file unless ``--force``, and checks that the folder then loads without unpickling and gives the
same actions, bit for bit, as the unsafe load on a batch of observations. The old files stay.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["convert", "write_record", "main"]


def _models(folder: Path) -> list[Path]:
    from agents.policy import _MODEL_NAMES

    if folder.is_file():
        return [folder]
    found = [folder / n for n in _MODEL_NAMES if (folder / n).is_file()]
    if not found:
        raise ValueError(f"{folder} holds no model to convert: none of {', '.join(_MODEL_NAMES)}")
    return found


def _read_pickled_stats(path: Path) -> Any:
    """The VecNormalize of a statistics pickle as it was saved (its reward setting kept); unpickles."""
    from agents.factory import unpickle_vecnormalize

    return unpickle_vecnormalize(path)


def _check(model: Path, n: int = 256) -> None:
    """The safe load of ``model`` acts as the trusted one, bit for bit, on ``n`` seeded observations."""
    from agents.policy import load_agent

    safe, trusted = load_agent(model), load_agent(model, trusted=True)
    if safe.files.record is None:
        raise ValueError(f"{model}: the converted files were not found by the loader")
    rng = np.random.default_rng(0)
    for _ in range(3):  # a few steps: the features' leaky integrator and a residual base carry state
        obs = rng.normal(0.0, 0.3, size=(n, 9)).astype(np.float32)
        a, b = safe.predict(obs)[0], trusted.predict(obs)[0]
        if not np.array_equal(a, b):
            raise ValueError(f"{model}: the safe load acts differently from SB3's (max |diff| {np.abs(a - b).max()})")


def convert(folder: str | Path, force: bool = False) -> list[Path]:
    """Write the safe files of every model in ``folder`` (or of the one model file given); the paths written.

    Unpickles the folder's model and statistics: only for folders you made.

    Raises:
        ValueError: one line naming the file: no model, an existing safe file without ``force``, a model the
            safe format cannot describe, or a safe load that would act differently.
    """
    from agents.checkpoint import atomic_write_bytes
    from agents.factory import load_model
    from agents.policy import find_agent
    from agents.safe import read_stats, safe_files, safe_paths

    plans = []
    for model in _models(Path(folder)):
        files = find_agent(model)
        targets = [p for p in safe_paths(model) if p.exists()]
        if targets and not force:
            raise ValueError(f"{targets[0]} exists; pass --force to rewrite the safe files of {model}")
        sb3 = load_model(model, algo=files.algo)
        vn = _read_pickled_stats(files.stats) if files.stats is not None else None
        if vn is None and files.stats_json is not None:
            vn = read_stats(files.stats_json)
        plans.append((model, safe_files(sb3.policy, vn, model.name[: -len(".zip")])))
    written = []
    for model, blobs in plans:  # every model read before any file is written
        new = [model.with_name(n) for n in blobs if not model.with_name(n).exists()]
        for name, data in blobs.items():
            atomic_write_bytes(model.with_name(name), data)
            written.append(model.with_name(name))
        try:
            _check(model)
        except ValueError:
            for p in new:  # what this run created, and only that
                p.unlink(missing_ok=True)
            raise
    return written


def write_record(folder: str | Path) -> Path:
    """Write the agent record (``agent.json``, :mod:`agents.spec`) of a run folder that has only ``run.json``.

    Reads JSON only (nothing is unpickled). The folder is loaded before and after, and the record is removed
    again unless the two act the same, bit for bit, over a few steps on seeded observations.

    Raises:
        ValueError: one line naming the file: no agent, a record that exists already, or a different action.
    """
    from agents.policy import find_agent, load_agent
    from agents.spec import write_spec

    files = find_agent(folder)
    if files.spec_file is not None:
        raise ValueError(f"{files.spec_file} exists already; nothing to write")
    before = load_agent(folder)
    path = write_spec(files.model.parent, files.agent)
    try:
        after = load_agent(folder)
        if after.files.spec_file != path:
            raise ValueError(f"{path}: the loader does not read the record it wrote")
        rng = np.random.default_rng(0)
        for _ in range(5):  # the features' integrator and a residual base carry state
            obs = rng.normal(0.0, 0.3, size=(256, 9)).astype(np.float32)
            a, b = before.predict(obs)[0], after.predict(obs)[0]
            if not np.array_equal(a, b):
                diff = np.abs(a - b).max()
                raise ValueError(f"{folder}: with {path.name} the agent acts differently (max |diff| {diff})")
    except ValueError:
        path.unlink(missing_ok=True)
        raise
    return path


def main(argv: list[str] | None = None) -> int:
    """Command line; exit 0, or 2 with one line on stderr naming the file."""
    parser = argparse.ArgumentParser(
        prog="python -m agents.convert",
        description=(
            "Write the safe format (<stem>.safetensors, <stem>.vecnormalize.json, <stem>.policy.json) beside the "
            "SB3 models of agent folders, so that agents.policy.load_agent loads them without unpickling. "
            "WARNING: this reads the old files by unpickling them (SB3's load and the VecNormalize pickle), "
            "which runs any code a crafted file holds: run it only on folders you made."
        ),
    )
    parser.add_argument("folders", nargs="+", type=Path, metavar="FOLDER", help="agent folders (or model .zip files)")
    parser.add_argument("--force", action="store_true", help="rewrite safe files that already exist")
    parser.add_argument(
        "--spec", action="store_true", help="write only the agent record agent.json from run.json (unpickles nothing)"
    )
    args = parser.parse_args(argv)
    for folder in args.folders:
        if args.spec:
            try:
                print(f"{folder}: wrote {write_record(folder)} (the actions checked bit-identical)")
            except ValueError as exc:
                print(f"agents.convert: {exc}", file=sys.stderr)
                return 2
            continue
        try:
            written = convert(folder, force=args.force)
        except ValueError as exc:
            print(f"agents.convert: {exc}", file=sys.stderr)
            return 2
        print(f"{folder}: wrote {', '.join(p.name for p in written)} (safe load checked against SB3's)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

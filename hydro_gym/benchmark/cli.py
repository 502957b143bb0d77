"""``python -m hydro_gym.benchmark SPEC [--suite NAME] [--out FILE.json]``: score a controller, print its card.

SPEC is one of:

* ``FILE.py:FACTORY`` - a factory (``make(cfg)`` or ``make(cfg, seed)``) or a controller object in a file;
* ``MODULE:ATTR`` - the same in an importable module (``baselines.lqi:lqi_adaptive`` from the checkout);
* an agent folder or ``model.zip`` - loaded by the checkout's agent loader (:data:`AGENT_LOADER`, safe: it
  unpickles nothing);
* a shipped leaderboard name (``tuned_pid_robust``, ``mpc_oracle``, ``ppo`` ...) - built by the entry point its
  leaderboard row names, as Gymnasium's registry builds an env from ``"module:attr"``; the baselines and agents
  live in the repository checkout, so a name needs it on ``sys.path``.

The row is labelled by ``--name``, else by the file (``my_ctrl.py:make`` is ``my_ctrl``), the module attribute
or the folder. ``--out`` is strict JSON: a metric that is undefined (a step that never settles) is ``null``.

Exit 0 with a scorecard, 2 with a one-line error for a bad SPEC or option.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import json
import math
import os
import sys
import tempfile
from pathlib import Path
from typing import Any

from hydro_gym.benchmark.evaluate import VARIANTS, evaluate, leaderboard
from hydro_gym.benchmark.suites import SUITE_NAMES

__all__ = ["AGENT_LOADER", "load_entry_point", "resolve", "main"]

#: The entry point that loads an agent folder (the repository's loader; ``name_or_path -> controller``).
AGENT_LOADER = "report.registry:load_controller"


class SpecError(ValueError):
    """A SPEC that names no controller."""


def load_entry_point(spec: str) -> Any:
    """The object ``"module:attr"`` (or ``"path/to/file.py:attr"``) names."""
    target, sep, attr = spec.rpartition(":")
    if not sep or not target or not attr:
        raise SpecError(f"{spec!r} is not MODULE:ATTR or FILE.py:ATTR")
    if target.endswith(".py"):
        path = Path(target)
        if not path.is_file():
            raise SpecError(f"{target}: no such file")
        mod_spec = importlib.util.spec_from_file_location(f"_hydro_gym_user_{path.stem}", path)
        if mod_spec is None or mod_spec.loader is None:
            raise SpecError(f"{target}: cannot be imported")
        module = importlib.util.module_from_spec(mod_spec)
        sys.path.insert(0, str(path.resolve().parent))
        try:
            mod_spec.loader.exec_module(module)
        finally:
            sys.path.pop(0)
    else:
        try:
            module = importlib.import_module(target)
        except ImportError as exc:
            raise SpecError(f"{target}: cannot be imported ({exc})") from None
    try:
        return getattr(module, attr)
    except AttributeError:
        raise SpecError(f"{target} has no {attr!r}") from None


def _shipped(name: str) -> dict[str, Any] | None:
    try:
        board = leaderboard()
    except (OSError, ValueError):
        return None
    entry: dict[str, Any] | None = board.get("controllers", {}).get(name)
    return entry


def resolve(spec: str) -> tuple[Any, str]:
    """``(controller or factory, label)`` for a SPEC (see the module docstring)."""
    shipped = _shipped(spec)
    if shipped is not None:
        make = load_entry_point(shipped["entry_point"])
        return (lambda cfg, seed: make(spec, seed=seed, cfg=cfg)), spec
    path = Path(spec)
    if path.is_dir() or (path.suffix == ".zip" and path.is_file()):
        loader = load_entry_point(AGENT_LOADER)
        return loader(path), path.name if path.is_dir() else path.stem
    if ":" in spec:
        target, _, attr = spec.rpartition(":")
        # a file's row is named by the file (my_ctrl.py:make -> my_ctrl), a module's by the attribute
        return load_entry_point(spec), Path(target).stem if target.endswith(".py") else attr
    known = sorted(board_names())
    raise SpecError(f"{spec!r} is not FILE.py:FACTORY, MODULE:ATTR, an agent folder or a shipped name ({known})")


def board_names() -> list[str]:
    """The shipped leaderboard's controller names."""
    try:
        return list(leaderboard().get("controllers", {}))
    except (OSError, ValueError):
        return []


def _null_nan(x: Any) -> Any:
    """``x`` with every NaN or infinite float replaced by None (JSON's null: strict JSON has no NaN)."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _null_nan(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_null_nan(v) for v in x]
    return x


def _write_json(path: Path, data: dict[str, Any]) -> None:
    """``data`` as strict JSON (NaN as null), written atomically (a temporary file renamed into place)."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as fh:
            json.dump(_null_nan(data), fh, indent=1, allow_nan=False)
        os.chmod(tmp, 0o644)  # mkstemp makes 0600
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def main(argv: list[str] | None = None) -> int:
    """The command line (see the module docstring)."""
    p = argparse.ArgumentParser(
        prog="python -m hydro_gym.benchmark",
        description="Score a controller on the HydroSpeed benchmark's suites, beside the shipped leaderboard.",
    )
    p.add_argument("spec", help="FILE.py:FACTORY, MODULE:ATTR, an agent folder, or a shipped leaderboard name")
    p.add_argument("--suite", default="standard", help=f"one of {[*VARIANTS, *SUITE_NAMES]} (default standard)")
    p.add_argument("--seeds", type=int, nargs="+", default=[0], help="seeds a factory is built with (default 0)")
    p.add_argument("--out", help="write the scorecard as JSON here (refused if it exists, unless --force)")
    p.add_argument("--force", action="store_true", help="overwrite --out")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--name", help="the row's label (default: the file's, module attribute's or folder's name)")
    args = p.parse_args(argv)

    def fail(msg: str) -> int:
        print(f"hydro_gym.benchmark: error: {msg}", file=sys.stderr)
        return 2

    if args.suite not in (*VARIANTS, *SUITE_NAMES):
        return fail(f"--suite {args.suite!r}: choose one of {[*VARIANTS, *SUITE_NAMES]}")
    out = Path(args.out) if args.out else None
    if out is not None:
        if out.exists() and not args.force:
            return fail(f"--out {out} exists (pass --force to overwrite it)")
        if not out.parent.is_dir() or not os.access(out.parent, os.W_OK):
            return fail(f"--out {out}: folder {out.parent} does not exist or is not writable")
    try:
        controller, label = resolve(args.spec)
        label = args.name or label
    except (SpecError, ValueError, OSError) as exc:
        return fail(str(exc).splitlines()[0] if str(exc) else type(exc).__name__)
    n = len(SUITE_NAMES) if args.suite in VARIANTS else 1
    bar: Any = None
    if not args.no_progress:
        from tqdm import tqdm

        bar = tqdm(total=n, desc=f"scoring {label}", unit="suite", file=sys.stderr)
    try:
        tick = (lambda _: bar.update(1)) if bar is not None else None
        card = evaluate(controller, args.suite, seeds=args.seeds, name=label, progress=tick)
    except (TypeError, ValueError) as exc:
        return fail(str(exc).splitlines()[0])
    finally:
        if bar is not None:
            bar.close()
    print(card.table())
    if out is not None:
        _write_json(out, card.to_dict())
        print(f"\nwrote {out}")
    return 0

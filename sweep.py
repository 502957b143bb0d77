"""Sweeps of ``train.py`` trainings as Ray Tune trials: seeds x algorithms x hyperparameters x env kwargs.

    python sweep.py --name seeds_algos --grid seed=0,1,2 --grid algo=ppo,sac
    python sweep.py --name lr_wos --grid hp.learning_rate=1e-4,3e-4 --grid env.w_overshoot=2,3 --set timesteps=200000
    python sweep.py --name lr_search --sample hp.learning_rate=loguniform:1e-5:1e-3 --num-samples 4
    python sweep.py --name lr_wos                                     # re-run after a kill: resumes
    python sweep.py --name lr_wos --export-best agents/pretrained/ppo_lr_best
    python sweep.py --address auto --storage-path /shared/sweeps ...  # on a running Ray cluster
    python sweep.py --address ray://head:10001 --storage-path s3://bucket/sweeps ...

A script beside ``train.py``, above it in the layering: it runs ``train.py``'s training as a library.
Keys of ``--grid`` / ``--set`` / ``--sample``: a field of ``train.Args`` (``seed``, ``algo``, ``timesteps``,
``residual``, ...), ``hp.<field>`` of ``agents/config.py`` (as ``train.py --hp``) or ``env.<keyword>`` of
HydroSpeed-v0 (as ``train.py --env-kwargs``). Values are JSON (``[32,32]``, ``true``) or plain strings.
Without ``algo`` a trial trains PPO, as ``python train.py`` does. Every trial's arguments are checked as
``train.py`` checks its own before Ray starts: a bad value is one line and exit 2, not an errored trial.

Each trial is one call of ``train.run(train.Args(...))`` -- the function ``python train.py`` runs -- with
its output folder (model, VecNormalize stats, ``run.json``, ``train.py``'s own atomic checkpoints) in
``<trial folder>/agent`` and its TensorBoard logs in ``<trial folder>/tb``. When it ends, the trial scores
the deterministic agent on :data:`EVAL_PLANTS` with :func:`hydro_gym.controllers.rollout` and
:mod:`hydro_gym.metrics`, and reports the means of ``itae`` [rad s], ``overshoot_pct`` [%] and
``rms_action_change`` [-] (see :func:`rms_action_change`), ``num_timesteps`` and ``wall_time_s`` (the
training over all its sessions, from ``run.json``, plus the evaluation) to Tune with the agent as the
trial's Tune checkpoint.

Where it runs: without ``--address`` Ray starts on this machine with ``--num-cpus`` CPUs (default: all)
and one trial per CPU; ``--address auto`` / ``ray://host:port`` joins a running cluster and ships this
repository as the job's working directory, nothing else changes. On a cluster ``--storage-path`` must be
storage every node sees (NFS, S3, GCS): Tune keeps its experiment state and the trials' checkpoints there.

Resuming: the experiment lives in ``<storage-path>/<name>``; running the same command again after a kill
restores it with :meth:`ray.tune.Tuner.restore` (finished trials are kept, unfinished and errored ones
are continued) and each unfinished trial continues from ``train.py``'s newest checkpoint in its folder
(``train.Args.resume``). Results: ``<storage-path>/<name>/results.csv`` and ``results.md``, one row per
trial; ``--export-best DIR`` copies the best trial's agent (``--metric``, lowest first) to ``DIR``.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import json
import math
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

import train

ROOT = Path(__file__).resolve().parent

#: The fixed evaluation plants of every trial: a step from rest to 60 rad/s (the benchmark's nominal
#: reference) on the nominal plant and on the two paper variations the report shows (Fig 17 pump at
#: 250 rad/s, Fig 18 oil at 5 GPa), plus the slow-pump corner of the training box, no load. Fixed plants,
#: not random draws, so every trial of a sweep is scored on the same four episodes.
EVAL_PLANTS: tuple[dict[str, Any], ...] = (
    {"name": "nominal", "pump_speed": 183.3, "bulk_modulus": 1.45e9},
    {"name": "pump_250", "pump_speed": 250.0, "bulk_modulus": 1.45e9},
    {"name": "bulk_5e9", "pump_speed": 183.3, "bulk_modulus": 5.0e9},
    {"name": "pump_150", "pump_speed": 150.0, "bulk_modulus": 1.45e9},
)
EVAL_REFERENCE = 60.0  # rad/s, report.benchmark.NOMINAL_REFERENCE
EVAL_SEED = 30_000  # env seeds of the evaluation episodes (training uses seed+i and seed+10000+i)
METRICS = ("itae", "overshoot_pct", "rms_action_change", "settling_time_s")
#: Reward weights change what is learnt, not the plant: they are dropped from the evaluation env so that
#: trials with different weights are scored on the same task.
REWARD_KEYWORDS = ("w_error", "w_overshoot", "w_action", "w_action_change")


# --------------------------------------------------------------------------- metrics
def evaluate_agent(model_path: str | Path, env_kwargs: Mapping[str, Any] | None = None) -> dict[str, float]:
    """Mean metrics of the agent at ``model_path`` over :data:`EVAL_PLANTS`, and one ``<plant>/<metric>`` each.

    The agent is loaded with :func:`agents.policy.load_controller` (VecNormalize statistics and the residual
    base from beside the model); the env is ``HydroSpeed-v0`` with ``env_kwargs`` less the reward weights,
    without domain randomisation.
    """
    import gymnasium

    import hydro_gym  # noqa: F401  (registers HydroSpeed-v0)
    from agents.policy import load_controller
    from hydro_gym.controllers import rollout
    from hydro_gym.metrics import episode_metrics

    kwargs = {k: v for k, v in dict(env_kwargs or {}).items() if k not in REWARD_KEYWORDS}
    kwargs["domain_randomization"] = False
    env = gymnasium.make("hydro_gym:HydroSpeed-v0", **kwargs)
    ctrl = load_controller(model_path)
    per: dict[str, list[float]] = {m: [] for m in METRICS}
    out: dict[str, float] = {}
    for i, plant in enumerate(EVAL_PLANTS):
        options = {k: v for k, v in plant.items() if k != "name"}
        options.update(reference=EVAL_REFERENCE, load_torque=0.0, initial_state=[0.0] * 5)
        series = rollout(env, ctrl, seed=EVAL_SEED + i, options=options)
        m = episode_metrics(series)  # the report's metrics, with the report's rms_action_change
        row = {k: m[k] for k in METRICS}
        for k, v in row.items():
            per[k].append(float(v))
            out[f"{plant['name']}/{k}"] = float(v)
    env.close()
    for k, vs in per.items():
        # settling time: NaN on any plant means "not settled everywhere", which the mean keeps (nanmean would hide it)
        out[k] = float(np.mean(vs))
    return out


# --------------------------------------------------------------------------- one trial
def trial_args(config: Mapping[str, Any], out: Path) -> train.Args:
    """The ``train.Args`` of one trial: Args fields, ``hp.*`` -> ``--hp``, ``env.*`` -> ``--env-kwargs``."""
    fields = {f.name for f in dataclasses.fields(train.Args)}
    plain: dict[str, Any] = {}
    hp: list[str] = []
    env: dict[str, Any] = {}
    for key, value in config.items():
        if key.startswith("hp."):
            hp.append(f"{key[3:]}={json.dumps(value)}")
        elif key.startswith("env."):
            env[key[4:]] = value
        elif key in fields:
            plain[key] = value
        else:
            raise ValueError(f"unknown sweep key {key!r}: use a train.Args field, hp.<name> or env.<name>")
    if plain.get("env_kwargs"):
        env = {**json.loads(plain.pop("env_kwargs")), **env}
    defaults = {"report": False, "progress": False, "verbose": 0, "torch_threads": 1}
    args = train.Args(**{**defaults, **plain})
    if args.algo is not None:  # absent: train.py's default (PPO), or the run's own on a resume
        args.algo = str(args.algo).lower()  # type: ignore[assignment]
    args.out = str(out / "agent")
    args.tb_dir = str(out / "tb")
    args.resume = True  # a restored trial continues from train.py's newest checkpoint (fresh when none)
    args.hp = [*list(args.hp), *hp]
    args.env_kwargs = json.dumps(env)
    return args


def _model_path(returned: Path) -> Path:
    """``train.run`` returns the model zip; a run folder is accepted too."""
    p = Path(returned)
    return p if p.suffix == ".zip" else p / "model.zip"


def check_trials(space: Mapping[str, Any]) -> None:
    """Every trial of ``space`` as ``train.py`` checks its arguments (``train.plan``, which writes nothing).

    Grid axes are crossed (one value at a time past 256 combinations), a sampler is tried at its bounds or
    choices. Raises ``train.UsageError`` (or ``ValueError`` for an unknown key) naming the trial's values.
    """
    import itertools

    axes: dict[str, list[Any]] = {}
    for key, value in space.items():
        if isinstance(value, dict) and "grid_search" in value:
            axes[key] = list(value["grid_search"])
        elif hasattr(value, "sample"):  # a Tune sampler: its bounds or categories
            cats = getattr(value, "categories", None)
            lo, hi = getattr(value, "lower", None), getattr(value, "upper", None)
            if cats is not None:
                axes[key] = list(cats)
            else:
                axes[key] = [lo, hi - 1 if type(value).__name__ == "Integer" else hi]
        else:
            axes[key] = [value]
    keys = list(axes)
    n = math.prod(len(v) for v in axes.values())
    if n <= 256:
        combos = [dict(zip(keys, vals, strict=True)) for vals in itertools.product(*axes.values())]
    else:
        first = {k: v[0] for k, v in axes.items()}
        combos = [{**first, k: x} for k, vs in axes.items() for x in vs]
    with tempfile.TemporaryDirectory() as tmp:
        for config in combos:
            try:
                train.plan(trial_args(config, Path(tmp)))
            except train.UsageError as exc:
                shown = ", ".join(f"{k}={v!r}" for k, v in config.items())
                raise train.UsageError(f"the trial {shown}: {exc}") from None


def run_trial(config: dict[str, Any], experiment_dir: str | None = None) -> None:
    """The Tune trainable: one ``train.run`` call, then the evaluation, reported with the agent as checkpoint.

    ``experiment_dir`` (local storage) is where the trial folder lives for good: ``train.py`` writes there
    directly, so a restored trial finds its checkpoints. Tune's own ``get_trial_dir()`` is a per-session
    staging folder after a restore (``/tmp/ray/session_*/artifacts/...``), synced to storage later; with
    remote storage it is the only choice.
    """
    from ray import tune

    from agents.safe import SAFE_NAMES

    ctx = tune.get_context()
    staging = Path(ctx.get_trial_dir())
    trial_dir = Path(experiment_dir) / staging.name if experiment_dir else staging
    trial_dir.mkdir(parents=True, exist_ok=True)
    args = trial_args(config, trial_dir)
    model = _model_path(train.run(args))
    t_eval = time.time()
    metrics = evaluate_agent(model, json.loads(args.env_kwargs or "{}"))  # env.* and --set env_kwargs={...} alike
    run = json.loads((model.parent / "run.json").read_text())
    # the training's wall time over all its sessions (run.json: a restored trial's earlier ones too) + this evaluation
    wall = float(run.get("wall_time_s") or 0.0) + time.time() - t_eval
    metrics.update(num_timesteps=float(run.get("num_timesteps") or 0), wall_time_s=wall)
    with tempfile.TemporaryDirectory() as tmp:
        # The checkpoint holds the agent as agents/pretrained/* lays it out, not train.py's resume state.
        for name in ("model.zip", "model.vecnormalize.pkl", *SAFE_NAMES, "run.json", "evaluations.npz"):
            if (model.parent / name).is_file():
                shutil.copy2(model.parent / name, Path(tmp) / name)
        (Path(tmp) / "sweep_trial.json").write_text(
            json.dumps({"trial_id": ctx.get_trial_id(), "config": config, "metrics": metrics}, indent=2) + "\n"
        )
        tune.report(metrics, checkpoint=tune.Checkpoint.from_directory(tmp))


# --------------------------------------------------------------------------- the search space
def _value(raw: str) -> Any:
    try:
        return json.loads(raw)
    except json.JSONDecodeError:
        return raw


def _split(item: str) -> tuple[str, str]:
    key, sep, raw = item.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {item!r}")
    return key.strip(), raw


def _split_values(raw: str) -> list[Any]:
    """``1e-4,3e-4`` -> [1e-4, 3e-4]; commas inside brackets stay (``[32,32],[64,64]``)."""
    parts, depth, cur = [], 0, ""
    for ch in raw:
        depth += ch in "[{"
        depth -= ch in "]}"
        if ch == "," and depth == 0:
            parts.append(cur)
            cur = ""
        else:
            cur += ch
    parts.append(cur)
    return [_value(p) for p in parts]


def _sampler(raw: str) -> Any:
    from ray import tune

    kind, *bounds = raw.split(":")
    if kind in ("uniform", "loguniform", "randint"):
        lo, hi = (_value(b) for b in bounds)
        return getattr(tune, kind)(lo, hi)
    if kind == "choice":
        return tune.choice(_split_values(":".join(bounds)))
    raise argparse.ArgumentTypeError(f"unknown sampler {kind!r}: uniform:a:b, loguniform:a:b, randint:a:b, choice:x,y")


def param_space(grid: Sequence[str], fixed: Sequence[str], sample: Sequence[str]) -> dict[str, Any]:
    """Tune's ``param_space``: ``--grid`` as ``grid_search`` (all combinations), ``--sample`` as samplers."""
    from ray import tune

    space: dict[str, Any] = {}
    for item in fixed:
        k, raw = _split(item)
        space[k] = _value(raw)
    for item in grid:
        k, raw = _split(item)
        space[k] = tune.grid_search(_split_values(raw))
    for item in sample:
        k, raw = _split(item)
        space[k] = _sampler(raw)
    return space


# --------------------------------------------------------------------------- results
def results_table(result_grid: Any, metric: str) -> list[dict[str, Any]]:
    """One row per trial: id, status, config, the mean metrics and the checkpoint path, best ``metric`` first."""
    rows = []
    for r in result_grid:
        m = r.metrics or {}
        # no metrics and no error: the trial had not finished when the sweep was stopped (Ctrl+C)
        status = "ERROR" if r.error else ("OK" if METRICS[0] in m else "UNFINISHED")
        row: dict[str, Any] = {"trial_id": m.get("trial_id", ""), "status": status}
        row.update({k: v for k, v in sorted((r.config or {}).items())})
        for k in (*METRICS, "num_timesteps", "wall_time_s"):
            row[k] = m.get(k, math.nan)
        row["checkpoint"] = r.checkpoint.path if r.checkpoint is not None else ""
        rows.append(row)

    def key(row: dict[str, Any]) -> float:
        v = row.get(metric, math.nan)
        return math.inf if v is None or (isinstance(v, float) and math.isnan(v)) else float(v)

    return sorted(rows, key=key)


def write_tables(rows: list[dict[str, Any]], folder: Path) -> tuple[Path, Path]:
    """``results.csv`` and ``results.md`` (the same rows) in ``folder``."""
    import csv

    cols: list[str] = []
    for row in rows:
        cols += [c for c in row if c not in cols]
    csv_path, md_path = folder / "results.csv", folder / "results.md"
    with csv_path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols)
        w.writeheader()
        w.writerows(rows)

    def fmt(v: Any) -> str:
        return f"{v:.4g}" if isinstance(v, float) else str(v)

    md_cols = [c for c in cols if c != "checkpoint"]
    lines = [
        "| " + " | ".join(md_cols) + " |",
        "|" + "---|" * len(md_cols),
        *("| " + " | ".join(fmt(r.get(c, "")) for c in md_cols) + " |" for r in rows),
    ]
    md_path.write_text(
        f"Sweep `{folder.name}`: {len(rows)} trials, mean over the evaluation plants "
        f"{', '.join(p['name'] for p in EVAL_PLANTS)} (sweep.py); written by `python sweep.py`.\n\n"
        + "\n".join(lines)
        + "\n"
    )
    return csv_path, md_path


def export_best(result_grid: Any, dest: Path, metric: str) -> Path:
    """Copy the checkpoint (the agent) of the trial with the lowest ``metric`` to ``dest``."""
    best = result_grid.get_best_result(metric=metric, mode="min", filter_nan_and_inf=True)
    if best.checkpoint is None:
        raise SystemExit(f"the best trial by {metric} has no checkpoint")
    if dest.exists():
        raise SystemExit(f"{dest} exists; remove it or choose another --export-best folder")
    with best.checkpoint.as_directory() as d:
        shutil.copytree(d, dest)
    return dest


# --------------------------------------------------------------------------- driver
def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2", help="grid axis (all combinations)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="the same value in every trial")
    p.add_argument("--sample", action="append", default=[], metavar="KEY=KIND:A:B", help="random-search axis")
    p.add_argument("--num-samples", type=int, default=1, help="samples of --sample (times the whole grid)")
    p.add_argument("--name", default="sweep", help="experiment name: folder <storage-path>/<name>")
    p.add_argument(
        "--storage-path", default=str(ROOT / "runs" / "sweeps"), help="experiment root (shared storage on a cluster)"
    )
    p.add_argument("--address", default=None, help="Ray cluster: auto or ray://host:port (default: local Ray)")
    p.add_argument("--num-cpus", type=int, default=None, help="local Ray only: CPUs to use (default: all)")
    p.add_argument("--cpus-per-trial", type=float, default=1.0, help="CPUs each trial reserves")
    p.add_argument("--metric", default="itae", choices=METRICS, help="what 'best' means (lowest wins)")
    p.add_argument("--export-best", default=None, metavar="DIR", help="copy the best trial's agent here")
    p.add_argument("--max-failures", type=int, default=1, help="retries of a failing trial")
    return p.parse_args(argv)


def init_ray(address: str | None, num_cpus: int | None) -> None:
    """Local Ray by default; ``address`` joins a cluster and ships this repo as the working directory."""
    import ray

    if address is None:
        # address="local": always a fresh Ray on this machine. A bare ray.init() joins any cluster it finds
        # (RAY_ADDRESS, or /tmp/ray/ray_current_cluster left by a `ray start`), and then refuses num_cpus.
        ray.init(address="local", num_cpus=num_cpus, include_dashboard=False, ignore_reinit_error=True)
        return
    excludes = [".venv", ".git", "runs", "agents/trained", "reports", "**/__pycache__"]
    ray.init(address=address, runtime_env={"working_dir": str(ROOT), "excludes": excludes})


def make_tuner(ns: argparse.Namespace, exp_dir: Path) -> Any:
    """A new :class:`ray.tune.Tuner`, or the restored one when ``exp_dir`` holds an experiment."""
    from ray import tune

    local = None if "://" in ns.storage_path else str(exp_dir)
    # by reference (sweep.run_trial), not pickled by value from __main__ when run as `python sweep.py`
    fn = importlib.import_module("sweep").run_trial if __name__ == "__main__" else run_trial
    trainable = tune.with_resources(tune.with_parameters(fn, experiment_dir=local), {"cpu": ns.cpus_per_trial})
    if tune.Tuner.can_restore(str(exp_dir)):
        note = "; --grid/--set/--sample are ignored, its stored space is used" if ns.grid or ns.set or ns.sample else ""
        print(f"restoring the experiment in {exp_dir} (Tuner.restore){note}", file=sys.stderr)
        return tune.Tuner.restore(str(exp_dir), trainable=trainable, resume_unfinished=True, resume_errored=True)
    return tune.Tuner(
        trainable,
        param_space=param_space(ns.grid, ns.set, ns.sample),
        tune_config=tune.TuneConfig(num_samples=ns.num_samples),
        run_config=tune.RunConfig(
            name=ns.name,
            storage_path=ns.storage_path,
            failure_config=tune.FailureConfig(max_failures=ns.max_failures),
            checkpoint_config=tune.CheckpointConfig(num_to_keep=1),
            verbose=1,
        ),
    )


def main(argv: list[str] | None = None) -> int:
    ns = parse_args(argv)
    if "://" not in ns.storage_path:
        ns.storage_path = str(Path(ns.storage_path).resolve())
    exp_dir = Path(ns.storage_path) / ns.name
    try:
        from ray import tune
    except ImportError:
        print('sweep.py: error: Ray Tune is not installed; pip install -e ".[sweep]"', file=sys.stderr)
        return 2
    if not tune.Tuner.can_restore(str(exp_dir)):  # a new experiment: every trial's arguments, before Ray starts
        try:
            if not (ns.grid or ns.set or ns.sample):
                raise train.UsageError(f"no experiment at {exp_dir} and no --grid/--set/--sample to start one")
            check_trials(param_space(ns.grid, ns.set, ns.sample))
        except (train.UsageError, ValueError, argparse.ArgumentTypeError) as exc:
            print(f"sweep.py: error: {exc}", file=sys.stderr)
            return 2
    # Trials import train.py and the repo's packages; a local Ray worker inherits PYTHONPATH.
    os.environ["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])
    init_ray(ns.address, ns.num_cpus)
    tuner = make_tuner(ns, exp_dir)
    result_grid = tuner.fit()
    rows = results_table(result_grid, ns.metric)
    if "://" not in ns.storage_path:
        csv_path, md_path = write_tables(rows, exp_dir)
        print(f"results: {csv_path} and {md_path}", file=sys.stderr)
    else:  # remote storage: the tables are written locally, under the experiment name
        local = ROOT / "runs" / "sweeps" / ns.name
        local.mkdir(parents=True, exist_ok=True)
        csv_path, md_path = write_tables(rows, local)
        print(f"results: {csv_path} and {md_path}", file=sys.stderr)
    errors = sum(r["status"] == "ERROR" for r in rows)
    unfinished = sum(r["status"] == "UNFINISHED" for r in rows)
    if unfinished:
        print(f"{unfinished} trial(s) unfinished: run the same command again to resume them", file=sys.stderr)
        return 2
    if ns.export_best:
        dest = export_best(result_grid, Path(ns.export_best), ns.metric)
        print(f"best trial by {ns.metric} exported to {dest}", file=sys.stderr)
    return 1 if errors else 0


if __name__ == "__main__":
    raise SystemExit(main())

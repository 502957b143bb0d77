"""Train a PPO or SAC agent on HydroSpeed-v0 (CleanRL-style: read it top to bottom).

    python train.py                                # PPO, defaults, then the benchmark report for it
    python train.py --algo sac --seed 1            # SAC, 50 000 steps
    python train.py --algo ppo --out agents/trained/ppo_seed0 --resume   # continue the last checkpoint

Outputs in ``--out``: ``model.zip`` (+ ``model.vecnormalize.pkl``), ``run.json`` (args, hyperparameters,
plant parameters, versions, wall time), ``evaluations.npz`` (EvalCallback), ``best_model.zip`` and
``checkpoints/`` (atomic; ``latest.json`` names the newest complete one). TensorBoard logs go to
``runs/<env>__<algo>__<seed>__<time>``.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import io
import json
import os
import shutil
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

#: Default budgets. Plain ``python train.py`` (PPO, 400k steps, then its report) took 1 min 58 s on the
#: 2-core machine (109 s of training); SAC runs about 8x fewer steps per second than PPO on CPU.
DEFAULT_TIMESTEPS = {"ppo": 400_000, "sac": 50_000}


@dataclass
class Args:
    algo: str = "ppo"
    """algorithm: ppo | sac"""
    timesteps: int | None = None
    """total environment steps to reach (a resumed run continues up to this total); default per algorithm"""
    seed: int = 0
    """seed of torch, numpy and the training plants (env i gets seed+i; evaluation plants seed+10000)"""
    n_envs: int | None = None
    """parallel training envs (default: the algorithm config's n_envs)"""
    out: str | None = None
    """output directory (default agents/trained/<algo>_seed<seed>)"""
    resume: bool = False
    """continue from the newest checkpoint in --out without losing steps"""
    eval_freq: int = 10_000
    """evaluate the deterministic policy every this many env steps (summed over envs)"""
    n_eval_episodes: int = 5
    """episodes per evaluation (each on its own randomised plant)"""
    checkpoint_freq: int = 20_000
    """write an atomic checkpoint every this many env steps"""
    env_id: str = "HydroSpeed-v0"
    """Gymnasium id (any Box-action env works, e.g. Pendulum-v1 for debugging)"""
    env_kwargs: str = "{}"
    """JSON dict of env keyword arguments (reward weights, ranges, ...) on top of the config's env_kwargs"""
    residual: str = ""
    """residual RL: the PID base the agent corrects (tuned_pid | tuned_pid_robust | default_pid); empty: plain RL"""
    residual_scale: float = 0.3
    """residual RL: action = clip(a_pid + scale * a_agent, -1, 1)"""
    hp: list[str] = field(default_factory=list)
    """hyperparameter overrides of agents/config.py, e.g. --hp learning_rate=1e-3 --hp net_arch=[32,32]"""
    report: bool = True
    """after training, write the benchmark report for this agent into --report-dir (--no-report skips it)"""
    report_dir: str | None = None
    """where the post-training report goes (default <out>/report, so reports/ is not overwritten)"""
    report_plants: int = 100
    """held-out plants in the post-training report"""
    progress: bool = True
    """show a tqdm/rich progress bar"""
    torch_threads: int = 1
    """torch CPU threads (the small MLPs gain nothing from more; the machine is shared)"""
    verbose: int = 0
    """SB3 verbosity"""
    runs_dir: str = "runs"
    """root of the TensorBoard logs: <runs-dir>/<env>__<algo>__<seed>__<time>"""


def _field_docs(cls: type) -> dict[str, str]:
    """The docstring under each field of a dataclass (CleanRL style), for the --help text."""
    tree = ast.parse(inspect.getsource(cls))
    body = tree.body[0].body  # type: ignore[attr-defined]
    docs: dict[str, str] = {}
    for node, nxt in zip(body, body[1:], strict=False):
        if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            if isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant) and isinstance(nxt.value.value, str):
                docs[node.target.id] = nxt.value.value
    return docs


def parse_args(argv: list[str] | None = None) -> Args:
    """Build the argparse CLI from the ``Args`` dataclass."""
    docs = _field_docs(Args)
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    for f in dataclasses.fields(Args):
        flag = "--" + f.name.replace("_", "-")
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()  # type: ignore[misc]
        help_ = f"{docs.get(f.name, '')} (default: {default})"
        if f.type in ("bool", bool):
            parser.add_argument(flag, dest=f.name, action=argparse.BooleanOptionalAction, default=default, help=help_)
        elif f.name == "hp":
            parser.add_argument(flag, dest=f.name, action="append", default=[], metavar="KEY=VALUE", help=help_)
        else:
            kind = {"int | None": int, "str | None": str, "int": int, "str": str, "float": float}[str(f.type)]
            parser.add_argument(flag, dest=f.name, type=kind, default=default, help=help_)
    ns = parser.parse_args(argv)
    args = Args(**vars(ns))
    args.algo = args.algo.lower()
    if args.algo not in DEFAULT_TIMESTEPS:
        parser.error(f"--algo must be one of {sorted(DEFAULT_TIMESTEPS)}, got {args.algo!r}")
    return args


def _parse_hp(items: list[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for item in items:
        key, _, raw = item.partition("=")
        try:
            value = json.loads(raw)
        except json.JSONDecodeError:
            value = raw
        out[key.strip()] = tuple(value) if isinstance(value, list) else value
    return out


def versions() -> dict[str, str]:
    """Versions of the packages that determine a result (:func:`hydro_gym.provenance.versions`)."""
    from hydro_gym.provenance import versions as _versions

    return _versions()


def _atomic_write_bytes(path: Path, data: bytes) -> None:
    tmp = path.with_name("." + path.name + ".tmp")
    with tmp.open("wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def _atomic_json(path: Path, obj: Any) -> None:
    _atomic_write_bytes(path, (json.dumps(obj, indent=2, default=str) + "\n").encode())


def _make_checkpoint_callback(directory: Path, save_freq: int, keep: int = 2) -> Any:
    from stable_baselines3.common.callbacks import BaseCallback

    class AtomicCheckpointCallback(BaseCallback):
        """Checkpoint model, VecNormalize stats and (SAC) replay buffer, atomically.

        Each checkpoint is written into its own ``<steps>_steps/`` folder, every file via a temporary
        file and ``os.replace``; only then does ``latest.json`` (also replaced atomically) point at it.
        A crash mid-write therefore leaves the previous checkpoint intact and named. Saving happens
        at the start of a rollout, i.e. after the previous gradient update, so the saved weights and
        ``num_timesteps`` agree and a resumed run loses no steps.
        """

        def __init__(self) -> None:
            super().__init__()
            self.last_saved = -1

        def _on_training_start(self) -> None:
            self.last_saved = self.num_timesteps

        def _on_rollout_start(self) -> None:
            if self.num_timesteps - self.last_saved >= save_freq:
                self.save()

        def _on_step(self) -> bool:
            return True

        def _on_training_end(self) -> None:
            if self.num_timesteps != self.last_saved:
                self.save()

        def save(self) -> None:
            steps = int(self.num_timesteps)
            folder = directory / f"{steps}_steps"
            folder.mkdir(parents=True, exist_ok=True)
            buf = io.BytesIO()
            self.model.save(buf)
            _atomic_write_bytes(folder / "model.zip", buf.getvalue())
            vn = self.model.get_vec_normalize_env()
            if vn is not None:
                tmp = folder / ".model.vecnormalize.pkl.tmp"
                vn.save(str(tmp))
                os.replace(tmp, folder / "model.vecnormalize.pkl")
            if hasattr(self.model, "replay_buffer") and self.model.replay_buffer is not None:
                buf = io.BytesIO()
                self.model.save_replay_buffer(buf)  # type: ignore[attr-defined]
                _atomic_write_bytes(folder / "replay_buffer.pkl", buf.getvalue())
            _atomic_json(directory / "latest.json", {"folder": folder.name, "num_timesteps": steps})
            self.last_saved = steps
            old = sorted((p for p in directory.glob("*_steps") if p.is_dir()), key=lambda p: int(p.name.split("_")[0]))
            for p in old[:-keep]:
                shutil.rmtree(p, ignore_errors=True)

    return AtomicCheckpointCallback()


def latest_checkpoint(out: Path) -> Path | None:
    """Folder of the newest complete checkpoint under ``out/checkpoints``, or None."""
    latest = out / "checkpoints" / "latest.json"
    if not latest.is_file():
        return None
    folder = out / "checkpoints" / json.loads(latest.read_text())["folder"]
    return folder if (folder / "model.zip").is_file() else None


def plant_description(env_kwargs: dict[str, Any]) -> dict[str, Any]:
    """The base plant parameters and the env settings (randomisation ranges etc.) of a run."""
    try:
        from hydro_gym.params import PlantParams

        base = {k: v for k, v in dataclasses.asdict(PlantParams()).items() if not k.startswith("_")}
    except Exception as exc:  # the debug envs (Pendulum) have no plant
        base = {"error": repr(exc)}
    return {"base_params": base, "env_kwargs": env_kwargs}


def train(args: Args) -> Path:
    """Train (or resume) one agent; returns the path of the saved final model."""
    import torch
    from stable_baselines3.common.callbacks import CallbackList, EvalCallback, ProgressBarCallback
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.utils import set_random_seed
    from stable_baselines3.common.vec_env import VecNormalize

    import hydro_gym  # noqa: F401  (registers HydroSpeed-v0)
    from agents.config import as_dict, config_for
    from agents.factory import ALGO_CLASSES, make_model, make_vec_env, save_agent

    t0 = time.time()
    # ---- seeding and settings ----
    torch.set_num_threads(args.torch_threads)
    set_random_seed(args.seed)
    cfg = config_for(args.algo, **_parse_hp(args.hp))
    n_envs = args.n_envs or cfg.n_envs
    total = args.timesteps if args.timesteps is not None else DEFAULT_TIMESTEPS[args.algo]
    env_kwargs = {**dict(cfg.env_kwargs), **json.loads(args.env_kwargs)}
    out = Path(args.out or f"agents/trained/{args.algo}_seed{args.seed}")
    out.mkdir(parents=True, exist_ok=True)
    run_name = f"{args.env_id.split(':')[-1]}__{args.algo}__{args.seed}__{int(t0)}"
    run_dir = Path(args.runs_dir) / run_name

    # ---- envs: training plants seed+i, evaluation plants seed+10000+i (never the benchmark's) ----
    residual = None
    if args.residual:
        from agents.residual import base_gains

        residual = {"base": args.residual, "scale": args.residual_scale, "gains": base_gains(args.residual)}
        if args.resume and (out / "run.json").is_file():  # keep the gains the run started with
            residual = json.loads((out / "run.json").read_text()).get("residual") or residual
    venv = make_vec_env(
        args.env_id,
        n_envs,
        args.seed,
        env_kwargs,
        normalize_obs=cfg.normalize_obs,
        normalize_reward=cfg.normalize_reward,
        gamma=cfg.gamma,
        residual=residual,
        itae_weight=cfg.itae_weight,
    )
    eval_env = make_vec_env(
        args.env_id,
        1,
        args.seed + 10_000,
        env_kwargs,
        normalize_obs=cfg.normalize_obs,
        normalize_reward=False,
        gamma=cfg.gamma,
        training=False,
        residual=residual,
        itae_weight=cfg.itae_weight,
    )

    if not (out / "run.json").is_file():  # a stub, so checkpoints of a running job can be loaded as controllers
        _atomic_json(
            out / "run.json",
            {
                "args": dataclasses.asdict(args),
                "algo": args.algo,
                "residual": residual,
                "num_timesteps": None,
                "wall_time_s": 0.0,
            },
        )

    # ---- model: fresh, or the newest checkpoint ----
    ckpt = latest_checkpoint(out) if args.resume else None
    if args.resume and ckpt is None:
        print(f"--resume: no checkpoint in {out / 'checkpoints'}, starting fresh", file=sys.stderr)
    if ckpt is not None:
        if isinstance(venv, VecNormalize):
            stats = ckpt / "model.vecnormalize.pkl"
            venv = VecNormalize.load(str(stats), venv.venv)
            venv.training, venv.norm_reward = True, cfg.normalize_reward
        model = ALGO_CLASSES[args.algo].load(ckpt / "model.zip", env=venv, device="cpu")
        if (ckpt / "replay_buffer.pkl").is_file():
            model.load_replay_buffer(ckpt / "replay_buffer.pkl")  # type: ignore[attr-defined]
        print(f"resuming from {ckpt} at {model.num_timesteps} steps", file=sys.stderr)
    else:
        model = make_model(args.algo, venv, args.seed, cfg, verbose=args.verbose)
    model.set_logger(configure(str(run_dir), ["tensorboard", "csv"]))

    # ---- callbacks: atomic checkpoints, evaluation, progress bar ----
    eval_cb = EvalCallback(
        eval_env,
        n_eval_episodes=args.n_eval_episodes,
        eval_freq=max(args.eval_freq // n_envs, 1),
        log_path=str(out),
        best_model_save_path=str(out),
        deterministic=True,
        verbose=0,
    )
    prev_evals = out / "evaluations.npz"
    if ckpt is not None and prev_evals.is_file():  # keep the learning curve of the earlier part of the run
        with np.load(prev_evals) as d:
            keep = d["timesteps"] <= model.num_timesteps
            eval_cb.evaluations_timesteps = [int(t) for t in d["timesteps"][keep]]
            eval_cb.evaluations_results = [list(r) for r in d["results"][keep]]
            eval_cb.evaluations_length = [list(r) for r in d["ep_lengths"][keep]]
    callbacks = [_make_checkpoint_callback(out / "checkpoints", args.checkpoint_freq), eval_cb]
    if args.progress:
        callbacks.append(ProgressBarCallback())

    # ---- the loop ----
    remaining = max(total - model.num_timesteps, 0)
    if remaining > 0:
        model.learn(total_timesteps=remaining, callback=CallbackList(callbacks), reset_num_timesteps=ckpt is None)
    model_path = save_agent(model, out / "model.zip")

    # ---- provenance ----
    prev_run = json.loads((out / "run.json").read_text()) if ckpt is not None else {}
    _atomic_json(
        out / "run.json",
        {
            "args": dataclasses.asdict(args),
            "command": " ".join(["python", "train.py", *sys.argv[1:]]) if __name__ == "__main__" else None,
            "algo": args.algo,
            "env_id": args.env_id,
            "config": as_dict(cfg),
            "n_envs": n_envs,
            "residual": residual,
            "num_timesteps": int(model.num_timesteps),
            "plant": plant_description(env_kwargs),
            "versions": versions(),
            "wall_time_s": round(time.time() - t0, 1) + float(prev_run.get("wall_time_s", 0.0)),
            "tensorboard_dir": str(run_dir),
            "resumed_from": str(ckpt) if ckpt is not None else None,
        },
    )
    venv.close()
    eval_env.close()
    print(f"saved {model_path} after {model.num_timesteps} steps in {time.time() - t0:.0f} s", file=sys.stderr)
    return model_path


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    model_path = train(args)
    if args.report and args.env_id.split(":")[-1] == "HydroSpeed-v0":
        from report import benchmark

        report_dir = Path(args.report_dir or model_path.parent / "report")
        other = "sac" if args.algo == "ppo" else "ppo"
        # The report of this agent alone against the PIDs (``--{other}`` with no paths: no shipped agents).
        benchmark.main(
            [
                f"--{args.algo}",
                str(model_path),
                f"--{other}",
                "--out",
                str(report_dir),
                "--n-plants",
                str(args.report_plants),
            ]
        )
        print(f"report written to {report_dir / 'benchmark.md'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

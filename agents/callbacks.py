"""What a training session runs beside SB3's loop: evaluation, best model, exact checkpoints, run.json, logs.

:func:`training_callbacks` builds them for one session (a resumed session gets their counters and evaluation
history back from its checkpoint); :func:`attach_logger` gives the model its TensorBoard and CSV output.
"""

from __future__ import annotations

import io
import math
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, EvalCallback, ProgressBarCallback
from stable_baselines3.common.logger import (
    CSVOutputFormat,
    HParam,
    HumanOutputFormat,
    Logger,
    TensorBoardOutputFormat,
)

from agents import checkpoint as ckpt_lib
from agents.config import PPOConfig, SACConfig, as_dict
from agents.factory import save_agent
from agents.plan import is_hydro
from agents.policy import SB3Controller
from agents.run_dir import RunRecord
from agents.schedules import StdSchedule
from agents.spec import AgentSpec

__all__ = ["AfterEval", "SaveBest", "Heartbeat", "Callbacks", "training_callbacks", "attach_logger", "log_hparams"]

#: The control metrics of every evaluation (``evaluations.npz``, TensorBoard ``eval/<name>``).
CONTROL_METRICS = ("itae", "overshoot_pct", "settling_time_s", "rms_action_change")
#: The EvalCallback's state a checkpoint keeps (SB3's lists and the control metrics of each evaluation).
_EVAL_STATE = ("evaluations_timesteps", "evaluations_results", "evaluations_length", "evaluations_successes",
               "best_mean_reward", "last_mean_reward", "evaluations_control")  # fmt: skip


class AfterEval(BaseCallback):
    """Run after each SB3 evaluation: ``evaluations.npz`` (atomic), control metrics to TensorBoard, run.json.

    The control metrics (ITAE, overshoot, settling time, rms action change: the benchmark's scorer) are
    measured on the evaluation plants (env seeds ``seed + 10000 + k``), the same ones every evaluation, in a
    separate env, so the evaluation env and every generator of the training stay untouched.
    """

    def __init__(self, out: Path, record: RunRecord, metrics_env: Any, seeds: list[int]) -> None:
        super().__init__()
        self.out, self.record, self.metrics_env, self.seeds = out, record, metrics_env, seeds

    def _means(self, ev: EvalCallback) -> dict[str, float]:
        from hydro_gym.benchmark.scoring import score
        from hydro_gym.benchmark.suites import Suite
        from hydro_gym.controllers import rollout

        if self.metrics_env is None:
            return {}
        # the model on raw observations, normalised with the evaluation env's statistics (SB3 syncs them)
        policy = SB3Controller(self.model, ev.eval_env if hasattr(ev.eval_env, "obs_rms") else None)  # type: ignore[arg-type]
        plants = Suite("evaluation", "training's evaluation plants", {}, [{} for _ in self.seeds], seeds=self.seeds)
        rows = [score(rollout(self.metrics_env, policy, seed=s), plants, i) for i, s in enumerate(self.seeds)]
        means: dict[str, float] = {}
        for name in CONTROL_METRICS:
            vals = [r[name] for r in rows if name in r and math.isfinite(r[name])]
            means[name] = float(np.mean(vals)) if vals else math.nan
            if vals:
                self.logger.record(f"eval/{name}", means[name])
        return means

    def _on_step(self) -> bool:
        ev: EvalCallback = self.parent  # type: ignore[assignment]
        # the control metrics of every evaluation so far (a learning curve in ITAE, not only in return);
        # kept on the EvalCallback beside SB3's own lists, so a checkpoint saves and restores them alike
        history: list[dict[str, float]] = getattr(ev, "evaluations_control", [])
        history.append(self._means(ev))
        ev.evaluations_control = history  # type: ignore[attr-defined]
        buf = io.BytesIO()
        arrays: dict[str, Any] = {
            "timesteps": np.array(ev.evaluations_timesteps),
            "results": np.array(ev.evaluations_results),
            "ep_lengths": np.array(ev.evaluations_length),
            **{name: np.array([h.get(name, math.nan) for h in history]) for name in CONTROL_METRICS},
        }
        np.savez(buf, **arrays)
        ckpt_lib.atomic_write_bytes(self.out / "evaluations.npz", buf.getvalue())
        self.record.write(self.num_timesteps)
        return True


class SaveBest(BaseCallback):
    """``best_model.zip`` and its own ``best_model.vecnormalize.pkl`` (atomic), on each new best evaluation."""

    def __init__(self, out: Path) -> None:
        super().__init__()
        self.out = out

    def _on_step(self) -> bool:
        save_agent(self.model, self.out / "best_model.zip")
        return True


class Heartbeat(BaseCallback):
    """Keeps ``run.json``'s wall time of this session current (at most every 10 s)."""

    def __init__(self, record: RunRecord) -> None:
        super().__init__()
        self.record = record

    def _on_rollout_start(self) -> None:
        self.record.write(self.num_timesteps, force=False)

    def _on_step(self) -> bool:
        return True


@dataclass
class Callbacks:
    """The callbacks of one session and the scratch folder of SB3's own (non-atomic) evaluation file."""

    items: list[BaseCallback]
    eval_cb: EvalCallback | None
    scratch: tempfile.TemporaryDirectory[str]

    def close(self) -> None:
        """Remove the scratch folder."""
        self.scratch.cleanup()


def _evaluation(
    out: Path, record: RunRecord, spec: AgentSpec, s: dict[str, Any], eval_env: Any, scratch: str
) -> EvalCallback:
    """SB3's evaluation every ``eval_freq`` env steps, with the best model and the control metrics after it."""
    metrics_env = spec.env_fn()() if is_hydro(s["env_id"]) else None
    seeds = [s["seed"] + 10_000 + k for k in range(s["n_eval_episodes"])]
    eval_cb = EvalCallback(
        eval_env,
        n_eval_episodes=s["n_eval_episodes"],
        eval_freq=max(s["eval_freq"] // s["n_envs"], 1),
        log_path=scratch,
        callback_on_new_best=SaveBest(out),
        callback_after_eval=AfterEval(out, record, metrics_env, seeds),
        deterministic=True,
        verbose=0,
    )
    eval_cb.evaluations_control = []  # type: ignore[attr-defined]  # AfterEval's metrics per evaluation
    return eval_cb


def _restore(callbacks: list[BaseCallback], eval_cb: EvalCallback | None, state: dict[str, Any]) -> None:
    """A resumed session's callback counters and evaluation history, as its checkpoint saved them."""
    for cb, n in zip(callbacks, state["n_calls"], strict=False):
        cb.n_calls = n
    if eval_cb is not None:
        for k, v in state["eval"].items():
            setattr(eval_cb, k, v)
        ckpt_lib.restore_env_state(eval_cb.eval_env, state["eval_env"])


def training_callbacks(
    model: BaseAlgorithm,
    p: Any,
    spec: AgentSpec,
    cfg: PPOConfig | SACConfig,
    record: RunRecord,
    eval_env: Any,
    state: dict[str, Any] | None,
    keep: int,
    progress: bool,
) -> Callbacks:
    """The callbacks of a session of the plan ``p``: evaluation (+ best model, metrics), exact checkpoints,
    heartbeat, the std schedule, the progress bar; a resumed session's restored from ``state``."""
    s, out = p.settings, p.out
    scratch = tempfile.TemporaryDirectory(prefix="train-eval-")
    eval_cb = _evaluation(out, record, spec, s, eval_env, scratch.name) if eval_env is not None else None
    callbacks: list[BaseCallback] = [eval_cb] if eval_cb is not None else []

    def extra_state() -> dict[str, Any]:
        extra: dict[str, Any] = {
            "elapsed_s": record.earlier_wall_time() + time.time() - record.t0,
            "n_calls": [cb.n_calls for cb in callbacks],
        }
        if eval_cb is not None:
            extra["eval"] = {k: getattr(eval_cb, k) for k in _EVAL_STATE}
            extra["eval_env"] = ckpt_lib.capture_env_state(eval_cb.eval_env)
        return extra

    checkpoint_cb = ckpt_lib.CheckpointCallback(
        out / "checkpoints",
        s["checkpoint_freq"],
        extra_state,
        keep=keep,
        on_saved=lambda folder: record.write(model.num_timesteps, last_checkpoint=folder.name),
    )
    callbacks += [checkpoint_cb, Heartbeat(record)]
    if isinstance(cfg, PPOConfig) and cfg.final_std > 0.0:
        callbacks.append(StdSchedule(math.exp(cfg.log_std_init), cfg.final_std, s["timesteps"]))
    if state is not None:
        _restore(callbacks, eval_cb, state)
    if progress:
        callbacks.append(ProgressBarCallback())
    return Callbacks(callbacks, eval_cb, scratch)


def attach_logger(model: BaseAlgorithm, tb_dir: Path, state: dict[str, Any] | None, verbose: int) -> None:
    """TensorBoard (appended across sessions) and a CSV per session (SB3 truncates its file), stdout if verbose."""
    csv_name = "progress.csv" if state is None else f"progress-from-{state['num_timesteps']}.csv"
    tb_dir.mkdir(parents=True, exist_ok=True)
    formats = [TensorBoardOutputFormat(str(tb_dir)), CSVOutputFormat(str(tb_dir / csv_name))]
    model.set_logger(Logger(str(tb_dir), formats + ([HumanOutputFormat(sys.stdout)] if verbose else [])))


def log_hparams(model: BaseAlgorithm, s: dict[str, Any], cfg: PPOConfig | SACConfig) -> None:
    """The run's settings and hyperparameters to TensorBoard's HParams tab."""
    hparams = {"algo": s["algo"], "seed": s["seed"], "n_envs": s["n_envs"], "timesteps": s["timesteps"]}
    hparams |= {k: (str(v) if isinstance(v, (list, tuple, dict)) else v) for k, v in as_dict(cfg).items()}
    model.logger.record(
        "hparams",
        HParam(hparams, {"eval/mean_reward": 0.0, "eval/itae": 0.0}),
        exclude=("stdout", "log", "json", "csv"),
    )

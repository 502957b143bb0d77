"""Train a PPO or SAC agent on the HydroSpeed tasks (CleanRL-style: read it top to bottom).

    python train.py                                   # PPO on the real drive (HydroSpeedReal-v0), then its report
    python train.py --algo sac --seed 1               # SAC on the real drive, 3 M steps (about 12 minutes)
    python train.py --out agents/trained/ppo_seed0    # an explicit output folder
    python train.py --out agents/trained/ppo_seed0 --resume   # continue its newest complete checkpoint

Output folder (``--out``; default ``runs/<env>__<algo>__<seed>__<unix time>`` under the repository root,
wherever the command is run from): ``model.zip`` (+ ``model.vecnormalize.pkl``), ``best_model.zip``
(+ ``best_model.vecnormalize.pkl``), ``evaluations.npz``, ``run.json`` (settings, hyperparameters, plant,
versions, wall time of every session), ``checkpoints/<steps>_steps/`` (see ``agents/checkpoint.py``) and
``tb/`` (TensorBoard, unless ``--tb-dir``). Every file is written to a temporary name and renamed.

A new run refuses a non-empty ``--out`` (``--resume`` continues it, ``--force`` moves it aside to
``<out>.old-<time>``). One run per folder: a run holds an OS lock on ``<out>.lock`` for its life (its report
included), and a second run, ``--resume`` or ``--force`` on that folder is refused (``agents/run_dir.py``).
``--resume`` continues exactly: a run killed at any point after its first checkpoint and resumed ends with
the same weights, bit for bit, as an uninterrupted run (``agents/README.md``, Training).

Read top to bottom: 1. the arguments (``Args``; their checks and the run's plan in ``agents/plan.py``), 2. the
agent's spec (``agents/spec.py``, written once as ``agent.json``), 3. the envs built from it, 4. the model (fresh,
or resumed from ``agents/checkpoint.py``), 5. learning (callbacks in ``agents/callbacks.py``), 6. the report.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

import torch
import tyro
from stable_baselines3.common.callbacks import CallbackList
from stable_baselines3.common.utils import set_random_seed

import hydro_gym  # noqa: F401  (registers the HydroSpeed ids)
from agents import checkpoint as ckpt_lib
from agents import plan as plan_lib
from agents import run_dir
from agents.callbacks import attach_logger, log_hparams, training_callbacks
from agents.config import PPOConfig, SACConfig, steps_per_iteration
from agents.factory import ALGO_CLASSES, make_model, save_agent
from agents.plan import DEFAULT_TIMESTEPS, Plan, is_hydro
from agents.record import run_record
from agents.run_dir import UsageError
from agents.spec import AgentSpec, write_spec

__all__ = ["Args", "DEFAULT_TIMESTEPS", "Plan", "UsageError", "parse_args", "plan", "train", "run", "main"]

ROOT = Path(__file__).resolve().parent


# ============================================================================ 1. arguments
@dataclass
class Args:
    """Every option of ``train.py``. ``None`` means: the default for a new run, the run's own value on --resume."""

    algo: Literal["ppo", "sac"] | None = None
    """algorithm (default ppo; on --resume the run's, and another one is refused; the word None is refused)"""
    timesteps: int | None = None
    """total env steps to reach, >= 1, rounded up to whole rollouts as stderr says (default 12000000 (PPO),
    3000000 (SAC); on --resume the run's total)"""
    seed: int | None = None
    """seed of torch, numpy and the training plants (env i gets seed+i; evaluation plants seed+10000); default 0"""
    n_envs: int | None = None
    """parallel training envs, >= 1 (default 256 (PPO), 32 (SAC): the algorithm config's n_envs)"""
    vec: Literal["native", "dummy", "subproc"] | None = None
    """VecEnv: native (hydro_gym.sb3, batched), dummy (one process) or subproc; default native if installed"""
    out: str | None = None
    """output folder (default runs/<env>__<algo>__<seed>__<time> under the repository root)"""
    resume: bool = False
    """continue the newest complete checkpoint in --out (scanning if latest.json is missing or stale); refused
    while another run holds --out's lock"""
    force: bool = False
    """move a non-empty --out aside to <out>.old-<time> and start a new run there (nothing is deleted); refused
    while another run holds --out's lock"""
    eval_freq: int | None = None
    """evaluate the deterministic policy every this many env steps (summed over envs); 0: off;
    default 500000 (PPO), 150000 (SAC)"""
    n_eval_episodes: int | None = None
    """episodes per evaluation, >= 1 (each on its own randomised plant); default 10"""
    checkpoint_freq: int | None = None
    """env steps between checkpoints, >= 1 (PPO: rounded up to a rollout boundary);
    default 1000000 (PPO), 300000 (SAC)"""
    keep_checkpoints: int = 2
    """complete checkpoints kept, by step count (the newest is never removed); default 2"""
    env_id: str | None = None
    """Gymnasium id (default HydroSpeedReal-v0, the algorithm config's env_id, whose env_kwargs apply on it only;
    HydroSpeed-v1: ideal sensors; HydroSpeed-v0: the old reward; any Box-action env, e.g. Pendulum-v1)"""
    env_kwargs: str | None = None
    """JSON object of env keyword arguments on top of the config's env_kwargs, e.g. '{"w_overshoot": 2.0}'"""
    residual: str | None = None
    """residual RL: the base the agent corrects (a PID: tuned_pid | tuned_pid_robust | tuned_pid_fc | default_pid;
    or lqi_adaptive); default none"""
    residual_scale: float | None = None
    """residual RL: action = clip(a_pid + scale * a_agent, -1, 1); > 0, default 0.3"""
    hp: Annotated[tuple[str, ...], tyro.conf.UseAppendAction] = ()
    """hyperparameter override of agents/config.py, repeatable: --hp learning_rate=1e-3 --hp net_arch=[32,32]"""
    report: bool = True
    """after training, write the report of this agent against the PID baselines (--no-report skips it)"""
    report_dir: str | None = None
    """where the post-training report goes (default <out>/report, so reports/ is not overwritten)"""
    report_plants: int = 100
    """held-out plants in the post-training report, >= 1"""
    progress: bool = True
    """show a tqdm/rich progress bar"""
    torch_threads: int = 1
    """torch CPU threads, >= 1 (1: the small MLPs gain nothing from more, and a resume is bit-exact)"""
    verbose: int = 0
    """SB3 verbosity"""
    tb_dir: str | None = None
    """TensorBoard log folder (default <out>/tb)"""


def parse_args(argv: list[str] | None = None) -> Args:
    """The CLI, generated by tyro from ``Args`` (its errors exit with code 2)."""
    plan_lib.refuse_none(sys.argv[1:] if argv is None else list(argv), Args)
    return tyro.cli(Args, args=argv, description=__doc__)


def plan(args: Args) -> Plan:
    """Resolve the settings, check them and the output folder (:func:`agents.plan.plan`); writes nothing."""
    return plan_lib.plan(args, ROOT / "runs")


# ============================================================================ 2. the agent's spec
def _spec(p: Plan, previous: dict[str, Any] | None) -> tuple[PPOConfig | SACConfig, AgentSpec]:
    """The hyperparameters and the agent record (a resumed run keeps its own), the record written once."""
    cfg = plan_lib.run_config(p, previous)
    spec = plan_lib.agent_spec(p, cfg, previous)
    write_spec(p.out, spec)
    return cfg, spec


# ============================================================================ 3. the envs
def _envs(spec: AgentSpec, s: dict[str, Any]) -> tuple[Any, Any]:
    """Training plants seed+i, evaluation plants seed+10000+i (never the report's), both from the spec."""
    try:
        venv = spec.vec_env(s["n_envs"], s["seed"], s["vec"])
        # the training env's wrapper stack, frozen statistics (SB3's EvalCallback syncs them)
        eval_env = spec.vec_env(1, s["seed"] + 10_000, s["vec"], training=False) if s["eval_freq"] > 0 else None
    except (TypeError, ValueError, KeyError) as exc:  # the env's own validation of its keywords
        task = dict(spec.task)
        raise UsageError(f"--env-kwargs {s['env_kwargs']!r} (with the config's task {task}): {exc}") from None
    return venv, eval_env


# ============================================================================ 4. the model
def _model(p: Plan, cfg: PPOConfig | SACConfig, venv: Any, state: dict[str, Any] | None, args: Args) -> Any:
    """A fresh model, or the checkpoint with everything SB3 does not save itself; its logger attached."""
    s = p.settings
    if p.resume_from is not None:
        assert state is not None
        model = ckpt_lib.resume_model(ALGO_CLASSES[s["algo"]], p.resume_from, venv, state)
        print(f"resuming from {p.resume_from} at {model.num_timesteps} steps", file=sys.stderr)
    else:
        model = make_model(s["algo"], venv, s["seed"], cfg, verbose=args.verbose)
    attach_logger(model, Path(args.tb_dir) if args.tb_dir else p.out / "tb", state, args.verbose)
    return model


# ============================================================================ 5. learning
def _learn(model: Any, p: Plan, cfg: PPOConfig | SACConfig, callbacks: Any, state: dict[str, Any] | None) -> None:
    """The loop, to ``--timesteps``; the generators are restored last (loading a model reseeds them)."""
    s = p.settings
    if state is not None:
        ckpt_lib.restore_rng(model, state["rng"])
    remaining = s["timesteps"] - model.num_timesteps
    block = steps_per_iteration(cfg, s["n_envs"])
    if remaining > 0 and remaining % block:  # SB3 stops at the first whole rollout (SAC: env step) past it
        end = model.num_timesteps + -(-remaining // block) * block
        print(f"train.py: note: {s['algo']} takes {block} env steps at a time ({s['n_envs']} envs): "
              f"--timesteps {s['timesteps']} ends at {end}", file=sys.stderr)  # fmt: skip
    if remaining > 0:
        model.learn(remaining, callback=CallbackList(callbacks.items), reset_num_timesteps=p.resume_from is None)
    callbacks.close()


def train(p: Plan, args: Args) -> Path:
    """Train (or resume) one agent under the lock of its folder; returns the path of the saved final model."""
    with run_dir.hold(p.out):
        run_dir.check_unchanged(p.out, args.resume, args.force, run_dir.FolderPlan(p.resume_from, p.move_aside))
        folder = run_dir.RunFolder(p.out, p.move_aside)  # moved aside if --force, created
        try:
            return _train(p, args)
        except BaseException as exc:
            if p.resume_from is None and not ckpt_lib.checkpoint_folders(p.out / "checkpoints"):
                folder.clean_up()  # a new run that failed before its first checkpoint leaves what it found
            usage = run_dir.storage_error(exc, p.out)
            if usage is not None:
                raise usage from None
            raise


def _train(p: Plan, args: Args) -> Path:
    s = p.settings
    previous = run_dir.read_run_json(p.out) if p.resume_from is not None else None
    cfg, spec = _spec(p, previous)
    torch.set_num_threads(args.torch_threads)  # seeding: torch, numpy, python (SB3 seeds envs and action space)
    torch.use_deterministic_algorithms(True)
    set_random_seed(s["seed"])
    venv, eval_env = _envs(spec, s)
    for note in p.notes:
        print(note, file=sys.stderr)
    state = ckpt_lib.load_state(p.resume_from) if p.resume_from is not None else None
    command = " ".join(["python", "train.py", *sys.argv[1:]]) if __name__ == "__main__" else None
    tb_dir = Path(args.tb_dir) if args.tb_dir else p.out / "tb"
    record = run_record(p, spec, cfg, previous, state["num_timesteps"] if state else 0, tb_dir, command)
    try:
        model = _model(p, cfg, venv, state, args)
        callbacks = training_callbacks(model, p, spec, cfg, record, eval_env, state, args.keep_checkpoints,
                                       args.progress)  # fmt: skip
        log_hparams(model, s, cfg)
        _learn(model, p, cfg, callbacks, state)
    except BaseException:
        record.fail()  # never left "running", even on a full disk
        raise
    model_path = save_agent(model, p.out / "model.zip")
    record.session["status"] = "finished"
    record.write(model.num_timesteps)
    venv.close()
    if eval_env is not None:
        eval_env.close()
    print(f"saved {model_path} after {model.num_timesteps} steps in {time.time() - record.t0:.0f} s", file=sys.stderr)
    return model_path


# ============================================================================ 6. the report of this agent
def agent_label(settings: dict[str, Any]) -> str:
    """What the agent is: ``ppo``, ``sac``, ``ppo_residual``, ..."""
    return settings["algo"] + ("_residual" if settings["residual"] else "")


def write_report(model_path: Path, label: str, report_dir: Path, n_plants: int) -> None:
    """This agent alone against the registered baselines (PIDs, MPCs). The one call into ``report``."""
    from report.run import report_for_agent

    report_for_agent(
        model_path.parent, report_dir, n_plants=n_plants, command=" ".join(["python", "train.py", *sys.argv[1:]])
    )
    print(f"report on {label} written to {report_dir / 'benchmark.md'}", file=sys.stderr)


def run(args: Args) -> Path:
    """Check ``args`` and train: ``plan`` then ``train``, what ``python train.py`` does before its report.

    The entry point for drivers that run trainings as a library (``python sweep.py``);
    raises :class:`UsageError` on bad arguments, before any file is written.
    """
    return train(plan(args), args)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        p = plan(args)
        with run_dir.hold(p.out):  # held through the report, which writes into the run folder
            model_path = train(p, args)
            if args.report and is_hydro(p.settings["env_id"]):
                report_dir = Path(args.report_dir or p.out / "report")
                write_report(model_path, agent_label(p.settings), report_dir, args.report_plants)
    except UsageError as exc:
        print(f"train.py: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Train a PPO or SAC agent on HydroSpeed-v1 (or v0; CleanRL-style: read it top to bottom).

    python train.py                                   # PPO, defaults, then the report of this agent
    python train.py --algo sac --seed 1               # SAC, 3 M steps (about 15 minutes)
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
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import torch
import tyro
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, EvalCallback, ProgressBarCallback
from stable_baselines3.common.logger import (
    CSVOutputFormat,
    HParam,
    HumanOutputFormat,
    Logger,
    TensorBoardOutputFormat,
)
from stable_baselines3.common.utils import set_random_seed

import hydro_gym  # noqa: F401  (registers the HydroSpeed ids)
from agents import checkpoint as ckpt_lib
from agents import run_dir
from agents.config import ALGOS, PPOConfig, as_dict, config_for, steps_per_iteration
from agents.config import from_dict as config_from_dict
from agents.factory import ALGO_CLASSES, default_vec, make_env_fn, make_model, make_vec_env, save_agent
from agents.run_dir import RunRecord, UsageError
from agents.schedules import StdSchedule
from hydro_gym.envs.config import VERSIONS, version_kwargs

ROOT = Path(__file__).resolve().parent

#: Default budgets: PPO trains in about 6-7 minutes on one core of the 2-core machine (256 native envs at
#: 25-30 k steps/s), so ``python train.py`` with its report stays within 10 minutes; SAC (32 envs at about
#: 3-4 k steps/s) takes about 15 minutes for its 3 M steps (agents/README.md).
DEFAULT_TIMESTEPS = {"ppo": 6_000_000, "sac": 3_000_000}
#: Default evaluation and checkpoint periods [env steps]: 20 evaluations per default run (the learning curve
#: the report tests for flatness), and a checkpoint every 10 % (SAC's holds its replay buffer, ~100 MB).
DEFAULT_EVAL_FREQ = {"ppo": 500_000, "sac": 150_000}
DEFAULT_CHECKPOINT_FREQ = {"ppo": 1_000_000, "sac": 300_000}


@dataclass
class Args:
    """Every option of ``train.py``. ``None`` means: the default for a new run, the run's own value on --resume."""

    algo: Literal["ppo", "sac"] | None = None
    """algorithm (default ppo; on --resume the run's, and another one is refused; the word None is refused)"""
    timesteps: int | None = None
    """total env steps to reach, >= 1, rounded up to whole rollouts as stderr says (default 6000000 (PPO),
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
    """Gymnasium id (default HydroSpeed-v1, the current task; HydroSpeed-v0: the old reward; any Box-action env,
    e.g. Pendulum-v1)"""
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


#: The settings a run is made of. A resumed run takes them from its run.json; passing another value is refused.
RUN_SETTINGS = (
    "algo", "seed", "n_envs", "vec", "eval_freq", "n_eval_episodes", "checkpoint_freq", "env_id", "env_kwargs",
    "residual", "residual_scale", "hp",
)  # fmt: skip
#: Settings added after runs were recorded without them, with the value those runs had (none today).
_SETTING_DEFAULTS: dict[str, Any] = {}


# ============================================================================ 1. arguments
def parse_args(argv: list[str] | None = None) -> Args:
    """The CLI, generated by tyro from ``Args`` (its errors exit with code 2)."""
    _refuse_none(sys.argv[1:] if argv is None else list(argv))
    return tyro.cli(Args, args=argv, description=__doc__)


def _parse_env_kwargs(text: str) -> dict[str, Any]:
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise UsageError(f"--env-kwargs is not valid JSON ({exc.msg} at character {exc.pos}): {text!r}") from None
    if not isinstance(value, dict):
        raise UsageError(f"--env-kwargs must be a JSON object like '{{\"w_overshoot\": 2.0}}', got {text!r}")
    return value


def _same_kind(value: Any, default: Any) -> bool:
    """Whether an ``--hp`` value can replace ``default`` (an int where a float is expected, never a bool)."""
    if isinstance(default, bool) or isinstance(value, bool):
        return isinstance(value, bool) and isinstance(default, bool)
    if isinstance(default, float):
        return isinstance(value, (int, float))
    return isinstance(value, type(default))


def _parse_hp(algo: str, items: tuple[str, ...] | list[str]) -> dict[str, Any]:
    fields = {f.name: f for f in dataclasses.fields(ALGOS[algo])}
    defaults = dataclasses.asdict(ALGOS[algo]())
    out: dict[str, Any] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        key = key.strip()
        if not sep:
            raise UsageError(f"--hp expects KEY=VALUE, got {item!r}")
        if key not in fields:
            raise UsageError(f"--hp {key!r} is not a hyperparameter of {algo}; valid: {', '.join(sorted(fields))}")
        try:
            value = json.loads(raw)
        except json.JSONDecodeError:
            value = raw
        want = defaults[key]
        if isinstance(want, tuple):
            value = tuple(value) if isinstance(value, list) else value
        if not _same_kind(value, want):
            raise UsageError(f"--hp {key}={raw!r}: expected a {type(want).__name__} like {want!r}")
        out[key] = float(value) if isinstance(want, float) else value
    try:
        config_for(algo, **out)  # the range of every field (agents.config.RANGES)
    except ValueError as exc:
        raise UsageError(f"--hp {exc}") from None
    return out


def _check_env(env_id: str, env_kwargs: dict[str, Any]) -> None:
    """The id is registered (a ``module:`` prefix imported first) and a HydroSpeed task accepts the keywords."""
    import importlib

    import gymnasium

    module, _, name = env_id.rpartition(":")
    try:
        if module:
            importlib.import_module(module)
        gymnasium.spec(name)
    except (ImportError, gymnasium.error.Error):
        raise UsageError(
            f"--env-id {env_id!r} is not a registered Gymnasium id; the HydroSpeed ids: {', '.join(sorted(VERSIONS))}"
        ) from None
    _env_dt(env_id, env_kwargs)


_NONE_OPTIONS = {"--" + f.name.replace("_", "-") for f in dataclasses.fields(Args) if f.default is None}


def _refuse_none(argv: list[str]) -> None:
    """tyro reads the word None as "not given" for an optional option; a value the user typed must be a value."""
    for k, tok in enumerate(argv):
        flag, eq, value = tok.partition("=")
        if not eq:
            value = argv[k + 1] if k + 1 < len(argv) else ""
        if flag in _NONE_OPTIONS and value == "None":
            print(f"train.py: error: {flag} None: None is not a value; leave {flag} out for its default",
                  file=sys.stderr)  # fmt: skip
            raise SystemExit(2)


def _check_ranges(s: dict[str, Any], args: Args) -> None:
    """Every numeric setting in range, before anything is written."""
    rules = [
        ("timesteps", s["timesteps"], s["timesteps"] >= 1, ">= 1"),
        ("n-envs", s["n_envs"], s["n_envs"] >= 1, ">= 1"),
        ("seed", s["seed"], 0 <= s["seed"] < 2**32 - 20_000, ">= 0 and < 2**32 - 20000"),
        ("eval-freq", s["eval_freq"], s["eval_freq"] >= 0, ">= 0 (0: no evaluation)"),
        ("n-eval-episodes", s["n_eval_episodes"], s["n_eval_episodes"] >= 1, ">= 1"),
        ("checkpoint-freq", s["checkpoint_freq"], s["checkpoint_freq"] >= 1, ">= 1"),
        ("residual-scale", s["residual_scale"], math.isfinite(s["residual_scale"]) and s["residual_scale"] > 0, "> 0"),
        ("keep-checkpoints", args.keep_checkpoints, args.keep_checkpoints >= 1, ">= 1"),
        ("report-plants", args.report_plants, args.report_plants >= 1, ">= 1"),
        ("torch-threads", args.torch_threads, args.torch_threads >= 1, ">= 1"),
    ]
    for name, value, ok, want in rules:
        if not ok:
            raise UsageError(f"--{name} must be {want}, got {value}")


@dataclass
class Plan:
    """What ``train`` will do, decided before any file is written."""

    settings: dict[str, Any]
    out: Path
    resume_from: Path | None = None
    move_aside: bool = False
    notes: list[str] = dataclasses.field(default_factory=list)


def plan(args: Args) -> Plan:
    """Resolve the settings, check them and the output folder; raises :class:`UsageError`, writes nothing."""
    given = {k: getattr(args, k) for k in RUN_SETTINGS}
    out = Path(args.out).expanduser().resolve() if args.out else None
    folder = run_dir.plan_folder(out, args.resume, args.force)
    resume_from, move_aside, notes = folder.resume_from, folder.move_aside, folder.notes
    if resume_from is not None:
        assert out is not None
        run = run_dir.read_run_json(out)
        recorded = run.get("settings")
        if not isinstance(recorded, dict):
            raise UsageError(
                f"cannot resume {out}: {out / 'run.json'} has no 'settings' (written by an older train.py?)"
            )
        if given["algo"] is not None and given["algo"] != recorded["algo"]:
            raise UsageError(
                f"--algo {given['algo']} does not match the run in {out}, which is {recorded['algo']} (run.json); "
                f"drop --algo or pass --algo {recorded['algo']}"
            )
        for key in RUN_SETTINGS:
            mine = list(given[key]) if key == "hp" else given[key]
            theirs = recorded.get(key, _SETTING_DEFAULTS.get(key))
            if mine not in (None, []) and mine != theirs:
                flag = "--" + key.replace("_", "-")
                raise UsageError(f"{flag} {mine!r} differs from the run's {theirs!r} ({out / 'run.json'}); "
                                 "a resumed run keeps its settings")  # fmt: skip
        s = {**_SETTING_DEFAULTS, **recorded}
        s["timesteps"] = args.timesteps if args.timesteps is not None else recorded["timesteps"]
    else:
        algo = given["algo"] or "ppo"
        if algo not in ALGOS:  # the CLI's choices; a library caller (the sweep) may pass anything
            raise UsageError(f"--algo {algo!r} is not one of {', '.join(sorted(ALGOS))}")
        cfg = config_for(algo)
        s = {
            "algo": algo,
            "seed": 0 if given["seed"] is None else given["seed"],
            "n_envs": cfg.n_envs if given["n_envs"] is None else given["n_envs"],
            "vec": given["vec"] or default_vec(),
            "eval_freq": DEFAULT_EVAL_FREQ[algo] if given["eval_freq"] is None else given["eval_freq"],
            "n_eval_episodes": 10 if given["n_eval_episodes"] is None else given["n_eval_episodes"],
            "checkpoint_freq": (
                DEFAULT_CHECKPOINT_FREQ[algo] if given["checkpoint_freq"] is None else given["checkpoint_freq"]
            ),
            "env_id": given["env_id"] or "HydroSpeed-v1",
            "env_kwargs": given["env_kwargs"] or "{}",
            "residual": given["residual"] or "",
            "residual_scale": 0.3 if given["residual_scale"] is None else given["residual_scale"],
            "hp": list(given["hp"]),
            "timesteps": args.timesteps if args.timesteps is not None else DEFAULT_TIMESTEPS[algo],
        }
        if s["vec"] == "native" and s["env_id"].split(":")[-1] not in VERSIONS:
            if given["vec"] == "native":
                raise UsageError(f"--vec native runs the HydroSpeed ids {sorted(VERSIONS)}; use --vec dummy or subproc")
            s["vec"] = "dummy"
    _check_ranges(s, args)
    cfg_env = dict(config_for(s["algo"], **_parse_hp(s["algo"], s["hp"])).env_kwargs)
    _check_env(s["env_id"], {**cfg_env, **_parse_env_kwargs(s["env_kwargs"])})
    if s["residual"]:
        from agents.residual import base_names

        if s["residual"] not in base_names():
            raise UsageError(f"--residual {s['residual']!r} is not a base; valid: {', '.join(base_names())}")
    if out is None:
        name = f"{s['env_id'].split(':')[-1]}__{s['algo']}__{s['seed']}__{int(time.time())}"
        out = ROOT / "runs" / name
    return Plan(s, out, resume_from, move_aside, notes)


# ============================================================================ 3. evaluation extras
class _Policy:
    """The training model as a controller on raw observations (the evaluation env's normalisation stats)."""

    def __init__(self, model: Any, vecnormalize: Any) -> None:
        self.model, self.vn = model, vecnormalize

    def predict(self, obs: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True) -> Any:
        o = np.asarray(obs, dtype=np.float32)
        if self.vn is not None and self.vn.norm_obs:
            o = self.vn.normalize_obs(o)
        return self.model.predict(o, deterministic=True)


class AfterEval(BaseCallback):
    """Run after each SB3 evaluation: ``evaluations.npz`` (atomic), control metrics to TensorBoard, run.json.

    The control metrics (ITAE, overshoot, settling time, rms action change; :mod:`hydro_gym.metrics`) are
    measured on the evaluation plants (env seeds ``seed + 10000 + k``), the same ones every evaluation, in a
    separate env, so the evaluation env and every generator of the training stay untouched.
    """

    def __init__(self, out: Path, record: RunRecord, metrics_env: Any, seeds: list[int]) -> None:
        super().__init__()
        self.out, self.record, self.metrics_env, self.seeds = out, record, metrics_env, seeds

    def _on_step(self) -> bool:
        from hydro_gym.benchmark.scoring import score
        from hydro_gym.benchmark.suites import Suite
        from hydro_gym.controllers import rollout

        ev: EvalCallback = self.parent  # type: ignore[assignment]
        means: dict[str, float] = {}
        if self.metrics_env is not None:
            policy = _Policy(self.model, ev.eval_env if hasattr(ev.eval_env, "obs_rms") else None)
            # the benchmark's scorer (the report's metrics, rms_action_change after settling) on the evaluation plants
            plants = Suite("evaluation", "training's evaluation plants", {}, [{} for _ in self.seeds], seeds=self.seeds)
            rows = [score(rollout(self.metrics_env, policy, seed=s), plants, i) for i, s in enumerate(self.seeds)]
            for name in ("itae", "overshoot_pct", "settling_time_s", "rms_action_change"):
                vals = [r[name] for r in rows if name in r and math.isfinite(r[name])]
                means[name] = float(np.mean(vals)) if vals else math.nan
                if vals:
                    self.logger.record(f"eval/{name}", means[name])
        # the control metrics of every evaluation so far (a learning curve in ITAE, not only in return);
        # kept on the EvalCallback beside SB3's own lists, so a checkpoint saves and restores them alike
        history: list[dict[str, float]] = getattr(ev, "evaluations_control", [])
        history.append(means)
        ev.evaluations_control = history  # type: ignore[attr-defined]
        control = {
            name: np.array([h.get(name, math.nan) for h in history])
            for name in ("itae", "overshoot_pct", "settling_time_s", "rms_action_change")
        }
        buf = io.BytesIO()
        arrays: dict[str, Any] = {
            "timesteps": np.array(ev.evaluations_timesteps),
            "results": np.array(ev.evaluations_results),
            "ep_lengths": np.array(ev.evaluations_length),
            **control,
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


# ============================================================================ 4. training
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
    out = p.out
    previous = run_dir.read_run_json(out) if p.resume_from is not None else None
    if previous is not None and isinstance(previous.get("config"), dict):
        cfg = config_from_dict(s["algo"], previous["config"])  # the run's own, whatever today's defaults are
    else:
        cfg = config_for(s["algo"], **_parse_hp(s["algo"], s["hp"]))
    env_kwargs = {**dict(cfg.env_kwargs), **_parse_env_kwargs(s["env_kwargs"])}

    # ---- seeding: torch, numpy, python (SB3 seeds the envs and the action space from the same seed) ----
    torch.set_num_threads(args.torch_threads)
    torch.use_deterministic_algorithms(True)
    set_random_seed(s["seed"])

    # ---- envs: training plants seed+i, evaluation plants seed+10000+i (never the report's) ----
    residual = None
    if s["residual"]:
        from agents.residual import base_friction_compensation, base_gains
        from baselines import registry as baselines_registry

        residual = (previous or {}).get("residual") or {  # a resumed run keeps the gains it started with
            "base": s["residual"],
            "scale": s["residual_scale"],
            "gains": base_gains(s["residual"]),
            "friction_compensation": base_friction_compensation(s["residual"]),
        }
        if not baselines_registry.BASELINES[s["residual"]].is_cascade and "task" not in residual:
            if s["env_id"].split(":")[-1] not in VERSIONS:
                raise UsageError(f"--residual {s['residual']} runs on the HydroSpeed ids {sorted(VERSIONS)}")
            # a model-based base is built for the task it trains on (its identifier's box, period, limits)
            residual["task"] = {**version_kwargs(s["env_id"]), **env_kwargs}
    features = None
    if getattr(cfg, "features", False) and s["env_id"].split(":")[-1] in VERSIONS:
        from agents.features import FeatureSpec

        # the precision features (config.features); their dt is the env's control period. A resumed run
        # keeps the spec it started with.
        try:
            spec = FeatureSpec(
                dt=_env_dt(s["env_id"], env_kwargs),
                history=getattr(cfg, "feature_history", 0),
                history_actions=getattr(cfg, "feature_history_actions", True),
                settle_band=getattr(cfg, "feature_settle_band", 0.0),
            )
        except ValueError as exc:
            raise UsageError(f"--hp feature_history / feature_settle_band: {exc}") from None
        features = spec.to_dict()
    if previous is not None:
        features = previous.get("features")  # a resumed run keeps what it trained with (none before features)
    env_args = dict(
        env_kwargs=env_kwargs, residual=residual, itae_weight=cfg.itae_weight, vec=s["vec"], features=features
    )
    try:
        venv = make_vec_env(
            s["env_id"], s["n_envs"], s["seed"], normalize_obs=cfg.normalize_obs,
            normalize_reward=cfg.normalize_reward, gamma=cfg.gamma, **env_args,
        )  # fmt: skip
        eval_env = None
        if s["eval_freq"] > 0:
            eval_env = make_vec_env(
                s["env_id"], 1, s["seed"] + 10_000, normalize_obs=cfg.normalize_obs, normalize_reward=False,
                gamma=cfg.gamma, training=False, **env_args,  # the training env's wrapper stack (SB3 syncs the stats)
            )  # fmt: skip
    except (TypeError, ValueError, KeyError) as exc:  # the env's own validation of its keywords
        raise UsageError(
            f"--env-kwargs {s['env_kwargs']!r} (with the config's {dict(cfg.env_kwargs)}): {exc}"
        ) from None

    # ---- run.json first (the folder is locked and created by train) ----
    for note in p.notes:
        print(note, file=sys.stderr)
    tb_dir = Path(args.tb_dir) if args.tb_dir else out / "tb"
    state = ckpt_lib.load_state(p.resume_from) if p.resume_from is not None else None
    record = RunRecord(
        out / "run.json",
        {
            "settings": s,
            "algo": s["algo"],
            "env_id": s["env_id"],
            "total_timesteps": s["timesteps"],
            "config": as_dict(cfg),
            "n_envs": s["n_envs"],
            "normalize_obs": cfg.normalize_obs,
            "normalize_reward": cfg.normalize_reward,
            "residual": residual,
            "features": features,
            "plant": plant_description(env_kwargs),
            "versions": versions(),
            "tensorboard_dir": str(tb_dir),
            "command": " ".join(["python", "train.py", *sys.argv[1:]]) if __name__ == "__main__" else None,
            "resumed_from": str(p.resume_from) if p.resume_from is not None else None,
        },
        previous,
        state["num_timesteps"] if state is not None else 0,
    )

    try:
        # ---- model: fresh, or the checkpoint with everything SB3 does not save itself ----
        if p.resume_from is not None:
            assert state is not None
            model = ALGO_CLASSES[s["algo"]].load(p.resume_from / "model.zip", env=venv, device="cpu", force_reset=False)
            if (p.resume_from / "replay_buffer.pkl").is_file():
                model.load_replay_buffer(p.resume_from / "replay_buffer.pkl")  # type: ignore[attr-defined]
            ckpt_lib.restore_env_state(venv, state["train_env"])
            print(f"resuming from {p.resume_from} at {model.num_timesteps} steps", file=sys.stderr)
        else:
            model = make_model(s["algo"], venv, s["seed"], cfg, verbose=args.verbose)
        # TensorBoard appends across sessions; the CSV of a resumed session gets its own file (SB3 truncates).
        csv_name = "progress.csv" if state is None else f"progress-from-{state['num_timesteps']}.csv"
        tb_dir.mkdir(parents=True, exist_ok=True)
        formats = [TensorBoardOutputFormat(str(tb_dir)), CSVOutputFormat(str(tb_dir / csv_name))]
        model.set_logger(Logger(str(tb_dir), formats + ([HumanOutputFormat(sys.stdout)] if args.verbose else [])))

        # ---- callbacks: evaluation (+ best model, metrics), exact checkpoints, heartbeat, progress bar ----
        callbacks: list[BaseCallback] = []
        eval_cb = None
        scratch = tempfile.TemporaryDirectory(prefix="train-eval-")  # EvalCallback's own (non-atomic) npz
        if eval_env is not None:
            metrics_env = None
            if s["env_id"].split(":")[-1] in VERSIONS:
                metrics_env = make_env_fn(
                    s["env_id"], env_kwargs, monitor=False, residual=residual, features=features
                )()
            seeds = [s["seed"] + 10_000 + k for k in range(s["n_eval_episodes"])]
            eval_cb = EvalCallback(
                eval_env,
                n_eval_episodes=s["n_eval_episodes"],
                eval_freq=max(s["eval_freq"] // s["n_envs"], 1),
                log_path=scratch.name,
                callback_on_new_best=SaveBest(out),
                callback_after_eval=AfterEval(out, record, metrics_env, seeds),
                deterministic=True,
                verbose=0,
            )
            eval_cb.evaluations_control = []  # type: ignore[attr-defined]  # AfterEval's metrics per evaluation
            callbacks.append(eval_cb)

        def extra_state() -> dict[str, Any]:
            extra: dict[str, Any] = {
                "elapsed_s": record.earlier_wall_time() + time.time() - record.t0,
                "n_calls": [cb.n_calls for cb in callbacks],
            }
            if eval_cb is not None:
                extra["eval"] = {
                    k: getattr(eval_cb, k)
                    for k in ("evaluations_timesteps", "evaluations_results", "evaluations_length",
                              "evaluations_successes", "best_mean_reward", "last_mean_reward",
                              "evaluations_control")
                }  # fmt: skip
                extra["eval_env"] = ckpt_lib.capture_env_state(eval_cb.eval_env)
            return extra

        checkpoint_cb = ckpt_lib.CheckpointCallback(
            out / "checkpoints",
            s["checkpoint_freq"],
            extra_state,
            keep=args.keep_checkpoints,
            on_saved=lambda folder: record.write(model.num_timesteps, last_checkpoint=folder.name),
        )
        callbacks += [checkpoint_cb, Heartbeat(record)]
        if isinstance(cfg, PPOConfig) and cfg.final_std > 0.0:
            callbacks.append(StdSchedule(math.exp(cfg.log_std_init), cfg.final_std, s["timesteps"]))
        if state is not None:
            for cb, n in zip(callbacks, state["n_calls"], strict=False):
                cb.n_calls = n
            if eval_cb is not None:
                for k, v in state["eval"].items():
                    setattr(eval_cb, k, v)
                ckpt_lib.restore_env_state(eval_cb.eval_env, state["eval_env"])
        if args.progress:
            callbacks.append(ProgressBarCallback())
        hparams = {"algo": s["algo"], "seed": s["seed"], "n_envs": s["n_envs"], "timesteps": s["timesteps"]}
        hparams |= {k: (str(v) if isinstance(v, (list, tuple, dict)) else v) for k, v in as_dict(cfg).items()}
        model.logger.record(
            "hparams", HParam(hparams, {"eval/mean_reward": 0.0, "eval/itae": 0.0}),
            exclude=("stdout", "log", "json", "csv"),
        )  # fmt: skip

        # ---- the loop; the generators are restored last (loading a model reseeds them) ----
        if state is not None:
            ckpt_lib.restore_rng(model, state["rng"])
        remaining = s["timesteps"] - model.num_timesteps
        block = steps_per_iteration(cfg, s["n_envs"])
        if remaining > 0 and remaining % block:  # SB3 stops at the first whole rollout (SAC: env step) past it
            end = model.num_timesteps + -(-remaining // block) * block
            print(f"train.py: note: {s['algo']} takes {block} env steps at a time ({s['n_envs']} envs): "
                  f"--timesteps {s['timesteps']} ends at {end}", file=sys.stderr)  # fmt: skip
        if remaining > 0:
            model.learn(remaining, callback=CallbackList(callbacks), reset_num_timesteps=p.resume_from is None)
        scratch.cleanup()
    except BaseException:
        record.fail()  # never left "running", even on a full disk
        raise
    model_path = save_agent(model, out / "model.zip")
    record.session["status"] = "finished"
    record.write(model.num_timesteps)
    venv.close()
    if eval_env is not None:
        eval_env.close()
    print(f"saved {model_path} after {model.num_timesteps} steps in {time.time() - record.t0:.0f} s", file=sys.stderr)
    return model_path


def _env_dt(env_id: str, env_kwargs: dict[str, Any]) -> float:
    """The control period of the task (HydroSpeed ids: its TaskConfig; others: 0.005 s, unused).

    Raises:
        UsageError: a bad env keyword (the env's own one-line message).
    """
    if env_id.split(":")[-1] not in VERSIONS:
        return 0.005
    from hydro_gym.envs.config import TaskConfig

    try:
        return TaskConfig.from_kwargs({**version_kwargs(env_id), **env_kwargs}).dt
    except (TypeError, ValueError) as exc:
        raise UsageError(f"--env-kwargs: {exc}") from None


def plant_description(env_kwargs: dict[str, Any]) -> dict[str, Any]:
    """The base plant parameters and the env settings (randomisation ranges etc.) of a run."""
    try:
        from hydro_gym.params import PlantParams

        base = {k: v for k, v in dataclasses.asdict(PlantParams()).items() if not k.startswith("_")}
    except Exception as exc:  # the debug envs (Pendulum) have no plant
        base = {"error": repr(exc)}
    return {"base_params": base, "env_kwargs": env_kwargs}


def versions() -> dict[str, str]:
    """Versions of the packages that determine a result (:func:`hydro_gym.provenance.versions`)."""
    from hydro_gym.provenance import versions as _versions

    return _versions()


# ============================================================================ 5. the report of this agent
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
            if args.report and p.settings["env_id"].split(":")[-1] in VERSIONS:
                report_dir = Path(args.report_dir or p.out / "report")
                write_report(model_path, agent_label(p.settings), report_dir, args.report_plants)
    except UsageError as exc:
        print(f"train.py: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Planning a training run: its settings resolved and checked, its folder decided, nothing written.

:func:`plan` turns ``train.py``'s arguments into a :class:`Plan`: a new run's settings (the defaults of the
algorithm for what is not given) or a resumed run's own (``run.json``; another value is refused), each checked
with a one-line :class:`~agents.run_dir.UsageError` naming the option. :func:`run_config` and :func:`agent_spec`
then give the hyperparameters and the agent record (:class:`agents.spec.AgentSpec`) the run trains with.
"""

from __future__ import annotations

import dataclasses
import importlib
import json
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from agents import run_dir
from agents.config import ALGOS, PPOConfig, SACConfig, config_for, task_kwargs
from agents.config import from_dict as config_from_dict
from agents.factory import default_vec
from agents.features import FeatureSpec
from agents.residual import HOLD, base_names
from agents.run_dir import UsageError
from agents.spec import SPEC_NAME, AgentSpec
from baselines import registry as baselines
from hydro_gym.envs.config import VERSIONS, version_kwargs

__all__ = [
    "DEFAULT_TIMESTEPS",
    "DEFAULT_EVAL_FREQ",
    "DEFAULT_CHECKPOINT_FREQ",
    "RUN_SETTINGS",
    "Plan",
    "plan",
    "refuse_none",
    "parse_env_kwargs",
    "parse_hp",
    "env_dt",
    "is_hydro",
    "run_config",
    "agent_spec",
]

#: Default budgets: PPO's 12 M steps train in about 6 minutes on one core of the 2-core machine (256 native envs at
#: 30-35 k steps/s: 339-371 s measured), so ``python train.py`` with its report stays within 10 minutes; SAC (32
#: envs at about 3-4 k steps/s) takes about 15 minutes for its 3 M steps (agents/README.md).
DEFAULT_TIMESTEPS = {"ppo": 12_000_000, "sac": 3_000_000}
#: Default evaluation and checkpoint periods [env steps]: 20 evaluations per default run (the learning curve
#: the report tests for flatness), and a checkpoint every 10 % (SAC's holds its replay buffer, ~100 MB).
DEFAULT_EVAL_FREQ = {"ppo": 500_000, "sac": 150_000}
DEFAULT_CHECKPOINT_FREQ = {"ppo": 1_000_000, "sac": 300_000}

#: The settings a run is made of. A resumed run takes them from its run.json; passing another value is refused.
RUN_SETTINGS = (
    "algo", "seed", "n_envs", "vec", "eval_freq", "n_eval_episodes", "checkpoint_freq", "env_id", "env_kwargs",
    "residual", "residual_scale", "hp",
)  # fmt: skip
#: Settings added after runs were recorded without them, with the value those runs had (none today).
SETTING_DEFAULTS: dict[str, Any] = {}


@dataclass
class Plan:
    """What a training run will do, decided before any file is written."""

    settings: dict[str, Any]
    out: Path
    resume_from: Path | None = None
    move_aside: bool = False
    notes: list[str] = dataclasses.field(default_factory=list)


def is_hydro(env_id: str) -> bool:
    """Whether ``env_id`` (with or without its ``module:`` prefix) is a HydroSpeed id."""
    return env_id.split(":")[-1] in VERSIONS


# --------------------------------------------------------------------------- one option at a time
def refuse_none(argv: Sequence[str], args_class: type, prog: str = "train.py") -> None:
    """tyro reads the word None as "not given" for an optional option; a value the user typed must be a value.

    Exits with code 2 and one line on stderr, as the CLI's own errors do.
    """
    options = {"--" + f.name.replace("_", "-") for f in dataclasses.fields(args_class) if f.default is None}
    for k, tok in enumerate(argv):
        flag, eq, value = tok.partition("=")
        if not eq:
            value = argv[k + 1] if k + 1 < len(argv) else ""
        if flag in options and value == "None":
            print(f"{prog}: error: {flag} None: None is not a value; leave {flag} out for its default", file=sys.stderr)
            raise SystemExit(2)


def parse_env_kwargs(text: str) -> dict[str, Any]:
    """``--env-kwargs``: a JSON object."""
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


def _hp_value(algo: str, item: str, fields: dict[str, Any], defaults: dict[str, Any]) -> tuple[str, Any]:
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
    if isinstance(want, str) and not isinstance(value, str):
        value = raw.strip()  # a text field that also takes numbers (SAC's ent_coef, target_entropy): as typed
    if isinstance(want, tuple):
        value = tuple(value) if isinstance(value, list) else value
    if not _same_kind(value, want):
        raise UsageError(f"--hp {key}={raw!r}: expected a {type(want).__name__} like {want!r}")
    return key, float(value) if isinstance(want, float) else value


def parse_hp(algo: str, items: Sequence[str]) -> dict[str, Any]:
    """``--hp KEY=VALUE`` overrides of :mod:`agents.config`, each of the field's kind and in its range."""
    fields = {f.name: f for f in dataclasses.fields(ALGOS[algo])}
    defaults = dataclasses.asdict(ALGOS[algo]())
    out = dict(_hp_value(algo, item, fields, defaults) for item in items)
    try:
        config_for(algo, **out)  # the range of every field (agents.config.RANGES)
    except ValueError as exc:
        raise UsageError(f"--hp {exc}") from None
    return out


def env_dt(env_id: str, env_kwargs: dict[str, Any]) -> float:
    """The control period of the task (HydroSpeed ids: its TaskConfig; others: 0.005 s, unused).

    Raises:
        UsageError: a bad env keyword (the env's own one-line message).
    """
    if not is_hydro(env_id):
        return 0.005
    from hydro_gym.envs.config import TaskConfig

    try:
        return TaskConfig.from_kwargs({**version_kwargs(env_id), **env_kwargs}).dt
    except (TypeError, ValueError) as exc:
        raise UsageError(f"--env-kwargs: {exc}") from None


def _check_env(env_id: str, env_kwargs: dict[str, Any]) -> None:
    """The id is registered (a ``module:`` prefix imported first) and a HydroSpeed task accepts the keywords."""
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
    env_dt(env_id, env_kwargs)


def _check_ranges(s: dict[str, Any], args: Any) -> None:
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


# --------------------------------------------------------------------------- the settings
def _resumed_settings(given: dict[str, Any], out: Path, timesteps: int | None) -> dict[str, Any]:
    """A resumed run's settings: its run.json's; a given value that differs is refused."""
    recorded = run_dir.read_run_json(out).get("settings")
    if not isinstance(recorded, dict):
        raise UsageError(f"cannot resume {out}: {out / 'run.json'} has no 'settings' (written by an older train.py?)")
    if given["algo"] is not None and given["algo"] != recorded["algo"]:
        raise UsageError(
            f"--algo {given['algo']} does not match the run in {out}, which is {recorded['algo']} (run.json); "
            f"drop --algo or pass --algo {recorded['algo']}"
        )
    for key in RUN_SETTINGS:
        mine = list(given[key]) if key == "hp" else given[key]
        theirs = recorded.get(key, SETTING_DEFAULTS.get(key))
        if mine not in (None, []) and mine != theirs:
            flag = "--" + key.replace("_", "-")
            raise UsageError(f"{flag} {mine!r} differs from the run's {theirs!r} ({out / 'run.json'}); "
                             "a resumed run keeps its settings")  # fmt: skip
    s = {**SETTING_DEFAULTS, **recorded}
    s["timesteps"] = timesteps if timesteps is not None else recorded["timesteps"]
    return s


def _or(value: Any, default: Any) -> Any:
    return default if value is None else value


def _new_settings(given: dict[str, Any], timesteps: int | None) -> dict[str, Any]:
    """A new run's settings: what is given, the algorithm's defaults for the rest."""
    algo = given["algo"] or "ppo"
    if algo not in ALGOS:  # the CLI's choices; a library caller (the sweep) may pass anything
        raise UsageError(f"--algo {algo!r} is not one of {', '.join(sorted(ALGOS))}")
    s = {
        "algo": algo,
        "seed": _or(given["seed"], 0),
        "n_envs": _or(given["n_envs"], config_for(algo).n_envs),
        "vec": given["vec"] or default_vec(),
        "eval_freq": _or(given["eval_freq"], DEFAULT_EVAL_FREQ[algo]),
        "n_eval_episodes": _or(given["n_eval_episodes"], 10),
        "checkpoint_freq": _or(given["checkpoint_freq"], DEFAULT_CHECKPOINT_FREQ[algo]),
        "env_id": given["env_id"] or config_for(algo).env_id,
        "env_kwargs": given["env_kwargs"] or "{}",
        "residual": given["residual"] or "",
        "residual_scale": _or(given["residual_scale"], 0.3),
        "hp": list(given["hp"]),
        "timesteps": _or(timesteps, DEFAULT_TIMESTEPS[algo]),
    }
    if s["vec"] == "native" and not is_hydro(s["env_id"]):
        if given["vec"] == "native":
            raise UsageError(f"--vec native runs the HydroSpeed ids {sorted(VERSIONS)}; use --vec dummy or subproc")
        s["vec"] = "dummy"
    return s


def plan(args: Any, runs: Path) -> Plan:
    """Resolve the settings of ``args`` (``train.Args``), check them and the output folder; writes nothing.

    ``runs`` is where a run without ``--out`` goes (``runs/<env>__<algo>__<seed>__<unix time>``).

    Raises:
        UsageError: one line naming the option or the file.
    """
    given = {k: getattr(args, k) for k in RUN_SETTINGS}
    out = Path(args.out).expanduser().resolve() if args.out else None
    folder = run_dir.plan_folder(out, args.resume, args.force)
    if folder.resume_from is not None:
        assert out is not None
        s = _resumed_settings(given, out, args.timesteps)
    else:
        s = _new_settings(given, args.timesteps)
    _check_ranges(s, args)
    cfg_env = task_kwargs(config_for(s["algo"], **parse_hp(s["algo"], s["hp"])), s["env_id"])
    _check_env(s["env_id"], {**cfg_env, **parse_env_kwargs(s["env_kwargs"])})
    if s["residual"] and s["residual"] not in base_names():
        raise UsageError(f"--residual {s['residual']!r} is not a base; valid: {', '.join(base_names())}")
    if out is None:
        out = runs / f"{s['env_id'].split(':')[-1]}__{s['algo']}__{s['seed']}__{int(time.time())}"
    return Plan(s, out, folder.resume_from, folder.move_aside, folder.notes)


# --------------------------------------------------------------------------- what the run trains
def run_config(p: Plan, previous: dict[str, Any] | None) -> PPOConfig | SACConfig:
    """The hyperparameters: a resumed run's own (whatever today's defaults are), else the config with ``--hp``."""
    s = p.settings
    if previous is not None and isinstance(previous.get("config"), dict):
        return config_from_dict(s["algo"], previous["config"], s["env_id"])
    return config_for(s["algo"], **parse_hp(s["algo"], s["hp"]))


def _residual(s: dict[str, Any], env_kwargs: dict[str, Any]) -> dict[str, Any] | None:
    """The residual record of a new run: the base, its scale, and what rebuilds the base later (a cascade's
    gains, friction compensation and speed dead band as they are now; another base's task)."""
    if not s["residual"]:
        return None
    from baselines.pid import REFERENCE_JUMP_RATE  # the prefilter the base is built with now

    if s["residual"] == HOLD:  # the previous action: no gains, nothing built from the task
        return {
            "base": HOLD,
            "scale": s["residual_scale"],
            "gains": None,
            "friction_compensation": 0.0,
            "speed_deadband": 0.0,
            "reference_jump_rate": REFERENCE_JUMP_RATE,
        }
    base = baselines.get(s["residual"])
    residual = {
        "base": s["residual"],
        "scale": s["residual_scale"],
        "gains": base.gains(),
        "friction_compensation": base.friction_compensation(),
        "speed_deadband": base.speed_deadband(),
        "reference_jump_rate": REFERENCE_JUMP_RATE,
    }
    if not base.is_cascade:
        if not is_hydro(s["env_id"]):
            raise UsageError(f"--residual {s['residual']} runs on the HydroSpeed ids {sorted(VERSIONS)}")
        # a base built from the task (its identifier's box, period, limits) is built for the task it trains on
        residual["task"] = {**version_kwargs(s["env_id"]), **env_kwargs}
    return residual


def _features(cfg: PPOConfig | SACConfig, env_id: str, env_kwargs: dict[str, Any]) -> dict[str, Any] | None:
    """The precision features of a new run (``config.features``, HydroSpeed ids), at the env's control period."""
    if not (cfg.features and is_hydro(env_id)):
        return None
    try:
        spec = FeatureSpec(
            dt=env_dt(env_id, env_kwargs),
            history=cfg.feature_history,
            history_actions=cfg.feature_history_actions,
            settle_band=cfg.feature_settle_band,
            reference_rate_scale=cfg.feature_reference_rate_scale,
            error_scale=cfg.feature_error_scale,
            leak_scale=cfg.feature_leak_scale,
            speed_diff_scale=cfg.feature_speed_diff_scale,
        )
    except ValueError as exc:
        raise UsageError(f"--hp feature_*: {exc}") from None
    return spec.to_dict()


def agent_spec(p: Plan, cfg: PPOConfig | SACConfig, previous: dict[str, Any] | None) -> AgentSpec:
    """The agent record of the run: a resumed run's own (its ``agent.json``, else its run.json's fields), else
    the one the settings and the config make."""
    s = p.settings
    if previous is not None:
        f = p.out / SPEC_NAME
        return AgentSpec.read(f) if f.is_file() else AgentSpec.from_run(previous, s["algo"])
    env_kwargs = {**task_kwargs(cfg, s["env_id"]), **parse_env_kwargs(s["env_kwargs"])}
    return AgentSpec(
        algo=s["algo"],
        env_id=s["env_id"],
        task=env_kwargs,
        features=_features(cfg, s["env_id"], env_kwargs),
        residual=_residual(s, env_kwargs),
        normalize_obs=cfg.normalize_obs,
        normalize_reward=cfg.normalize_reward,
        gamma=cfg.gamma,
        itae_weight=cfg.itae_weight,
    )

"""What ``run.json`` records of a training run: settings, hyperparameters, the agent, plant, provenance.

:func:`run_record` opens the run's :class:`agents.run_dir.RunRecord` (a new session appended to a resumed
run's sessions); the agent itself is recorded once in ``agent.json`` (:mod:`agents.spec`), and ``run.json``
repeats its fields for readers of the older layout.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from agents.config import PPOConfig, SACConfig, as_dict
from agents.run_dir import RunRecord
from agents.spec import AgentSpec

__all__ = ["run_record", "plant_description", "versions"]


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


def run_record(
    p: Any,
    spec: AgentSpec,
    cfg: PPOConfig | SACConfig,
    previous: dict[str, Any] | None,
    from_steps: int,
    tb_dir: Path,
    command: str | None,
) -> RunRecord:
    """``<out>/run.json`` of the plan ``p`` (``agents.plan.Plan``), written now with a new running session."""
    s = p.settings
    return RunRecord(
        p.out / "run.json",
        {
            "settings": s,
            "algo": s["algo"],
            "env_id": s["env_id"],
            "total_timesteps": s["timesteps"],
            "config": as_dict(cfg),
            "n_envs": s["n_envs"],
            "normalize_obs": cfg.normalize_obs,
            "normalize_reward": cfg.normalize_reward,
            "residual": dict(spec.residual) if spec.residual else None,
            "features": dict(spec.features) if spec.features else None,
            "plant": plant_description(dict(spec.task)),
            "versions": versions(),
            "tensorboard_dir": str(tb_dir),
            "command": command,
            "resumed_from": str(p.resume_from) if p.resume_from is not None else None,
        },
        previous,
        from_steps,
    )

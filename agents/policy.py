"""Adapter: an SB3 model answers the same controller protocol as the PID baselines.

``predict(obs, deterministic=True) -> (action, state)`` and ``reset()``; the observation is the raw
env observation (the adapter applies the saved VecNormalize statistics itself), the action the
normalised voltage in [-1, 1]. A batch of observations (shape ``(B, 9)``) gives a batch of actions,
so the benchmark can run many plants through one policy call.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecNormalize

from agents.factory import detect_algo, load_model, load_vecnormalize, normalize_observation

__all__ = ["SB3Controller", "load_controller"]


class SB3Controller:
    """A trained SB3 policy behind the controller protocol.

    Args:
        model: the SB3 model.
        vecnormalize: observation statistics the model was trained with (None: raw observations).
        name: label for reports.
    """

    #: The policy is memoryless given the observation (which carries the error integral and the
    #: previous action), so one instance can serve a whole batch of plants.
    batched = True

    def __init__(self, model: BaseAlgorithm, vecnormalize: VecNormalize | None = None, name: str = "sb3") -> None:
        self.model = model
        self.vecnormalize = vecnormalize
        self.name = name

    def reset(self) -> None:
        """Nothing to reset: the policy has no internal state."""

    def predict(
        self, obs: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, None]:
        """Normalised action(s) for observation(s); the second item is the (absent) recurrent state."""
        o = np.asarray(obs, dtype=np.float32)
        o = normalize_observation(self.vecnormalize, o)
        action, _ = self.model.predict(o, deterministic=deterministic)
        return np.asarray(action, dtype=np.float32), None

    def __repr__(self) -> str:
        return f"SB3Controller({type(self.model).__name__}, name={self.name!r})"


def load_controller(path: str | Path, algo: str | None = None, name: str | None = None) -> SB3Controller:
    """Load a saved agent (model + VecNormalize stats beside it) as a controller.

    Raises:
        ValueError: the file is missing, corrupt, of another algorithm, or not a HydroSpeed policy.
    """
    from hydro_gym.envs.spec import OBS_SIZE

    algo = algo or detect_algo(path)
    model = load_model(path, algo=algo, observation_shape=(OBS_SIZE,), action_shape=(1,))
    ctrl = SB3Controller(model, load_vecnormalize(path), name=name or algo)
    residual = _residual_of(Path(path))
    if residual:
        from agents.residual import ResidualController, make_base

        return ResidualController(
            make_base(residual["base"], residual.get("gains")), ctrl, residual["scale"], name=name or algo
        )
    return ctrl


def _residual_of(model_path: Path) -> dict[str, Any] | None:
    """The residual setting recorded in ``run.json`` beside (or one level above, for checkpoints) a model."""
    import json

    for folder in (model_path.parent, model_path.parent.parent.parent):
        run = folder / "run.json"
        if run.is_file():
            try:
                return json.loads(run.read_text()).get("residual") or None
            except (OSError, json.JSONDecodeError) as exc:
                raise ValueError(f"cannot read {run}: {exc}") from exc
    return None

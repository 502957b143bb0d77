"""Register the env ids with Gymnasium (Gymnasium 1.x has no plugin loader)."""

from __future__ import annotations

import gymnasium

from hydro_gym.envs.config import VERSIONS

# Registration is idempotent so that reloading the package does not warn.
for _id, _kwargs in VERSIONS.items():
    if _id not in gymnasium.registry:
        gymnasium.register(
            id=_id,
            entry_point="hydro_gym.envs.hydro_speed:HydroSpeedEnv",
            vector_entry_point="hydro_gym.envs.vector:HydroSpeedVectorEnv",
            kwargs=dict(_kwargs),
            # no max_episode_steps: the env truncates on its own clock at ceil(episode_seconds / dt)
        )

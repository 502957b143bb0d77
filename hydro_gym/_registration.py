"""Register the env ids with Gymnasium (Gymnasium 1.x has no plugin loader)."""

from __future__ import annotations

import gymnasium

# Registration is idempotent so that reloading the package does not warn.
if "HydroSpeed-v0" not in gymnasium.registry:
    gymnasium.register(
        id="HydroSpeed-v0",
        entry_point="hydro_gym.envs.hydro_speed:HydroSpeedEnv",
        vector_entry_point="hydro_gym.envs.vector:HydroSpeedVectorEnv",
        # no max_episode_steps: the env truncates on its own clock at ceil(episode_seconds / dt)
    )

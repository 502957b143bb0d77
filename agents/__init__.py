"""Stable-baselines3 agents for HydroSpeed (PPO, SAC, sb3-contrib's RecurrentPPO): configs, the record, loading.

Kept at the repository level (run from the checkout, not installed by the wheel), like ``baselines/``:
the names are generic enough to shadow other distributions in site-packages.
"""

from __future__ import annotations

from agents.config import ALGOS, PPOConfig, RecurrentPPOConfig, SACConfig, as_dict, config_for
from agents.factory import load_model, make_model, make_vec_env, save_agent
from agents.policy import RecurrentController, SB3Controller, load_controller
from agents.spec import AgentSpec

__all__ = [
    "ALGOS",
    "AgentSpec",
    "PPOConfig",
    "RecurrentPPOConfig",
    "SACConfig",
    "as_dict",
    "config_for",
    "load_model",
    "make_model",
    "make_vec_env",
    "save_agent",
    "SB3Controller",
    "RecurrentController",
    "load_controller",
]

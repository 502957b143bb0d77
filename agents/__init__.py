"""Stable-baselines3 agents (PPO, SAC) for HydroSpeed: hyperparameters, the agent record, factories, loading.

Kept at the repository level (run from the checkout, not installed by the wheel), like ``baselines/``:
the names are generic enough to shadow other distributions in site-packages.
"""

from __future__ import annotations

from agents.config import ALGOS, PPOConfig, SACConfig, as_dict, config_for
from agents.factory import load_model, make_model, make_vec_env, save_agent
from agents.policy import SB3Controller, load_controller
from agents.spec import AgentSpec

__all__ = [
    "ALGOS",
    "AgentSpec",
    "PPOConfig",
    "SACConfig",
    "as_dict",
    "config_for",
    "load_model",
    "make_model",
    "make_vec_env",
    "save_agent",
    "SB3Controller",
    "load_controller",
]

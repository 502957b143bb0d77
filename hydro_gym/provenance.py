"""Provenance written beside every result: the versions of what determines a number."""

from __future__ import annotations

import platform
from importlib import metadata

__all__ = ["versions"]

_PACKAGES = ("gymnasium", "numpy", "numba", "scipy", "stable-baselines3", "torch", "control", "matplotlib")


def versions() -> dict[str, str]:
    """Python, platform and the installed versions of hydro_gym and the packages it runs on."""
    from hydro_gym import __version__

    out = {"python": platform.python_version(), "hydro_gym": __version__}
    for name in _PACKAGES:
        try:
            out[name.replace("-", "_")] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name.replace("-", "_")] = "not installed"
    out["platform"] = platform.platform()
    return out

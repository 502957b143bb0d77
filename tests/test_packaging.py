"""The distribution's metadata, its package data and the changelog agree with the package."""

from __future__ import annotations

from pathlib import Path

import pytest

import hydro_gym
from hydro_gym.envs.config import VERSIONS

tomllib = pytest.importorskip("tomllib")  # Python >= 3.11
ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())


def test_the_distribution_name_is_the_publishable_one_and_the_version_is_the_packages():
    project = PYPROJECT["project"]
    assert project["name"] == "hydrospeed-gym"
    assert "version" in project.get("dynamic", []) and "version" not in project
    assert PYPROJECT["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "hydro_gym.__version__"}


def test_the_package_data_exists():
    for name in PYPROJECT["tool"]["setuptools"]["package-data"]["hydro_gym"]:
        assert (ROOT / "hydro_gym" / name).is_file(), name


def test_the_changelog_has_this_version_and_every_env_id():
    text = (ROOT / "CHANGELOG.md").read_text()
    assert f"\n## {hydro_gym.__version__}\n" in text, f"CHANGELOG.md has no section for {hydro_gym.__version__}"
    for env_id in VERSIONS:
        assert f"| `{env_id}` |" in text, f"CHANGELOG.md's env-id table has no row for {env_id}"

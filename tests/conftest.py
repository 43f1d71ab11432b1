"""Shared fixtures: paths of the repository's config files."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / "config"


@pytest.fixture
def config_dir() -> Path:
    return CONFIG


@pytest.fixture
def mock_rig_path() -> Path:
    return CONFIG / "mock.yaml"

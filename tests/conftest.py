"""Shared fixtures: the robot schema, the repository's folders, the dissertation's sample texts."""

from __future__ import annotations

from pathlib import Path

import pytest

from rulelang.schema import Schema
from zeigler.robot_schema import robot_schema

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="session")
def schema() -> Schema:
    """The robot's schema (docs/design.md §2), as rule files are checked against by default."""
    return robot_schema()


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return ROOT


@pytest.fixture(scope="session")
def rules_dir() -> Path:
    """The shipped seed files (rules/*.rule)."""
    return ROOT / "rules"

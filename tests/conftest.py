"""Shared fixtures: the repository's worlds and a fresh copy of the tutorial world's data."""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import pytest

REPO = Path(__file__).resolve().parent.parent
WORLDS_DIR = REPO / "worlds"


@pytest.fixture(scope="session")
def _tutorial_data() -> dict[str, Any]:
    data: dict[str, Any] = json.loads((WORLDS_DIR / "tutorial.json").read_text())
    return data


@pytest.fixture
def tutorial_data(_tutorial_data: dict[str, Any]) -> dict[str, Any]:
    """The decoded worlds/tutorial.json; each test gets its own copy to corrupt."""
    return copy.deepcopy(_tutorial_data)

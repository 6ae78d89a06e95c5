"""Shared fixtures: repository paths and the published validation data."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PLATES = REPO / "config" / "plates"


def validation_dir() -> Path:
    """../shared/validation beside the repository (override with VSCL_RIG_VALIDATION_DIR)."""
    return Path(os.environ.get("VSCL_RIG_VALIDATION_DIR", REPO.parent / "shared" / "validation"))


def load_validation(name: str) -> dict:
    path = validation_dir() / name
    if not path.is_file():
        pytest.fail(f"validation data {path} not found (set VSCL_RIG_VALIDATION_DIR)")
    return json.loads(path.read_text())


def print_table(title: str, header: list[str], rows: list[list]) -> None:
    """Print a side-by-side comparison table (shown with pytest -s or on failure)."""
    print(f"\n{title}")
    print("  ".join(f"{h:>12}" for h in header))
    for row in rows:
        print("  ".join(f"{v:>12.5g}" if isinstance(v, float) else f"{v!s:>12}" for v in row))


@pytest.fixture(scope="module")
def fresh_gaf_cache(tmp_path_factory):
    """Point the Qhh/AIC disk cache ($VSCL_RIG_CACHE) at an empty folder for one test module."""
    mp = pytest.MonkeyPatch()
    mp.setenv("VSCL_RIG_CACHE", str(tmp_path_factory.mktemp("cache")))
    yield
    mp.undo()

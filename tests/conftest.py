"""Shared test fixtures: paths to the reference data in ../shared."""

from __future__ import annotations

import os
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
SHARED = pathlib.Path(os.environ.get("EMOFACE_SHARED", ROOT.parent / "shared"))
FAP_DIR = SHARED / "data" / "fap"


@pytest.fixture(scope="session")
def fap_dir() -> pathlib.Path:
    if not FAP_DIR.is_dir():
        pytest.fail(f"reference .fap files not found at {FAP_DIR}; set EMOFACE_SHARED to the shared/ folder")
    return FAP_DIR

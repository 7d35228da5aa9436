"""Shared fixtures: paths to the public test data and the registry-shipped faces."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
#: ../shared/data beside the checkout (tests may read it; the product never does).
SHARED_DATA = Path(os.environ.get("IGATE_SHARED_DATA", REPO.parent / "shared" / "data"))


@pytest.fixture(scope="session")
def shared_data() -> Path:
    if not SHARED_DATA.is_dir():
        pytest.fail(f"public test data not found at {SHARED_DATA} (set IGATE_SHARED_DATA)")
    return SHARED_DATA

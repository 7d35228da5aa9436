"""Fixtures shared by this area's tests: real MediaPipe detectors (slow to build, so shared)."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def static_hands():
    """One static-image MediaPipe Hands graph shared by tests on unrelated photos."""
    from igate.perception.hands import HandDetector

    with HandDetector(static_image_mode=True, max_num_hands=1, model_complexity=1) as det:
        yield det

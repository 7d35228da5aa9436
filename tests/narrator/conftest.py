"""Narrator test fixtures: a tiny random-weight GGUF, a recording sink, a facts factory."""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Any

import pytest

from igate.narrator import DecisionFacts
from narrator_tiny_gguf import write_tiny_gguf


@pytest.fixture(scope="session")
def tiny_gguf(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_tiny_gguf(tmp_path_factory.mktemp("gguf") / "tiny-llama.gguf")


class RecordingSink:
    """sink(row) that keeps rows and lets a test wait for N of them (bounded)."""

    def __init__(self) -> None:
        self.rows: list[dict[str, Any]] = []
        self._cond = threading.Condition()

    def __call__(self, row: dict[str, Any]) -> None:
        with self._cond:
            self.rows.append(dict(row))
            self._cond.notify_all()

    def wait_for(self, n: int, timeout_s: float = 20.0) -> list[dict[str, Any]]:
        with self._cond:
            ok = self._cond.wait_for(lambda: len(self.rows) >= n, timeout=timeout_s)
        assert ok, f"expected {n} narrator rows within {timeout_s} s, got {len(self.rows)}"
        return list(self.rows)


@pytest.fixture
def sink() -> RecordingSink:
    return RecordingSink()


def facts(**kw: Any) -> DecisionFacts:
    base: dict[str, Any] = dict(
        t_s=100.0, mode="HOVER", prev_mode=None, reason="hold", authorized=False,
        similarity=None, gesture=None, battery_pct=90.0, failsafe_pct=15.0,
    )
    base.update(kw)
    return DecisionFacts(**base)


@pytest.fixture
def make_facts():
    return facts

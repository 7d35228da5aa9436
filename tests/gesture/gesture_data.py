"""Test data helpers for this area: the public test data folder (../shared/data)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

_REPO = Path(__file__).resolve().parents[2]
SHARED_DATA = Path(os.environ.get("IGATE_SHARED_DATA", _REPO.parent / "shared" / "data"))


def data_path(*parts: str) -> Path:
    p = SHARED_DATA.joinpath(*parts)
    if not p.exists():
        pytest.skip(f"shared test data not found: {p}")
    return p


def golden_rows(coord_space: str = "image_normalized") -> list[dict]:
    """Rows of mediapipe_golden_landmarks.csv as dicts with 'landmarks' (21, 3) (z NaN when absent)."""
    import csv

    out = []
    with open(data_path("landmarks", "mediapipe_golden_landmarks.csv"), newline="") as f:
        for row in csv.DictReader(f):
            if row["coord_space"] != coord_space:
                continue
            lm = np.array(
                [[float(row[f"{a}{i}"]) if row[f"{a}{i}"] != "" else np.nan for a in "xyz"] for i in range(21)]
            )
            out.append({**row, "landmarks": lm})
    return out




# MediaPipe 0.10.14 warns on every result (a deprecated protobuf call): harmless noise.
MEDIAPIPE_WARNINGS = pytest.mark.filterwarnings("ignore:SymbolDatabase.GetPrototype:UserWarning")

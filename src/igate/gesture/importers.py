"""Import the Kazuhito00/kinivi ``keypoint.csv`` format into an IGate :class:`Session`.

The format (used by most MediaPipe gesture projects, e.g. notbowen/tello-gesture-control):
one row per frame, ``class_id, v0..v41``, no header; 21 points as (x, y) in pixels
``int(x·W), int(y·H)`` on a horizontally **mirrored** (selfie) frame, minus the wrist,
flattened, divided by the row's max |value|.  No z.  Labels come from a
``keypoint_classifier_label.csv`` (one name per line, line k = class_id k).

Conversion: x is negated to undo the mirroring, so the rows live in the camera's own
un-mirrored view like everything else in IGate; z is NaN (2-D data); the image size is
recorded as 1 x 1 because the values are already pixel-proportional, so
``features.kinivi2d_features`` reproduces them (un-mirrored) exactly.  Such sessions
train only the ``kinivi2d`` variant (42 features) and the artifact records that.

Labels by geometry: notbowen's "Left" points to the left of its mirrored preview, which
is the right of the camera's image, so under IGate's convention (``labels``) it is
``RIGHT`` (and "Right" is ``LEFT``); "Stop" (open palm) is ``CENTER``.  Either way the
aircraft moves toward where the finger points.
"""

from __future__ import annotations

import csv
import os
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from igate.gesture.dataset import DatasetError, Session
from igate.gesture.labels import GESTURES

KINIVI_N_VALUES = 42
NOTBOWEN_LABEL_MAP: dict[str, str] = {
    "Up": "UP",
    "Down": "DOWN",
    "Left": "RIGHT",
    "Right": "LEFT",
    "Forward": "FORWARD",
    "Back": "BACK",
    "Stop": "CENTER",
}
# Kinivi rows carry no time; seq/t_s are row order at this nominal rate (meta says so).
_NOMINAL_FPS = 30.0


def read_label_names(path: str | os.PathLike[str]) -> list[str]:
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8-sig")
    except OSError as e:
        raise DatasetError(f"label file {str(p)!r}: cannot read ({e.strerror})") from None
    except UnicodeDecodeError as e:
        raise DatasetError(f"label file {str(p)!r}: not UTF-8 text (byte {e.start}); expected one class name per line") from None
    names = [row[0].strip() for row in csv.reader(text.splitlines()) if row and row[0].strip()]
    if not names:
        raise DatasetError(f"label file {str(p)!r} is empty")
    return names


def import_kinivi_csv(
    path: str | os.PathLike[str],
    *,
    label_names: Sequence[str] | str | os.PathLike[str] | None = None,
    label_map: Mapping[str, str] = NOTBOWEN_LABEL_MAP,
    session_id: str | None = None,
    meta: Mapping[str, Any] | None = None,
) -> Session:
    """Read a kinivi ``keypoint.csv`` into a :class:`Session` (rows with unmapped labels are dropped and counted).

    ``label_names`` is the list of class names by id, or the path of the label CSV;
    default: ``keypoint_classifier_label.csv`` next to ``path``.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8-sig")
    except OSError as e:
        raise DatasetError(f"kinivi CSV {str(p)!r}: cannot read ({e.strerror})") from None
    except UnicodeDecodeError as e:
        raise DatasetError(f"kinivi CSV {str(p)!r}: not UTF-8 text (byte {e.start}); expected a keypoint.csv") from None
    if label_names is None:
        default = p.with_name("keypoint_classifier_label.csv")
        try:
            names = read_label_names(default)
        except DatasetError as e:
            raise DatasetError(f"{e} (the default label file beside kinivi CSV {str(p)!r}; name another with --labels)") from None
    else:
        names = read_label_names(label_names) if isinstance(label_names, (str, os.PathLike)) else list(label_names)
    bad_targets = sorted({v for v in label_map.values() if v not in GESTURES})
    if bad_targets:
        raise DatasetError(f"label_map targets {bad_targets} are not gestures; expected {', '.join(GESTURES)}")
    values: list[list[float]] = []
    labels: list[str] = []
    rows_idx: list[int] = []
    unmapped: dict[str, int] = {}
    for lineno, row in enumerate(csv.reader(text.splitlines()), start=1):
        if not row or all(not c.strip() for c in row):
            continue
        if len(row) != 1 + KINIVI_N_VALUES:
            raise DatasetError(
                f"kinivi CSV {str(p)!r} line {lineno}: {len(row)} columns; expected {1 + KINIVI_N_VALUES} "
                "(class_id, then x, y for 21 landmarks)"
            )
        try:
            cid = int(row[0])
            vals = [float(c) for c in row[1:]]
        except ValueError:
            raise DatasetError(f"kinivi CSV {str(p)!r} line {lineno}: non-numeric value") from None
        if not 0 <= cid < len(names):
            raise DatasetError(
                f"kinivi CSV {str(p)!r} line {lineno}: class_id {cid} has no name (label file lists {len(names)})"
            )
        if not all(np.isfinite(vals)):
            raise DatasetError(f"kinivi CSV {str(p)!r} line {lineno}: NaN or inf value")
        target = label_map.get(names[cid])
        if target is None:
            unmapped[names[cid]] = unmapped.get(names[cid], 0) + 1
            continue
        values.append(vals)
        labels.append(target)
        rows_idx.append(lineno - 1)
    if not values:
        raise DatasetError(f"kinivi CSV {str(p)!r}: no usable rows (empty, or no label maps to a gesture)")
    xy = np.asarray(values, dtype=np.float64).reshape(-1, 21, 2)
    xy[:, :, 0] *= -1.0  # undo the selfie mirroring: IGate works in the camera's own view
    n = xy.shape[0]
    lms = np.concatenate([xy, np.full((n, 21, 1), np.nan)], axis=2)
    m: dict[str, Any] = {
        "session_id": session_id or p.parent.name or p.stem,
        "source": "kinivi_keypoint_csv",
        "source_path": p.name,
        "coords": "kinivi: wrist-relative px / row max |value|, x un-mirrored; no z",
        "feature_variant_hint": "kinivi2d",
        "label_map": dict(label_map),
        "unmapped_rows": unmapped,
        "timing": f"synthetic: row order at a nominal {_NOMINAL_FPS:g} fps",
        "background": "unknown",
        "illumination": "unknown",
        "notes": "",
    }
    m.update(meta or {})
    seq = np.asarray(rows_idx, dtype=np.int64)
    return Session(
        landmarks=lms,
        labels=np.asarray(labels),
        seq=seq,
        t_s=seq / _NOMINAL_FPS,
        image_w_px=1,
        image_h_px=1,
        handedness=np.full(n, "Unknown"),
        meta=m,
    )

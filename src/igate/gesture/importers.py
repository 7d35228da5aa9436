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

Label maps (issue 17).  A map names each of the file's labels with an IGate label: a
gesture, ``OTHER`` (a hand that is not a gesture: a class the SVM can learn to answer
"not a gesture" with) or ``IGNORE`` (rows dropped, counted in the session's metadata).
Presets (:data:`LABEL_MAPS`, ``--label-map NAME``): ``notbowen`` and ``kinivi`` (the Tello
projects: Up/Down/Left/Right/Forward/Back/Stop, kinivi also OK = land → OTHER) and
``kazuhito00`` (Open → CENTER, Close → OTHER, Pointer → IGNORE: its pointing rows point
every way — 36% up, 46% sideways, 18% down by the index vector on the full file — so
one label cannot name a direction).  Custom maps: ``NAME=GESTURE,...`` or a file of
``NAME,GESTURE`` lines.  A label of the file that the map does not name is an error that
lists the unmapped labels and how to map them (never a silent drop).

Mirrored previews, explicitly: the collectors of kinivi-format data looked at a
**mirrored** (selfie) preview, so a label "Left" meant "to the preview's left" = the
camera image's **right**.  Presets are written in the collector's own words (Left →
LEFT) and record their convention (``mirrored_labels``); with ``mirrored_labels=True``
LEFT and RIGHT swap so the session follows IGate's camera-view convention (``labels``).
A custom map with LEFT or RIGHT targets must say which convention it uses
(``mirrored_labels=True/False``; CLI ``--mirrored-labels/--camera-view-labels``); the
choice is recorded in the session's metadata.  Either way the aircraft moves toward
where the finger points.
"""

from __future__ import annotations

import csv
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from igate.gesture.dataset import DatasetError, Session
from igate.gesture.labels import GESTURES, OTHER, TRAIN_LABELS

KINIVI_N_VALUES = 42
IGNORE = "IGNORE"
MAP_TARGETS: tuple[str, ...] = TRAIN_LABELS + (IGNORE,)


@dataclass(frozen=True)
class LabelMap:
    """File label → IGate label (a gesture, OTHER or IGNORE), in the collector's own words."""

    names: Mapping[str, str]
    # True: LEFT/RIGHT name the collector's mirrored preview; False: the camera's own view;
    # None: not stated (an error when the map has LEFT/RIGHT targets).
    mirrored_labels: bool | None = None
    source: str = "custom"


LABEL_MAPS: dict[str, LabelMap] = {
    "notbowen": LabelMap({"Up": "UP", "Down": "DOWN", "Left": "LEFT", "Right": "RIGHT", "Forward": "FORWARD",
                          "Back": "BACK", "Stop": "CENTER"}, mirrored_labels=True, source="notbowen/tello-gesture-control"),
    # kinivi/tello-gesture-control: OK lands the aircraft there (not an IGate gesture); its
    # "Left" sends +20 on the rc left/right axis, i.e. toward the camera image's right.
    "kinivi": LabelMap({"Forward": "FORWARD", "Stop": "CENTER", "Up": "UP", "OK": OTHER, "Down": "DOWN",
                        "Back": "BACK", "Left": "LEFT", "Right": "RIGHT"}, mirrored_labels=True,
                       source="kinivi/tello-gesture-control"),
    "kazuhito00": LabelMap({"Open": "CENTER", "Close": OTHER, "Pointer": IGNORE}, mirrored_labels=None,
                           source="Kazuhito00/hand-gesture-recognition-using-mediapipe"),
}
#: notbowen's map resolved to IGate's camera-view convention (Left → RIGHT), as before.
NOTBOWEN_LABEL_MAP: dict[str, str] = {"Up": "UP", "Down": "DOWN", "Left": "RIGHT", "Right": "LEFT",
                                      "Forward": "FORWARD", "Back": "BACK", "Stop": "CENTER"}


def parse_label_map(spec: "str | os.PathLike[str] | Mapping[str, str] | LabelMap") -> LabelMap:
    """A :class:`LabelMap` from a preset name, ``NAME=GESTURE,...``, a file, a dict or a LabelMap."""
    if isinstance(spec, LabelMap):
        lm = spec
    elif isinstance(spec, Mapping):
        lm = LabelMap(dict(spec))
    else:
        text = str(spec).strip()
        if text.lower() in LABEL_MAPS:
            lm = LABEL_MAPS[text.lower()]
        elif "=" in text and not Path(text).is_file():
            pairs = [p for p in text.split(",") if p.strip()]
            names: dict[str, str] = {}
            for pair in pairs:
                k, sep, v = pair.partition("=")
                if not sep or not k.strip() or not v.strip():
                    raise DatasetError(f"label map {text!r}: {pair!r} is not NAME=GESTURE")
                names[k.strip()] = v.strip().upper()
            lm = LabelMap(names)
        else:
            p = Path(text)
            try:
                lines = p.read_text(encoding="utf-8-sig").splitlines()
            except OSError as e:
                raise DatasetError(
                    f"label map {text!r}: not a preset ({', '.join(LABEL_MAPS)}), not NAME=GESTURE,... and "
                    f"not a readable file ({e.strerror})"
                ) from None
            except UnicodeDecodeError as e:
                raise DatasetError(f"--label-map {text!r}: not UTF-8 text (byte {e.start}); expected a map file "
                                   "of NAME,GESTURE lines") from None
            names = {}
            for n, row in enumerate(csv.reader(lines), start=1):
                if not row or not "".join(row).strip() or row[0].lstrip().startswith("#"):
                    continue
                if len(row) != 2:
                    raise DatasetError(f"label map file {text!r} line {n}: expected NAME,GESTURE, got {row!r}")
                names[row[0].strip()] = row[1].strip().upper()
            lm = LabelMap(names, source=f"file {p.name}")
    bad = sorted({v for v in lm.names.values() if v not in MAP_TARGETS})
    if bad:
        raise DatasetError(f"label map targets {bad} are not IGate labels; expected one of {', '.join(MAP_TARGETS)}")
    if not lm.names:
        raise DatasetError("--label-map: the label map is empty; expected a preset name, NAME=GESTURE,... or a map file")
    return lm


def resolve_label_map(lm: LabelMap, *, mirrored_labels: bool | None) -> tuple[dict[str, str], bool | None]:
    """The file-label → IGate-label dict in the camera's view, and the convention used."""
    mirrored = lm.mirrored_labels if mirrored_labels is None else bool(mirrored_labels)
    sided = sorted(k for k, v in lm.names.items() if v in ("LEFT", "RIGHT"))
    if sided and mirrored is None:
        raise DatasetError(
            f"label map ({lm.source}) maps {sided} to LEFT/RIGHT but does not say whether they name a mirrored "
            "(selfie) preview or the camera's own view: pass mirrored_labels=True/False "
            "(igate dataset import --mirrored-labels or --camera-view-labels)"
        )
    swap = {"LEFT": "RIGHT", "RIGHT": "LEFT"} if mirrored else {}
    return {k: swap.get(v, v) for k, v in lm.names.items()}, mirrored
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
    label_map: "str | os.PathLike[str] | Mapping[str, str] | LabelMap" = "notbowen",
    mirrored_labels: bool | None = None,
    session_id: str | None = None,
    meta: Mapping[str, Any] | None = None,
) -> Session:
    """Read a kinivi ``keypoint.csv`` into a :class:`Session`.

    ``label_names`` is the list of class names by id, or the path of the label CSV;
    default: ``keypoint_classifier_label.csv`` next to ``path``.  ``label_map``: a preset
    name (:data:`LABEL_MAPS`), ``NAME=GESTURE,...``, a map file, a dict (already in the
    camera's view unless ``mirrored_labels``) or a :class:`LabelMap`; see the module
    docstring for ``mirrored_labels``.  A label used in the file that the map does not
    name raises :class:`DatasetError` naming it; rows mapped to ``IGNORE`` are dropped
    and counted (``meta["ignored_rows"]``).
    """
    p = Path(path)
    if isinstance(label_map, Mapping) and not isinstance(label_map, LabelMap) and mirrored_labels is None:
        lmap = LabelMap(dict(label_map), mirrored_labels=False, source="dict (camera view)")
    else:
        lmap = parse_label_map(label_map)
    mapping, mirrored = resolve_label_map(lmap, mirrored_labels=mirrored_labels)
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
    values: list[list[float]] = []
    labels: list[str] = []
    rows_idx: list[int] = []
    ignored: dict[str, int] = {}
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
        target = mapping.get(names[cid])
        if target is None:
            unmapped[names[cid]] = unmapped.get(names[cid], 0) + 1
            continue
        if target == IGNORE:
            ignored[names[cid]] = ignored.get(names[cid], 0) + 1
            continue
        values.append(vals)
        labels.append(target)
        rows_idx.append(lineno - 1)
    if unmapped:
        listed = ", ".join(f"{k!r} ({v} rows)" for k, v in sorted(unmapped.items()))
        raise DatasetError(
            f"kinivi CSV {str(p)!r}: label(s) {listed} are not in the label map ({lmap.source}: "
            f"{', '.join(sorted(lmap.names)) or 'empty'}); map them with --label-map NAME=GESTURE,... or a file of "
            f"NAME,GESTURE lines (GESTURE one of {', '.join(MAP_TARGETS)}; OTHER = a hand that is not a gesture, "
            f"IGNORE = drop the rows), or use a preset: {', '.join(LABEL_MAPS)}"
        )
    if not values:
        raise DatasetError(f"kinivi CSV {str(p)!r}: no usable rows (empty, or every label is mapped to IGNORE)")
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
        "label_map": mapping,
        "label_map_source": lmap.source,
        "mirrored_labels": mirrored,
        "ignored_rows": ignored,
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

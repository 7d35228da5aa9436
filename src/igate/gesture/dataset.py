"""The gesture session format: one ``.npz`` file per capture session.

Schema ``SCHEMA_VERSION`` = 1.  Arrays (n = usable samples, i.e. frames with a hand):

==================  =================  ==========================================
``landmarks``       (n, 21, 3) float64  MediaPipe image-normalised x, y, z (z NaN for 2-D imports)
``labels``          (n,) unicode        cued class, one of ``GESTURES``
``seq``             (n,) int64          the frame's sequence number
``t_s``             (n,) float64        the frame's receive time, monotonic seconds
``handedness``      (n,) unicode        MediaPipe's "Left"/"Right" on the un-mirrored image
                                        ("Unknown" for imports that lack it)
``image_wh_px``     (2,) int64          frame width, height
``schema_version``  () int64
``meta_json``       () unicode          JSON object: background, illumination, notes, source,
                                        session_id, attempted/dropped frame counts, ...
==================  =================  ==========================================

Loaded with ``allow_pickle=False``.  Crash safety: :class:`SessionWriter` writes one
*part file* per class (same format, one label) into ``<name>.parts/`` atomically
(temp file + ``os.replace``) as soon as that class is complete, and assembles the
session file at the end; a crash loses at most the class being recorded, and
:func:`assemble_parts` rebuilds the session from whatever parts survived.
"""

from __future__ import annotations

import io
import json
import os
import shutil
import zipfile
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from igate.errors import UserError
from igate.gesture.labels import GESTURES, TRAIN_LABELS

SCHEMA_VERSION = 1
# "Unknown" only for imports that do not record it (kinivi keypoint.csv).
HANDEDNESS_VALUES = ("Left", "Right", "Unknown")
META_KEYS_DOCUMENTED = ("background", "illumination", "notes")


class DatasetError(UserError, ValueError):
    """A session file or session object that does not follow the format."""


@dataclass(frozen=True)
class Session:
    landmarks: np.ndarray
    labels: np.ndarray
    seq: np.ndarray
    t_s: np.ndarray
    image_w_px: int
    image_h_px: int
    handedness: np.ndarray
    meta: dict[str, Any] = field(default_factory=dict)
    schema_version: int = SCHEMA_VERSION

    def __post_init__(self) -> None:
        lm = np.asarray(self.landmarks, dtype=np.float64)
        n = lm.shape[0] if lm.ndim == 3 else -1
        object.__setattr__(self, "landmarks", lm)
        object.__setattr__(self, "labels", np.asarray(self.labels).astype(str).reshape(-1) if n else np.zeros(0, "U8"))
        object.__setattr__(self, "seq", np.asarray(self.seq, dtype=np.int64).reshape(-1))
        object.__setattr__(self, "t_s", np.asarray(self.t_s, dtype=np.float64).reshape(-1))
        object.__setattr__(self, "handedness", np.asarray(self.handedness).astype(str).reshape(-1) if n else np.zeros(0, "U8"))
        object.__setattr__(self, "meta", dict(self.meta))
        self.validate()

    @property
    def name(self) -> str:
        return str(self.meta.get("session_id", "?"))

    def validate(self) -> None:
        """Raise :class:`DatasetError` naming the first problem (empty sessions are errors)."""
        who = f"session {self.meta.get('session_id', '?')!r}"
        if self.schema_version != SCHEMA_VERSION:
            raise DatasetError(f"{who}: schema_version {self.schema_version}, this IGate reads {SCHEMA_VERSION}")
        lm = self.landmarks
        if lm.ndim != 3 or lm.shape[1:] != (21, 3):
            raise DatasetError(f"{who}: landmarks: expected shape (n, 21, 3), got {lm.shape}")
        n = lm.shape[0]
        if n == 0:
            raise DatasetError(f"{who}: empty session (0 samples): nothing to train or evaluate on")
        for fname in ("labels", "seq", "t_s", "handedness"):
            a = getattr(self, fname)
            if a.shape != (n,):
                raise DatasetError(f"{who}: {fname}: expected {n} entries (one per sample), got shape {a.shape}")
        # OTHER (a hand that is not a gesture, issue 17) is a class a session may carry; a
        # schema-1 session never has it, so no migration is needed.
        bad = sorted(set(self.labels.tolist()) - set(TRAIN_LABELS))
        if bad:
            raise DatasetError(f"{who}: labels {bad} are not gestures; expected {', '.join(TRAIN_LABELS)}")
        badh = sorted(set(self.handedness.tolist()) - set(HANDEDNESS_VALUES))
        if badh:
            raise DatasetError(f"{who}: handedness {badh}; expected one of {', '.join(HANDEDNESS_VALUES)}")
        if not (int(self.image_w_px) > 0 and int(self.image_h_px) > 0):
            raise DatasetError(f"{who}: image size {self.image_w_px}x{self.image_h_px}; expected positive pixels")
        if not np.all(np.isfinite(lm[:, :, :2])):
            raise DatasetError(f"{who}: landmarks x/y contain NaN or inf")

    @property
    def n(self) -> int:
        return int(self.landmarks.shape[0])

    @property
    def image_wh_px(self) -> tuple[int, int]:
        return (int(self.image_w_px), int(self.image_h_px))

    @property
    def has_depth(self) -> bool:
        return bool(np.all(np.isfinite(self.landmarks[:, :, 2])))

    def class_counts(self) -> dict[str, int]:
        """Rows per vocabulary gesture (all seven, 0 when absent), plus OTHER when present."""
        out = {g: int(np.sum(self.labels == g)) for g in GESTURES}
        n_other = int(np.sum(self.labels == "OTHER"))
        if n_other:
            out["OTHER"] = n_other
        return out

    def block_ids(self, k: int) -> np.ndarray:
        """Contiguous-block ids 0..k-1 per row, cut **within each class** in row order.

        A single-file dataset of consecutive frames (e.g. notbowen's keypoint.csv, sorted
        by class) has no sessions; random splits leak near-duplicate neighbours.  Block b
        of every class is the b-th contiguous k-th of that class's rows, so holding out
        one block id at a time is a blocked leave-one-"session"-out that keeps every class
        in every fold.  Classes with fewer than k rows raise.
        """
        if isinstance(k, bool) or not isinstance(k, int) or k < 2:
            raise DatasetError(f"split_contiguous: n_parts must be >= 2, got {k!r}")
        out = np.empty(self.n, dtype=np.int64)
        for g in TRAIN_LABELS:
            rows = np.flatnonzero(self.labels == g)
            if rows.size == 0:
                continue
            if rows.size < k:
                raise DatasetError(f"split_contiguous: class {g} has {rows.size} rows, fewer than {k} parts")
            for b, chunk in enumerate(np.array_split(rows, k)):
                out[chunk] = b
        return out

    def subset(self, index: Any, *, session_id: str | None = None) -> "Session":
        """Rows selected by a boolean mask or integer index (metadata copied)."""
        idx = np.asarray(index)
        meta = dict(self.meta)
        if session_id is not None:
            meta["session_id"] = session_id
        return replace(
            self,
            landmarks=self.landmarks[idx],
            labels=self.labels[idx],
            seq=self.seq[idx],
            t_s=self.t_s[idx],
            handedness=self.handedness[idx],
            meta=meta,
        )


def concat_sessions(parts: Sequence[Session], *, meta: dict[str, Any] | None = None) -> Session:
    """Join sessions with the same image size (e.g. per-class parts) into one."""
    if not parts:
        raise DatasetError("concat_sessions: no parts given (empty session)")
    sizes = {p.image_wh_px for p in parts}
    if len(sizes) != 1:
        raise DatasetError(f"concat_sessions: parts have different image sizes {sorted(sizes)}")
    w, h = sizes.pop()
    return Session(
        landmarks=np.concatenate([p.landmarks for p in parts]),
        labels=np.concatenate([p.labels for p in parts]),
        seq=np.concatenate([p.seq for p in parts]),
        t_s=np.concatenate([p.t_s for p in parts]),
        image_w_px=w,
        image_h_px=h,
        handedness=np.concatenate([p.handedness for p in parts]),
        meta=dict(meta if meta is not None else parts[0].meta),
    )


def _atomic_write(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def save_session(path: str | os.PathLike[str], session: Session) -> Path:
    """Write ``session`` to ``path`` (.npz) atomically."""
    if not isinstance(session, Session):
        raise DatasetError(f"save_session: expected a Session, got {type(session).__name__}")
    session.validate()
    p = Path(path)
    if p.suffix != ".npz":
        raise DatasetError(f"save_session: {str(p)!r}: session file names end in .npz")
    try:
        meta_json = json.dumps(session.meta, sort_keys=True, allow_nan=False)
    except (TypeError, ValueError) as e:
        raise DatasetError(f"save_session: session meta is not JSON-serialisable: {e}") from None
    buf = io.BytesIO()
    np.savez_compressed(
        buf,
        landmarks=session.landmarks,
        labels=session.labels.astype(str),
        seq=session.seq,
        t_s=session.t_s,
        handedness=session.handedness.astype(str),
        image_wh_px=np.array(session.image_wh_px, dtype=np.int64),
        schema_version=np.array(session.schema_version, dtype=np.int64),
        meta_json=np.array(meta_json),
    )
    _atomic_write(p, buf.getvalue())
    return p


_REQUIRED = ("landmarks", "labels", "seq", "t_s", "handedness", "image_wh_px", "schema_version", "meta_json")


def load_session(path: str | os.PathLike[str]) -> Session:
    """Read and validate a session file; raises :class:`DatasetError` naming the file and the problem."""
    p = Path(path)
    name = str(p)
    try:
        data = p.read_bytes()
    except OSError as e:
        raise DatasetError(f"session file {name!r}: cannot read ({e.strerror})") from None
    if data[:4] != b"PK\x03\x04":
        raise DatasetError(f"session file {name!r} is not an .npz archive")
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except ValueError as e:
        raise DatasetError(f"session file {name!r}: refused: {e}") from None
    except (zipfile.BadZipFile, OSError, EOFError) as e:
        raise DatasetError(f"session file {name!r} is corrupt: {e}") from None
    missing = [k for k in _REQUIRED if k not in arrays]
    if missing:
        raise DatasetError(f"session file {name!r}: missing arrays {missing}")
    version = int(arrays["schema_version"])
    if version != SCHEMA_VERSION:
        raise DatasetError(f"session file {name!r}: schema_version {version}, this IGate reads {SCHEMA_VERSION}")
    try:
        meta = json.loads(str(arrays["meta_json"][()]))
    except ValueError as e:
        raise DatasetError(f"session file {name!r}: meta_json is not valid JSON: {e}") from None
    if not isinstance(meta, dict):
        raise DatasetError(f"session file {name!r}: meta_json must be a JSON object")
    wh = arrays["image_wh_px"].reshape(-1)
    if wh.shape != (2,):
        raise DatasetError(f"session file {name!r}: image_wh_px: expected (width, height)")
    try:
        return Session(
            landmarks=arrays["landmarks"],
            labels=arrays["labels"],
            seq=arrays["seq"],
            t_s=arrays["t_s"],
            image_w_px=int(wh[0]),
            image_h_px=int(wh[1]),
            handedness=arrays["handedness"],
            meta=meta,
            schema_version=version,
        )
    except DatasetError as e:
        raise DatasetError(f"session file {name!r}: {e}") from None


def parts_dir_for(session_path: str | os.PathLike[str]) -> Path:
    p = Path(session_path)
    return p.with_name(p.stem + ".parts")


class SessionWriter:
    """Crash-safe incremental writer: one part file per class, assembled by :meth:`finish`."""

    def __init__(self, session_path: str | os.PathLike[str], *, image_wh_px: tuple[int, int], meta: dict[str, Any]) -> None:
        self.path = Path(session_path)
        if self.path.suffix != ".npz":
            raise DatasetError(f"session path {str(self.path)!r}: session file names end in .npz")
        self.parts_dir = parts_dir_for(self.path)
        self.parts_dir.mkdir(parents=True, exist_ok=True)
        self.image_wh_px = (int(image_wh_px[0]), int(image_wh_px[1]))
        self.meta = dict(meta)
        self._n_parts = len(list(self.parts_dir.glob("*.npz")))

    def write_class(self, label: str, rows: Iterable[tuple[np.ndarray, str, int, float]], *, extra_meta: dict[str, Any] | None = None) -> Path | None:
        """Persist one completed class: rows of (landmarks (21,3), handedness, seq, t_s).

        Returns the part path, or None when the class had no usable sample (nothing written).
        """
        rows = list(rows)
        if not rows:
            return None
        meta = dict(self.meta)
        meta.update(extra_meta or {})
        part = Session(
            landmarks=np.stack([np.asarray(r[0], dtype=np.float64) for r in rows]),
            labels=np.array([label] * len(rows)),
            seq=np.array([r[2] for r in rows]),
            t_s=np.array([r[3] for r in rows]),
            image_w_px=self.image_wh_px[0],
            image_h_px=self.image_wh_px[1],
            handedness=np.array([r[1] for r in rows]),
            meta=meta,
        )
        out = self.parts_dir / f"{self._n_parts:02d}_{label}.npz"
        save_session(out, part)
        self._n_parts += 1
        return out

    def finish(self, *, meta_update: dict[str, Any] | None = None) -> Session:
        meta = dict(self.meta)
        meta.update(meta_update or {})
        session = assemble_parts(self.parts_dir, self.path, meta=meta)
        shutil.rmtree(self.parts_dir, ignore_errors=True)
        return session


def assemble_parts(parts_dir: str | os.PathLike[str], out_path: str | os.PathLike[str], *, meta: dict[str, Any] | None = None) -> Session:
    """Join the part files in ``parts_dir`` (in name order) into the session file ``out_path``."""
    d = Path(parts_dir)
    files = sorted(d.glob("*.npz"))
    if not files:
        raise DatasetError(f"no part files in {str(d)!r}: empty session, nothing to assemble")
    parts = [load_session(f) for f in files]
    session = concat_sessions(parts, meta=meta if meta is not None else parts[0].meta)
    save_session(out_path, session)
    return session


def split_contiguous(session: Session, n_parts: int, *, prefix: str | None = None) -> list[Session]:
    """Split each class's rows, in recorded order, into ``n_parts`` contiguous blocks.

    Part k holds block k of every class.  For data recorded as one long stream (e.g. a
    kinivi import) this gives pseudo-sessions whose test rows are not the training rows'
    immediate neighbours, unlike a random split (consecutive frames are near-duplicates).
    """
    ids = session.block_ids(n_parts)  # OTHER rows are split like every class (issue 17)
    base = prefix or session.name
    out = []
    for k in range(n_parts):
        sel = np.flatnonzero(ids == k)
        part = session.subset(sel, session_id=f"{base}-part{k + 1}of{n_parts}")
        part.meta["split_contiguous"] = {"part": k + 1, "of": n_parts, "parent": session.name}
        out.append(part)
    return out

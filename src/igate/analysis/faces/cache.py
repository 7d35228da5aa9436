"""On-disk cache of evaluation-image embeddings, so an evaluation rerun is instant.

Key: (image key, embedder id, crop mode, detector id).  The image key is the SHA-256 of
the image file's bytes, or ``<sha256 of the video>#f<frame index>`` for a video frame,
so renaming or moving files keeps hits and editing an image misses.

Stores, per image: whether a face was acquired, and for up to ``max_faces`` faces the
unit embedding (float32), box (px), detection score and chip sharpness.

**Only evaluation images are cached.  The enrolled template is never written here**
(nor anywhere): :class:`igate.identity.enrol.Template` refuses to be serialised, and
this module only accepts plain per-image arrays.  One SQLite file
(``face_embeddings.sqlite``) under the cache dir; only the parent process writes.

Still, the cached embeddings of the operator's images are biometric data (their mean
is close to the template), so the cache exists only when the user names a directory
(``--cache-dir``; there is no default), the directory is created 0700 and the file
(and SQLite's journal, which inherits the file's mode) 0600.
"""

from __future__ import annotations

import hashlib
import json
import os
import sqlite3
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

import numpy as np

from igate.errors import UserError

CACHE_FILE = "face_embeddings.sqlite"
SCHEMA_VERSION = 1


@dataclass(frozen=True)
class CachedFaces:
    """Faces of one image: ``embeddings`` (n, dim) float32 (n == 0: failure to acquire)."""

    embeddings: np.ndarray
    boxes_px: tuple[tuple[float, float, float, float], ...]
    scores: tuple[float, ...]
    sharpness: tuple[float, ...]
    n_detected: int  # faces MediaPipe found (may exceed the embedded n)

    @property
    def acquired(self) -> bool:
        return len(self.embeddings) > 0


def file_sha256(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


class CacheError(UserError):
    """The --cache-dir cannot be created or written."""


def describe_cache(cache_dir: str | Path) -> str | None:
    """One line saying what the cache under ``cache_dir`` holds, or None if nothing was written."""
    path = Path(cache_dir) / CACHE_FILE
    if not path.is_file():
        return None
    try:
        with sqlite3.connect(f"file:{path}?mode=ro", uri=True) as db:  # persist-ok: read-only look at a cache the user named
            n = int(db.execute("SELECT COUNT(*) FROM faces").fetchone()[0])
    except sqlite3.Error:
        n = -1
    mode = oct(path.stat().st_mode & 0o777)[2:]
    what = f"{n} image(s)" if n >= 0 else "unreadable"
    return (f"embedding cache written: {path} ({what}, mode {mode}); it holds face embeddings of the "
            "images given (biometric data): delete it when done")


class EmbeddingCache:
    def __init__(self, cache_dir: str | Path) -> None:
        try:
            self._open(cache_dir)
        except (OSError, sqlite3.Error) as e:
            raise CacheError(f"--cache-dir {str(cache_dir)!r}: cannot create the embedding cache "
                             f"({getattr(e, 'strerror', None) or e}); expected a writable directory") from None

    def _open(self, cache_dir: str | Path) -> None:
        self.dir = Path(cache_dir)
        self.dir.mkdir(mode=0o700, parents=True, exist_ok=True)
        self.path = self.dir / CACHE_FILE
        # Create the file owner-only before SQLite opens it (SQLite keeps an existing
        # file's mode and gives its journal the same mode); tighten a pre-existing one.
        os.close(os.open(self.path, os.O_RDWR | os.O_CREAT, 0o600))
        os.chmod(self.path, 0o600)
        self._db = sqlite3.connect(str(self.path))  # persist-ok: only with --cache-dir DIR (opt-in by name, 0600)
        self._db.execute(
            "CREATE TABLE IF NOT EXISTS faces (image_key TEXT, embedder_id TEXT, crop TEXT, detector_id TEXT,"
            " n_detected INTEGER, dim INTEGER, n INTEGER, emb BLOB, meta TEXT,"
            " PRIMARY KEY (image_key, embedder_id, crop, detector_id))"
        )
        self._db.execute("CREATE TABLE IF NOT EXISTS info (k TEXT PRIMARY KEY, v TEXT)")
        self._db.execute("INSERT OR IGNORE INTO info VALUES ('schema', ?)", (str(SCHEMA_VERSION),))
        self._db.commit()

    def get(self, image_key: str, *, embedder_id: str, crop: str, detector_id: str) -> CachedFaces | None:
        row = self._db.execute(
            "SELECT n_detected, dim, n, emb, meta FROM faces WHERE image_key=? AND embedder_id=? AND crop=? AND detector_id=?",
            (image_key, embedder_id, crop, detector_id),
        ).fetchone()
        if row is None:
            return None
        n_detected, dim, n, blob, meta = row
        emb = np.frombuffer(blob, dtype="<f4").reshape(n, dim).copy() if n else np.zeros((0, dim), np.float32)
        m = json.loads(meta)
        return CachedFaces(
            embeddings=emb,
            boxes_px=tuple(tuple(b) for b in m["boxes_px"]),
            scores=tuple(m["scores"]),
            sharpness=tuple(m["sharpness"]),
            n_detected=int(n_detected),
        )

    def put_many(self, rows: Iterable[tuple[str, CachedFaces]], *, embedder_id: str, crop: str, detector_id: str) -> None:
        data = []
        for key, f in rows:
            e = np.asarray(f.embeddings, dtype="<f4")
            data.append(
                (
                    key,
                    embedder_id,
                    crop,
                    detector_id,
                    int(f.n_detected),
                    int(e.shape[1]) if e.ndim == 2 else 0,
                    int(len(e)),
                    e.tobytes(),
                    json.dumps({"boxes_px": [list(b) for b in f.boxes_px], "scores": list(f.scores), "sharpness": list(f.sharpness)}),
                )
            )
        self._db.executemany("INSERT OR REPLACE INTO faces VALUES (?,?,?,?,?,?,?,?,?)", data)
        self._db.commit()

    def __len__(self) -> int:
        return int(self._db.execute("SELECT COUNT(*) FROM faces").fetchone()[0])

    def close(self) -> None:
        self._db.close()

    def __enter__(self) -> "EmbeddingCache":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

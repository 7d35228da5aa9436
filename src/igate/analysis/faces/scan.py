"""Leak scan: does a directory contain the template or an enrolment embedding?

``scan_for_template(run_dir, vectors)`` reads every file under ``run_dir`` (zip/npz
members and .gz files are decompressed and scanned too) and reports each place where

* **binary**: 8 or more consecutive components of one vector appear, in order, as
  little-endian float32 or float64 at any byte alignment (catches ``np.save``,
  ``tobytes``, raw struct dumps, uncompressed npz, partial slices);
* **text**: 8 or more consecutive decimal numbers in the file equal consecutive
  components of one vector to the precision printed (catches ``repr``, ``str`` of
  arrays, ``%.4f`` / ``%.6f`` / ``%g`` / JSON forms).  Only numbers printed with >= 3
  significant decimals count: a run of 8 random numbers matching 8 consecutive
  components at 3 decimals has probability ~(1e-3/0.2)^8 ~ 4e-19.

Returns human-readable findings (empty list = clean).
"""

from __future__ import annotations

import gzip
import io
import re
import zipfile
from pathlib import Path
from typing import Iterable, Iterator

import numpy as np

MIN_RUN = 8

_NUM_RE = re.compile(rb"[-+]?(?:\d+\.(\d*)|\.(\d+))(?:[eE]([-+]?\d+))?")


def _vectors(vectors: Iterable[np.ndarray] | np.ndarray) -> list[np.ndarray]:
    arr = vectors if isinstance(vectors, np.ndarray) else None
    if arr is not None and arr.ndim == 1:
        return [arr.astype(np.float64)]
    out = [np.asarray(v, dtype=np.float64).ravel() for v in vectors]
    return [v for v in out if v.size >= MIN_RUN]


def _runs(flags: np.ndarray, min_len: int) -> list[int]:
    """Start indices of runs of True of length >= min_len."""
    if flags.size < min_len:
        return []
    padded = np.concatenate([[False], flags, [False]])
    d = np.diff(padded.astype(np.int8))
    starts = np.flatnonzero(d == 1)
    ends = np.flatnonzero(d == -1)
    return [int(s) for s, e in zip(starts, ends) if e - s >= min_len]


def _binary_hits(data: bytes, vecs: list[np.ndarray]) -> list[str]:
    hits: list[str] = []
    for dtype, width in ((np.dtype("<f4"), 4), (np.dtype("<f8"), 8)):
        itype = np.dtype(f"<u{width}")
        # bit patterns of every component -> (vector, component) index, sorted for searchsorted
        pats, owner = [], []
        for vi, v in enumerate(vecs):
            b = v.astype(dtype).view(itype)
            pats.append(b)
            owner.append(np.stack([np.full(len(b), vi), np.arange(len(b))], axis=1))
        pat = np.concatenate(pats)
        own = np.concatenate(owner)
        order = np.argsort(pat, kind="stable")
        pat_sorted, own_sorted = pat[order], own[order]
        for align in range(width):
            m = (len(data) - align) // width
            if m < MIN_RUN:
                continue
            words = np.frombuffer(data, dtype=itype, count=m, offset=align)
            pos = np.searchsorted(pat_sorted, words)
            pos = np.minimum(pos, len(pat_sorted) - 1)
            match = pat_sorted[pos] == words
            if np.count_nonzero(match) < MIN_RUN:
                continue
            vid = np.where(match, own_sorted[pos, 0], -1)
            cid = np.where(match, own_sorted[pos, 1], -10)
            # consecutive words that are consecutive components of the same vector
            step = match[1:] & match[:-1] & (vid[1:] == vid[:-1]) & (cid[1:] == cid[:-1] + 1)
            for s in _runs(step, MIN_RUN - 1):
                off = align + s * width
                hits.append(
                    f"{dtype.name} components {int(cid[s])}.. of vector {int(vid[s])} at byte offset {off}"
                )
    return hits


def _text_hits(data: bytes, vecs: list[np.ndarray]) -> list[str]:
    comps = np.concatenate(vecs)
    owner_v = np.concatenate([np.full(len(v), i) for i, v in enumerate(vecs)])
    owner_c = np.concatenate([np.arange(len(v)) for v in vecs])
    order = np.argsort(comps)
    cs, ov, oc = comps[order], owner_v[order], owner_c[order]
    hits: list[str] = []
    prev: dict[tuple[int, int], int] = {}  # (vector, component) -> run length ending at the previous number
    prev_end = -1
    run_start: dict[tuple[int, int], int] = {}
    for m in _NUM_RE.finditer(data):
        dec = m.group(1) if m.group(1) is not None else m.group(2)
        exp = int(m.group(3)) if m.group(3) else 0
        ndec = len(dec) - exp  # decimals of the value as printed
        gap = data[prev_end:m.start()] if prev_end >= 0 else b""
        contiguous = prev_end >= 0 and len(gap) <= 16 and not re.search(rb"[A-Za-z0-9]", gap)
        cur: dict[tuple[int, int], int] = {}
        if ndec >= 3:
            try:
                x = float(m.group(0))
            except ValueError:
                x = None
            if x is not None:
                tol = 0.5 * 10.0 ** (-ndec) + 1e-7 * abs(x) + 1e-12
                lo = np.searchsorted(cs, x - tol, side="left")
                hi = np.searchsorted(cs, x + tol, side="right")
                for j in range(lo, min(hi, lo + 64)):
                    key = (int(ov[j]), int(oc[j]))
                    before = (key[0], key[1] - 1)
                    n = prev.get(before, 0) + 1 if contiguous else 1
                    cur[key] = n
                    run_start[key] = run_start.get(before, m.start()) if n > 1 else m.start()
                    if n == MIN_RUN:
                        hits.append(
                            f"text: components {key[1] - MIN_RUN + 1}..{key[1]} of vector {key[0]} "
                            f"printed at byte offset {run_start[key]}"
                        )
        prev = cur
        prev_end = m.end()
    return hits


def _payloads(path: Path) -> Iterator[tuple[str, bytes]]:
    data = path.read_bytes()
    yield str(path), data
    if zipfile.is_zipfile(io.BytesIO(data)):
        try:
            with zipfile.ZipFile(io.BytesIO(data)) as zf:
                for name in zf.namelist():
                    yield f"{path}!{name}", zf.read(name)
        except (zipfile.BadZipFile, OSError, RuntimeError):
            pass
    if data[:2] == b"\x1f\x8b":
        try:
            yield f"{path}!gunzip", gzip.decompress(data)
        except (OSError, EOFError):
            pass


def scan_for_template(run_dir: str | Path, vectors: Iterable[np.ndarray] | np.ndarray) -> list[str]:
    """Findings (``"<file>: <what>"``) for every leak of any of ``vectors`` under ``run_dir``."""
    root = Path(run_dir)
    if not root.is_dir():
        raise NotADirectoryError(f"scan_for_template: {root} is not a directory")
    vecs = _vectors(vectors)
    if not vecs:
        raise ValueError(f"scan_for_template: need at least one vector of >= {MIN_RUN} components")
    findings: list[str] = []
    for path in sorted(p for p in root.rglob("*") if p.is_file()):
        for label, data in _payloads(path):
            for hit in _binary_hits(data, vecs) + _text_hits(data, vecs):
                findings.append(f"{label}: {hit}")
    return findings

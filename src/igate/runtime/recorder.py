"""``--record-video``: the raw H.264 as received, with a seq/t_rx index, and reading it back.

Format (in the run directory; biometric data — it shows faces — so opt-in and flagged
in the manifest's ``biometric_data.raw_video``):

- ``video.h264`` — every access unit exactly as the reassembler closed it (Annex-B,
  SPS/PPS included where the drone sent them), concatenated in arrival order;
- ``video_index.csv`` (a run table) — one row per access unit: byte offset and size,
  ``t_rx``, datagram count, IDR flag, the decoder's open count when it was decoded
  and the frame seqs it decoded to.

Decoding the recording again with the same :class:`~igate.drone.video.H264Decoder`,
reopened wherever ``decoder_open`` changes (a watchdog reopen during the flight),
yields the same images under the same seqs: H.264 decoding is deterministic, and
frames the consumer never took (overwritten in the depth-1 buffer) are decoded too
because later frames reference them.

A **file camera** (``--camera FILE``) is recorded by reference: its path, size and
SHA-256 go into the manifest (the file already is the recording; copying it would
duplicate it), and replay refuses a file whose hash changed.
"""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from igate.drone.video import AccessUnit, H264Decoder
from igate.errors import UserError

VIDEO_FILE = "video.h264"


class RecordingError(UserError):
    """A recording that is missing, inconsistent or does not match the run."""


class VideoRecorder:
    """The ``TelloLink.video_tap``: appends each access unit and writes its index row.

    Called from the video receiver's thread; one lock orders file and index.
    """

    def __init__(self, run: Any) -> None:
        self.run = run
        self.path = Path(run.path) / VIDEO_FILE
        self._fh = open(self.path, "wb")
        self._lock = threading.Lock()
        self._offset = 0
        self.access_units = 0
        self.bytes_written = 0

    def __call__(self, au: AccessUnit, seqs: tuple[int, ...], decoder_open: int) -> None:
        with self._lock:
            if self._fh is None:
                return
            self._fh.write(au.data)
            self._fh.flush()
            self.run.write("video_index", {
                "au_index": self.access_units, "offset_b": self._offset, "size_b": len(au.data),
                "t_rx": au.t_rx, "n_datagrams": au.n_datagrams, "is_idr": au.is_idr,
                "decoder_open": decoder_open, "seqs": " ".join(str(s) for s in seqs),
            })
            self._offset += len(au.data)
            self.access_units += 1
            self.bytes_written = self._offset

    def close(self) -> None:
        with self._lock:
            if self._fh is not None:
                self._fh.close()
                self._fh = None


def file_recording_info(path: str | Path) -> dict[str, Any]:
    """The manifest entry recording a file camera by reference."""
    from igate.runlog.manifest import sha256_file

    p = Path(path).resolve()
    return {"kind": "file", "path": str(p), "size_b": p.stat().st_size, "sha256": sha256_file(p)}


def iter_recorded_frames(run_dir: str | Path, index_rows: list[dict[str, Any]]) -> Iterator[tuple[int, np.ndarray]]:
    """(seq, BGR image) for every frame of a drone recording, in seq order.

    Raises :class:`RecordingError` when ``video.h264`` is missing or shorter than the
    index, or when an access unit decodes to a different number of frames than it
    did live (the recording does not reproduce the flight's frames).
    """
    p = Path(run_dir) / VIDEO_FILE
    try:
        fh = open(p, "rb")
    except OSError as e:
        raise RecordingError(f"{p}: cannot read the recorded video ({e.strerror}); was the run flown with "
                             "--record-video?") from None
    decoder = H264Decoder()
    current_open: int | None = None
    with fh:
        for row in index_rows:
            fh.seek(int(row["offset_b"]))
            data = fh.read(int(row["size_b"]))
            if len(data) != int(row["size_b"]):
                raise RecordingError(f"{p}: truncated at access unit {row['au_index']} "
                                     f"(offset {row['offset_b']}, {row['size_b']} B expected)")
            opens = int(row["decoder_open"])
            if current_open is None:
                current_open = opens
            elif opens != current_open:
                decoder.open()  # the live watchdog reopened the decoder here
                current_open = opens
            from igate.drone.video import nal_types

            au = AccessUnit(data=data, t_rx=float(row["t_rx"]), n_datagrams=int(row["n_datagrams"] or 0),
                            nal_types=nal_types(data), close_reason="recorded")
            images = decoder.decode(au)
            seqs = [int(s) for s in str(row.get("seqs") or "").split()]
            if len(images) != len(seqs):
                raise RecordingError(
                    f"{p}: access unit {row['au_index']} decoded to {len(images)} frame(s) on replay, "
                    f"{len(seqs)} live (video_index.csv row {int(row['au_index']) + 1})")
            for s, img in zip(seqs, images):
                yield s, img.image_bgr

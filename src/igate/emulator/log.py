"""The emulator's observation log: what it received, what it sent, where it truly was.

Streams (each a list of dicts, thread-safe, optionally mirrored to
``<dir>/<stream>.jsonl`` flushed per row):

* ``commands`` — every command datagram: ``t`` (clock s), ``source``
  ("ip:port"), ``text``, ``outcome`` (``executed`` | ``rejected`` |
  ``ignored``), ``reply`` (text or None), ``detail``.  A motion command is
  logged once, when received; its completion is a ``completed`` event.
* ``events`` — ``completed``, ``interrupted``, ``auto_land``, ``emergency``,
  ``encoder_restart``, ``stall`` ... with ``t`` and fields.
* ``sent`` — every reply datagram sent (``t``, ``dest``, ``text``); state and
  video are counted (``counts()``) rather than logged per datagram.
* ``rc`` — every rc command received while the aircraft was airborne
  (``t``, ``source``, ``a``, ``b``, ``c``, ``d``, ``applied``): the "wire"
  record tests compare with what the host meant to send.
* ``pose`` — the true pose at the state rate (``t``, ``x_m``, ``y_m``,
  ``z_m``, ``yaw_deg``, ``phase``, ``battery_pct``).
* ``frames`` — one row per encoded video frame: ``counter`` (the in-image
  value), ``t_encode_start``, ``t_sent`` (last datagram), ``datagrams``,
  ``bytes``, ``idr``, ``parameter_sets``, ``dropped`` (datagrams lost to
  faults).  ``encode_start_time(counter)`` looks one up for latency.
"""

from __future__ import annotations

import json
import threading
from collections import Counter, deque
from pathlib import Path
from typing import Any, IO

__all__ = ["EmulatorLog", "STREAMS"]

STREAMS = ("commands", "events", "sent", "rc", "pose", "frames")


class EmulatorLog:
    """In-memory (bounded, ``max_rows`` per stream) log with optional JSONL mirror."""

    def __init__(self, *, jsonl_dir: str | Path | None = None, max_rows: int = 500_000) -> None:
        self._lock = threading.Lock()
        self._rows: dict[str, deque[dict[str, Any]]] = {s: deque(maxlen=max_rows) for s in STREAMS}
        self._counts: Counter[str] = Counter()
        self._frame_t: dict[int, float] = {}
        self._files: dict[str, IO[str]] = {}
        if jsonl_dir is not None:
            d = Path(jsonl_dir)
            d.mkdir(parents=True, exist_ok=True)
            self._files = {s: open(d / f"{s}.jsonl", "a", encoding="utf-8") for s in STREAMS}

    def add(self, stream: str, **row: Any) -> None:
        if stream not in self._rows:
            raise ValueError(f"EmulatorLog: unknown stream {stream!r}; expected one of {STREAMS}")
        with self._lock:
            self._rows[stream].append(row)
            if stream == "frames" and "counter" in row:
                self._frame_t[int(row["counter"])] = float(row["t_encode_start"])
                if len(self._frame_t) > 200_000:  # bound memory: forget the oldest half
                    for k in list(self._frame_t)[:100_000]:
                        del self._frame_t[k]
            f = self._files.get(stream)
            if f is not None:
                f.write(json.dumps(row, default=str) + "\n")
                f.flush()

    def count(self, what: str, n: int = 1) -> None:
        with self._lock:
            self._counts[what] += n

    def counts(self) -> dict[str, int]:
        """Totals: ``state_sent``, ``state_dropped``, ``video_datagrams``, ``video_dropped``,
        ``video_frames``, ``replies_sent``, ``replies_dropped``."""
        with self._lock:
            return dict(self._counts)

    def rows(self, stream: str) -> list[dict[str, Any]]:
        with self._lock:
            return list(self._rows[stream])

    # Convenience accessors -------------------------------------------------
    def commands(self, *, name: str | None = None, outcome: str | None = None) -> list[dict[str, Any]]:
        out = self.rows("commands")
        if name is not None:
            out = [r for r in out if r.get("name") == name]
        if outcome is not None:
            out = [r for r in out if r.get("outcome") == outcome]
        return out

    def events(self, kind: str | None = None) -> list[dict[str, Any]]:
        out = self.rows("events")
        return out if kind is None else [r for r in out if r.get("kind") == kind]

    def sent_replies(self) -> list[dict[str, Any]]:
        return self.rows("sent")

    def rc_commands(self) -> list[dict[str, Any]]:
        return self.rows("rc")

    def poses(self) -> list[dict[str, Any]]:
        return self.rows("pose")

    def frames(self) -> list[dict[str, Any]]:
        return self.rows("frames")

    def encode_start_time(self, counter: int) -> float | None:
        """Clock time at which the frame showing ``counter`` started encoding."""
        with self._lock:
            return self._frame_t.get(int(counter))

    def close(self) -> None:
        with self._lock:
            for f in self._files.values():
                f.close()
            self._files = {}

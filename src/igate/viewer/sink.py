"""RerunSink: the flight recorded for Rerun, off the control loop.

The loop's only cost is a ``queue.put`` per record (a few microseconds); one daemon thread
owns the Rerun recording stream and calls :class:`~igate.viewer.rerun_log.RerunLog`. The
queue is bounded (``max_queue`` records): if the viewer side falls behind, records are
dropped and counted (``dropped``) -- the recording is never allowed to slow the flight.

Fed with exactly what the run directory gets: every table row (``write(table, row)``, the
same call as :class:`~igate.runlog.RunWriter`), every H.264 access unit with the frame seqs
it decoded to (``access_unit``, the video tap's signature), and each frame's perception
result (``perception``) for landmarks and face boxes, which the tables do not keep.

Targets: a file (``--rerun PATH.rrd``) or a gRPC server for Rerun's web viewer
(``--view``), bound to 127.0.0.1 unless the user names another address.
"""

from __future__ import annotations

import logging
import queue
import threading
from typing import Any, Mapping, Sequence

from igate.viewer import import_rerun
from igate.viewer.rerun_log import RerunLog

log = logging.getLogger(__name__)

_STOP = object()


class RerunSink:
    def __init__(self, *, recording_id: str, tau_on: float | None, tau_off: float | None,
                 rrd_path: str | None = None, serve: bool = False, web_port: int = 9090,
                 grpc_port: int = 9876, bind_host: str = "127.0.0.1", max_queue: int = 20_000) -> None:
        if rrd_path is None and not serve:
            raise ValueError("RerunSink needs a .rrd path or serve=True")
        rr = import_rerun()
        self.rec = rr.RecordingStream("igate", recording_id=recording_id)
        self.url: str | None = None
        if rrd_path is not None:
            self.rec.save(rrd_path)
        if serve:
            # The gRPC server holds the recording; the web viewer (a static page) connects to it.
            grpc_url = rr.serve_grpc(grpc_port=grpc_port, recording=self.rec)
            if bind_host != "127.0.0.1":
                log.warning("viewer: serving on %s -- anyone who can reach it sees the flight's faces", bind_host)
            rr.serve_web_viewer(web_port=web_port, open_browser=False, connect_to=grpc_url)
            self.url = f"http://{bind_host}:{web_port}/?url={grpc_url}"
        self.log = RerunLog(self.rec, tau_on=tau_on, tau_off=tau_off)
        self.dropped = 0
        self.logged = 0
        self._q: queue.Queue[Any] = queue.Queue(maxsize=max_queue)
        self._thread = threading.Thread(target=self._run, name="igate-rerun-sink", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------------ producers (any thread)

    def _put(self, item: Any) -> None:
        try:
            self._q.put_nowait(item)
        except queue.Full:
            self.dropped += 1

    def write(self, table: str, row: Mapping[str, Any]) -> None:
        self._put(("row", table, dict(row)))

    def access_unit(self, au: Any, seqs: Sequence[int], decoder_open: int = 0) -> None:
        if seqs:
            self._put(("au", int(seqs[0]), float(au.t_rx), bytes(au.data), bool(au.is_idr)))

    def perception(self, *, seq: int, t_s: float, hands: Sequence[Any] | None, faces: Sequence[Any] | None,
                   width_px: int, height_px: int, face_labels: Sequence[str] | None = None) -> None:
        self._put(("perception", seq, t_s, None if hands is None else tuple(hands),
                   None if faces is None else tuple(faces), width_px, height_px,
                   None if face_labels is None else tuple(face_labels)))

    # ------------------------------------------------------------------ the sink's thread

    _TABLES = {"frames": "frame_row", "decisions": "decision", "commands": "command",
               "telemetry": "telemetry", "trials": "trial", "events": "event"}

    def _run(self) -> None:
        while True:
            item = self._q.get()
            if item is _STOP:
                return
            try:
                kind = item[0]
                if kind == "row":
                    fn = self._TABLES.get(item[1])
                    if fn is not None:
                        getattr(self.log, fn)(item[2])
                elif kind == "au":
                    _, seq, t, data, idr = item
                    self.log.access_unit(seq=seq, t_s=t, data=data, is_idr=idr)
                elif kind == "perception":
                    _, seq, t, hands, faces, w, h, labels = item
                    if hands is not None:
                        self.log.hands(seq=seq, t_s=t, hands=hands, width_px=w, height_px=h)
                    if faces is not None:
                        self.log.faces(seq=seq, t_s=t, faces=faces, labels=labels)
                self.logged += 1
            except Exception as e:  # the recording can never break the flight
                log.warning("rerun sink: %s", e)

    def close(self, timeout_s: float = 10.0) -> None:
        """Drain what is queued (bounded), then flush and close the recording."""
        try:
            self._q.put(_STOP, timeout=timeout_s)
        except queue.Full:
            pass
        self._thread.join(timeout_s)
        self.rec.flush()
        self.rec.disconnect()

    def __enter__(self) -> "RerunSink":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

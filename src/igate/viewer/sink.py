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
import os
import queue
import threading
from typing import Any, Mapping, Sequence

from igate.errors import UserError
from igate.viewer import import_rerun
from igate.viewer.rerun_log import RerunLog

log = logging.getLogger(__name__)

_STOP = object()


def _die_with_parent() -> None:
    """In the child before exec: SIGTERM it when the flight process dies (even by SIGKILL), so a
    crashed host never leaves a server publishing the flight's faces (Linux prctl PR_SET_PDEATHSIG)."""
    import ctypes
    import signal

    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, int(signal.SIGTERM))  # PR_SET_PDEATHSIG = 1
    except OSError:
        pass


class ViewerError(UserError):
    """The live viewer cannot be served (port in use, the rerun CLI missing or failing)."""


class ViewerServer:
    """Rerun's web viewer and its gRPC server, in the ``rerun`` CLI of the rerun-sdk wheel, bound
    to ``bind_host`` (127.0.0.1 unless the user names another address: the SDK's own
    ``serve_grpc``/``serve_web_viewer`` take no bind address). Read-only: the page can look at the
    flight, it has no way back to the aircraft (the process only receives the recording)."""

    def __init__(self, *, bind_host: str, web_port: int, grpc_port: int, start_timeout_s: float = 30.0) -> None:
        import shutil
        import socket
        import subprocess
        import sys
        import time

        if bind_host not in ("127.0.0.1", "localhost", "::1"):
            log.warning("viewer: serving on %s -- anyone who can reach it sees the flight's faces", bind_host)
        exe = shutil.which("rerun")
        cmd = [exe] if exe else [sys.executable, "-m", "rerun"]
        cmd += ["--serve-web", "--bind", bind_host, "--port", str(grpc_port), "--web-viewer-port", str(web_port),
                "--hide-welcome-screen"]
        env = {**os.environ, "RERUN_ANALYTICS": "false"}
        self._proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                      stderr=subprocess.PIPE, env=env, preexec_fn=_die_with_parent)
        host = "127.0.0.1" if bind_host in ("127.0.0.1", "localhost", "0.0.0.0", "::") else bind_host
        self.grpc_url = f"rerun+http://{host}:{grpc_port}/proxy"
        self.url = f"http://{host}:{web_port}/?url={self.grpc_url}"
        deadline = time.monotonic() + start_timeout_s  # a child process starting: real time, bounded
        while True:
            if self._proc.poll() is not None:
                err = (self._proc.stderr.read() or b"").decode(errors="replace").strip().splitlines()
                raise ViewerError(f"the Rerun viewer server exited at start ({err[-1] if err else 'no output'})")
            try:
                with socket.create_connection((host, web_port), timeout=0.5), \
                        socket.create_connection((host, grpc_port), timeout=0.5):
                    break
            except OSError:
                if time.monotonic() > deadline:
                    self.close()
                    raise ViewerError(f"the Rerun viewer server did not listen on {host}:{web_port} "
                                      f"within {start_timeout_s:.0f} s") from None
                time.sleep(0.1)

    def close(self) -> None:
        if self._proc.poll() is None:
            self._proc.terminate()
            try:
                self._proc.wait(5)
            except Exception:
                self._proc.kill()


class RerunSink:
    def __init__(self, *, recording_id: str, tau_on: float | None, tau_off: float | None,
                 rrd_path: str | None = None, serve: bool = False, web_port: int = 9090,
                 grpc_port: int = 9876, bind_host: str = "127.0.0.1", max_queue: int = 20_000) -> None:
        if rrd_path is None and not serve:
            raise ValueError("RerunSink needs a .rrd path or serve=True")
        rr = import_rerun()
        self.rec = rr.RecordingStream("igate", recording_id=recording_id)
        self.url: str | None = None
        self._server: Any = None
        if rrd_path is not None:
            self.rec.save(rrd_path)
        if serve:
            self._server = ViewerServer(bind_host=bind_host, web_port=web_port, grpc_port=grpc_port)
            self.rec.connect_grpc(self._server.grpc_url)
            self.url = self._server.url
        self.log = RerunLog(self.rec, tau_on=tau_on, tau_off=tau_off)
        self.dropped = 0
        self.logged = 0
        self._asset_ts: list[int] | None = None
        self.paused = False
        self._q: queue.Queue[Any] = queue.Queue(maxsize=max_queue)
        self._thread = threading.Thread(target=self._run, name="igate-rerun-sink", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------------ producers (any thread)

    def _put(self, item: Any) -> None:
        if self.paused:  # the bench's off condition: the producers return at once
            return
        try:
            self._q.put_nowait(item)
        except queue.Full:
            self.dropped += 1

    def write(self, table: str, row: Mapping[str, Any]) -> None:
        self._put(("row", table, dict(row)))

    def access_unit(self, au: Any, seqs: Sequence[int], decoder_open: int = 0) -> None:
        if seqs:
            self._put(("au", int(seqs[0]), float(au.t_rx), bytes(au.data), bool(au.is_idr)))

    def video_file(self, path: str) -> None:
        """A file camera's video (by asset); each frame's perception item then references its frame."""
        self._put(("asset", str(path)))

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
                elif kind == "asset":
                    self._asset_ts = self.log.video_asset(item[1])
                elif kind == "perception":
                    _, seq, t, hands, faces, w, h, labels = item
                    ts = self._asset_ts
                    if ts is not None and 1 <= seq <= len(ts):  # file camera: seq n is the file's frame n - 1
                        self.log.video_frame(seq=seq, t_s=t, video_ts_ns=ts[seq - 1])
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
        if self._server is not None:
            self._server.close()

    def __enter__(self) -> "RerunSink":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

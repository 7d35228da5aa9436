"""``igate view RUN``: a run directory as a Rerun recording (``.rrd``).

Every table of the run is logged through :class:`~igate.viewer.rerun_log.RerunLog`. The video
comes from the run's own recording when it was flown with ``--record-video``: a drone run's
``video.h264`` access units as a ``VideoStream`` (the bytes the Tello sent, not re-encoded),
a file camera's video by its asset (after checking its SHA-256 against the manifest).
``perception=True`` also re-runs the run's perception (MediaPipe Hands and face detection on
the frames each stage ran on, same schedule and config as the flight; H.264 decoding is
deterministic, so these are the frames the flight saw) to log hand landmarks and face boxes,
which the run tables do not keep.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator, Mapping

import numpy as np

from igate.errors import UserError
from igate.viewer import import_rerun
from igate.viewer.rerun_log import RerunLog, scored_face_labels


class ViewError(UserError):
    """A run that cannot be converted (no run, no recording where one is needed, bad output)."""


@dataclass
class ExportResult:
    path: Path
    rows: dict[str, int] = field(default_factory=dict)
    video_samples: int = 0
    hand_frames: int = 0
    face_frames: int = 0


def _thresholds(manifest: Mapping[str, Any]) -> tuple[float | None, float | None]:
    ident = (manifest.get("config") or {}).get("identity") or {}
    emb = ident.get(str(ident.get("embedder") or "dlib")) or {}
    on, off = emb.get("tau_on"), emb.get("tau_off")
    return (float(on) if on is not None else None, float(off) if off is not None else None)


def _recording(run: Any) -> Mapping[str, Any] | None:
    rec = run.manifest.get("recording")
    return rec if isinstance(rec, Mapping) and rec.get("kind") in ("file", "drone") else None


def _drone_access_units(run_dir: Path, index_rows: list[Mapping[str, Any]]) -> Iterator[tuple[int, float, bytes, bool]]:
    """(seq, t_rx, Annex-B bytes, is_idr) per access unit; units that decoded to no frame (parameter
    sets alone) are prepended to the next one so every sample sits on a frame."""
    from igate.runtime.recorder import VIDEO_FILE

    p = run_dir / VIDEO_FILE
    try:
        fh = open(p, "rb")
    except OSError as e:
        raise ViewError(f"{p}: cannot read the recorded video ({e.strerror})") from None
    pending = b""
    with fh:
        for row in index_rows:
            fh.seek(int(row["offset_b"]))
            data = fh.read(int(row["size_b"]))
            if len(data) != int(row["size_b"]):
                raise ViewError(f"{p}: truncated at access unit {row['au_index']}")
            seqs = [int(s) for s in str(row.get("seqs") or "").split()]
            if not seqs:
                pending += data
                continue
            yield seqs[0], float(row["t_rx"]), pending + data, bool(row.get("is_idr")) or bool(pending)
            pending = b""


def _recorded_images(run: Any, recording: Mapping[str, Any]) -> Iterator[tuple[int, np.ndarray]]:
    if recording["kind"] == "drone":
        from igate.runtime.recorder import iter_recorded_frames

        yield from iter_recorded_frames(run.path, run.tables["video_index"])
        return
    from igate.camera.file import iter_video_frames

    for i, (_t, img) in enumerate(iter_video_frames(str(recording["path"]))):
        yield i + 1, img


def _check_file(run: Any, recording: Mapping[str, Any]) -> Path:
    from igate.runlog.manifest import sha256_file

    p = Path(str(recording.get("path")))
    if not p.is_file():
        raise ViewError(f"{run.path}: the recorded video file {str(p)!r} is gone")
    if sha256_file(p) != recording.get("sha256"):
        raise ViewError(f"{run.path}: the video file {str(p)!r} changed since the run (SHA-256 differs)")
    return p


def export_run(run_dir: str | Path, out: str | Path, *, perception: bool = False) -> ExportResult:
    """Write ``out`` (.rrd) from the run directory ``run_dir``."""
    from igate.runlog import load_run
    from igate.runlog.writer import RunLogError

    rr = import_rerun()
    try:
        run = load_run(run_dir)
    except RunLogError as e:
        raise ViewError(str(e)) from None
    out = Path(out)
    if out.suffix != ".rrd":
        raise ViewError(f"--out {str(out)!r}: expected a path ending in .rrd")
    if out.is_dir():
        raise ViewError(f"--out {str(out)!r}: is a directory; expected a .rrd file path")
    if not out.parent.is_dir():
        raise ViewError(f"--out {str(out)!r}: the folder {str(out.parent)!r} does not exist")
    recording = _recording(run)
    if perception and recording is None:
        raise ViewError(f"{run.path}: --perception needs the run's video; fly it with --record-video")

    rec = rr.RecordingStream("igate", recording_id=run.path.name)
    try:
        rec.save(str(out))
    except Exception as e:  # rerun raises its own error types for an unwritable sink
        raise ViewError(f"--out {str(out)!r}: cannot write ({e})") from None
    tau_on, tau_off = _thresholds(run.manifest)
    log = RerunLog(rec, tau_on=tau_on, tau_off=tau_off)
    res = ExportResult(path=out)
    frames_by_seq = {r["seq"]: r for r in run.tables.get("frames", []) if r.get("seq") is not None}

    if recording is not None and recording["kind"] == "drone":
        for seq, t_rx, data, idr in _drone_access_units(run.path, run.tables.get("video_index", [])):
            log.access_unit(seq=seq, t_s=t_rx, data=data, is_idr=idr)
            res.video_samples += 1
    elif recording is not None:
        path = _check_file(run, recording)
        ts = log.video_asset(str(path))
        for seq, row in sorted(frames_by_seq.items()):
            if 1 <= seq <= len(ts):
                log.video_frame(seq=seq, t_s=row.get("t_rx"), video_ts_ns=ts[seq - 1])
                res.video_samples += 1

    if perception:
        res.hand_frames, res.face_frames = _log_perception(run, recording, frames_by_seq, log)

    res.rows = log.tables(run.tables)
    rec.flush()
    rec.disconnect()
    return res


def _face_labels(faces: Any, row: Mapping[str, Any] | None) -> list[str]:
    if row is None:
        return ["face"] * len(faces)
    return scored_face_labels(faces, similarity=row.get("similarity"), authorized=bool(row.get("authorized")))


def _log_perception(run: Any, recording: Mapping[str, Any], frames_by_seq: Mapping[int, Mapping[str, Any]],
                    log: RerunLog) -> tuple[int, int]:
    from igate.config import ConfigError, load_config
    from igate.perception.pipeline import Perception
    from igate.perception.types import Frame

    try:
        cfg = load_config(base=run.manifest.get("config") or {})
    except ConfigError as e:
        raise ViewError(f"{run.path}/manifest.json: config does not load ({e})") from None
    hand_frames = face_frames = 0
    if recording["kind"] == "file":
        _check_file(run, recording)
    with Perception.from_config(cfg.perception) as perc:
        for seq, img in _recorded_images(run, recording):
            row = frames_by_seq.get(seq)
            if row is None:
                continue  # never consumed (overwritten in the depth-1 buffer): perception did not run
            t = float(row["t_rx"])
            pr = perc.process(Frame(seq=seq, image_bgr=img, t_rx=t, t_decoded=t, decode_ms=0.0))
            h, w = img.shape[:2]
            if pr.hands.ran:
                log.hands(seq=seq, t_s=t, hands=pr.hands.hands, width_px=w, height_px=h)
                hand_frames += 1 if pr.hands.hands else 0
            if pr.faces.ran:
                faces = pr.face_list
                log.faces(seq=seq, t_s=t, faces=faces, labels=_face_labels(faces, row))
                face_frames += 1 if faces else 0
    return hand_frames, face_frames

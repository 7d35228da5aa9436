"""Guided capture of a gesture session (``igate capture``).

For each class in turn: a *cue* phase (``cue_s`` seconds on the injected clock: the
overlay names the class and counts down; the hand detector already runs so the operator
sees the skeleton), then a *record* phase of ``n_per_class`` consumed frames (default
400, the paper's).  Every recorded frame with a hand becomes a sample; frames with no
hand are dropped and counted, so the report gives the usable samples per class (the
paper's 2715/2345/2613/2784 of 2800).

Each completed class is written at once as a part file (``dataset.SessionWriter``), so a
crash or an abort loses at most the class being recorded; the session file is assembled
from the parts at the end.  The frame source is any iterator of :class:`Frame`
(``video_frames`` and ``webcam_frames`` here; the drone link provides its own); a
source that ends early ends the capture the same way as an abort.

``show(image_bgr) -> bool | None`` receives every overlaid frame (e.g.
:func:`opencv_window`); returning ``False`` aborts.  ``progress`` receives a
:class:`CaptureProgress` per frame (for a terminal progress bar).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Sequence

import numpy as np

from igate.errors import UserError
from igate.clock import Clock
from igate.gesture.dataset import DatasetError, Session, SessionWriter
from igate.gesture.labels import GESTURES, check_train_label
from igate.perception import overlay
from igate.perception.types import Frame


class CaptureError(UserError, RuntimeError):
    """Capture could not produce a session (no usable sample, bad source or arguments)."""


@dataclass(frozen=True)
class CaptureProgress:
    label: str
    phase: str  # "cue" | "record"
    class_index: int
    n_classes: int
    recorded: int  # frames consumed in this class's record phase
    usable: int
    n_per_class: int
    cue_left_s: float


@dataclass
class CaptureReport:
    session_path: Path | None
    session: Session | None
    attempted: dict[str, int] = field(default_factory=dict)
    usable: dict[str, int] = field(default_factory=dict)
    dropped_no_hand: dict[str, int] = field(default_factory=dict)
    completed_classes: list[str] = field(default_factory=list)
    aborted: bool = False
    abort_reason: str = ""

    @property
    def usable_total(self) -> int:
        return sum(self.usable.get(c, 0) for c in self.completed_classes)


def capture_session(
    frames: Iterable[Frame],
    out_path: str | os.PathLike[str],
    *,
    detector: Any,
    clock: Clock,
    classes: Sequence[str] = GESTURES,
    n_per_class: int = 400,
    cue_s: float = 3.0,
    meta: dict[str, Any] | None = None,
    show: Callable[[np.ndarray], bool | None] | None = None,
    progress: Callable[[CaptureProgress], None] | None = None,
) -> CaptureReport:
    """Run the guided capture; returns a :class:`CaptureReport` (session assembled if any class completed).

    ``detector`` is a :class:`igate.perception.hands.HandDetector` (anything with
    ``detect(frame) -> list[HandReading]``).  ``meta`` should carry ``background``,
    ``illumination`` and ``notes`` (recorded in the session file).
    """
    if n_per_class < 1:
        raise CaptureError(f"n_per_class: expected >= 1, got {n_per_class}")
    if cue_s < 0:
        raise CaptureError(f"cue_s: expected >= 0 s, got {cue_s}")
    if not classes:
        raise CaptureError("classes: nothing to capture")
    for c in classes:
        check_train_label(c, where="capture classes")  # OTHER: record "not a gesture" hands (issue 17)
    it: Iterator[Frame] = iter(frames)
    m = {"background": "", "illumination": "", "notes": "", "source": "capture"}
    m.update(meta or {})
    m.setdefault("session_id", Path(out_path).stem)
    m.update(n_per_class=int(n_per_class), cue_s=float(cue_s), classes=list(classes))
    report = CaptureReport(session_path=None, session=None)
    writer: SessionWriter | None = None

    def emit(img: np.ndarray, p: CaptureProgress, lines: list[str]) -> bool:
        if progress is not None:
            progress(p)
        if show is None:
            return True
        overlay.draw_text_lines(img, lines)
        frac = (p.class_index + (p.recorded / p.n_per_class if p.phase == "record" else 0.0)) / p.n_classes
        overlay.draw_progress(img, frac, label=f"{p.label}: {p.usable}/{p.recorded} usable")
        return show(img) is not False

    try:
        for ci, label in enumerate(classes):
            # --- cue phase
            t0 = clock.now()
            while True:
                left_s = cue_s - (clock.now() - t0)
                if left_s <= 0:
                    break
                frame = next(it, None)
                if frame is None:
                    raise _Stop(f"frame source ended during the cue for {label}")
                hands = detector.detect(frame)
                img = frame.image_bgr.copy() if show is not None else frame.image_bgr
                if show is not None and hands:
                    overlay.draw_hand(img, hands[0])
                p = CaptureProgress(label, "cue", ci, len(classes), 0, 0, n_per_class, left_s)
                if not emit(img, p, [f"Next: {label}", f"recording in {left_s:.1f} s"]):
                    raise _Stop(f"aborted by the operator during the cue for {label}")
            # --- record phase
            rows: list[tuple[np.ndarray, str, int, float]] = []
            recorded = 0
            while recorded < n_per_class:
                frame = next(it, None)
                if frame is None:
                    raise _Stop(f"frame source ended while recording {label} ({recorded}/{n_per_class})")
                hands = detector.detect(frame)
                recorded += 1
                if hands:
                    h = hands[0]
                    rows.append((h.landmarks_norm, h.handedness, frame.seq, frame.t_rx))
                img = frame.image_bgr.copy() if show is not None else frame.image_bgr
                if show is not None and hands:
                    overlay.draw_hand(img, hands[0])
                p = CaptureProgress(label, "record", ci, len(classes), recorded, len(rows), n_per_class, 0.0)
                if not emit(img, p, [f"REC {label}", f"{recorded}/{n_per_class} frames, {len(rows)} with a hand"]):
                    raise _Stop(f"aborted by the operator while recording {label}")
                if writer is None:
                    writer = SessionWriter(out_path, image_wh_px=(frame.width_px, frame.height_px), meta=m)
            report.attempted[label] = recorded
            report.usable[label] = len(rows)
            report.dropped_no_hand[label] = recorded - len(rows)
            assert writer is not None
            writer.write_class(label, rows, extra_meta={"class": label})
            report.completed_classes.append(label)
    except _Stop as stop:
        report.aborted = True
        report.abort_reason = str(stop)

    usable_done = sum(report.usable.get(c, 0) for c in report.completed_classes)
    if writer is None or usable_done == 0:
        why = report.abort_reason or "no frame had a hand"
        raise CaptureError(f"capture produced no usable sample ({why}); nothing saved")
    summary = {
        "attempted": report.attempted,
        "usable": report.usable,
        "dropped_no_hand": report.dropped_no_hand,
        "aborted": report.aborted,
        "abort_reason": report.abort_reason,
    }
    try:
        session = writer.finish(meta_update={"capture": summary})
    except DatasetError as e:
        raise CaptureError(f"could not assemble the session: {e}") from None
    report.session = session
    report.session_path = Path(out_path)
    return report


class _Stop(Exception):
    pass


# --------------------------------------------------------------------------- sources


def video_frames(path: str | os.PathLike[str], *, t0_s: float = 0.0, max_frames: int | None = None) -> Iterator[Frame]:
    """Decode a video file with PyAV into Frames (seq from 0; ``t_rx`` = ``t0_s`` + presentation time)."""
    import time

    import av  # noqa: PLC0415

    p = Path(path)
    try:
        container = av.open(str(p))
    except (OSError, av.error.FFmpegError) as e:
        raise CaptureError(f"video {str(p)!r}: cannot open ({e})") from None
    try:
        stream = container.streams.video[0]
        seq = 0
        for frame in container.decode(stream):
            t_start = time.perf_counter()
            img = frame.to_ndarray(format="bgr24")
            dec_ms = (time.perf_counter() - t_start) * 1e3
            t = t0_s + (float(frame.pts * stream.time_base) if frame.pts is not None else seq / 30.0)
            yield Frame(seq=seq, image_bgr=img, t_rx=t, t_decoded=t, decode_ms=dec_ms)
            seq += 1
            if max_frames is not None and seq >= max_frames:
                break
    finally:
        container.close()


def webcam_frames(index: int = 0, *, clock: Clock, width_px: int = 960, height_px: int = 720) -> Iterator[Frame]:
    """Frames from an OpenCV webcam (the image is used as the camera gives it: not mirrored)."""
    import cv2  # noqa: PLC0415

    cap = cv2.VideoCapture(index)
    if not cap.isOpened():
        raise CaptureError(f"webcam {index}: cannot open")
    cap.set(cv2.CAP_PROP_FRAME_WIDTH, width_px)
    cap.set(cv2.CAP_PROP_FRAME_HEIGHT, height_px)
    seq = 0
    try:
        while True:
            ok, img = cap.read()
            if not ok:
                return
            t = clock.now()
            yield Frame(seq=seq, image_bgr=img, t_rx=t, t_decoded=t, decode_ms=0.0)
            seq += 1
    finally:
        cap.release()


def opencv_window(name: str = "igate capture") -> Callable[[np.ndarray], bool]:
    """A ``show`` callback: an OpenCV window; 'q' or Esc aborts."""
    import cv2  # noqa: PLC0415

    def show(img: np.ndarray) -> bool:
        cv2.imshow(name, img)
        key = cv2.waitKey(1) & 0xFF
        return key not in (ord("q"), 27)

    return show

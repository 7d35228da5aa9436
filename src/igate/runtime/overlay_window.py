"""The operator's overlay window of ``igate fly`` (OpenCV highgui), and its offscreen renderer.

:class:`OverlayModel` accumulates what the view shows from the session's per-frame
callback: the last hand reading (hands run on every 2nd frame, so the skeleton is
kept until the next hand inference rather than flickering), the last face boxes
with their detection scores and the latest similarity S_t, the arbiter's mode and
reason, a_t, battery, consumed fps (over the last 30 frames) and the frame's age.

:func:`render_overlay` draws that onto a copy of the frame with
:mod:`igate.perception.overlay`'s helpers — no window, so tests (and CI, which has
no display) check the drawing directly.  :class:`OverlayWindow` shows it with
``cv2.imshow`` and returns the key pressed (``cv2.waitKey(1)``: 1 ms, the only
wait on the loop's thread); ``--headless`` never creates one.
"""

from __future__ import annotations

import collections
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from igate.errors import UserError
from igate.perception import overlay as draw
from igate.perception.types import FaceDetection, HandReading

#: Consumed-frame timestamps kept for the fps readout (30 frames ~ 1-3 s of flight video).
FPS_WINDOW_FRAMES = 30
WINDOW_NAME = "IGate"


class OverlayWindowError(UserError):
    """The overlay window cannot be opened (no display): use --headless."""


@dataclass
class OverlayModel:
    """Everything the overlay shows (updated once per consumed frame)."""

    image_bgr: np.ndarray | None = None
    seq: int | None = None
    hand: HandReading | None = None
    hand_seq: int | None = None
    faces: tuple[FaceDetection, ...] = ()
    similarity: float | None = None
    mode: str = "HOVER"
    reason: str = ""
    authorized: bool = False
    gate_reason: str = ""
    gesture: str = "none"
    battery_pct: float | None = None
    failsafe_pct: float | None = None
    frame_age_ms: float | None = None
    cue: str | None = None  # a protocol's prompt (cued holds)
    hover_lock: bool = False
    identity_status: str = ""  # the embedder process: '' / ok / starting / restarting / lost (issue 18 item 3)
    _t_frames: collections.deque = field(default_factory=lambda: collections.deque(maxlen=FPS_WINDOW_FRAMES))

    @property
    def fps(self) -> float | None:
        t = self._t_frames
        if len(t) < 2 or t[-1] <= t[0]:
            return None
        return (len(t) - 1) / (t[-1] - t[0])

    def update(self, read: Any, pr: Any, gate: Any, decision: Any) -> None:
        """From FlightSession.on_frame(read, perception result, gesture info, gate, decision)."""
        f = read.frame
        self.image_bgr = f.image_bgr
        self.seq = f.seq
        self._t_frames.append(read.t_consumed)
        self.frame_age_ms = read.age_s * 1000.0
        if pr.hands.ran:
            self.hand = pr.hand
            self.hand_seq = f.seq
        if pr.faces.ran:
            self.faces = pr.face_list
        if gate is not None:
            self.authorized = bool(gate.authorized)
            self.gate_reason = gate.reason
            if gate.score is not None:
                self.similarity = gate.score
        self.mode = str(decision.mode)
        self.reason = decision.reason_code
        self.gesture = decision.gesture
        self.battery_pct = decision.battery_pct
        self.failsafe_pct = decision.battery_failsafe_pct

    def status_lines(self) -> list[str]:
        fps = self.fps
        bat = "--" if self.battery_pct is None else f"{self.battery_pct:.0f}%"
        fs = "" if self.failsafe_pct is None else f" (failsafe <= {self.failsafe_pct:g}%)"
        age = "--" if self.frame_age_ms is None else f"{self.frame_age_ms:.0f} ms"
        sim = "--" if self.similarity is None else f"{self.similarity:.3f}"
        lines = [
            f"mode {self.mode}  reason {self.reason}",
            f"authorized {'YES' if self.authorized else 'no'} ({self.gate_reason})  S {sim}",
            f"gesture {self.gesture}  battery {bat}{fs}",
            f"fps {'--' if fps is None else f'{fps:.1f}'}  frame age {age}  seq {self.seq}",
        ]
        if self.hover_lock:
            lines.append("HOVER LOCK: transmitted rc is zero")
        if self.identity_status == "lost":
            lines.append("IDENTITY LOST: the embedder process is gone; the gate stays closed")
        elif self.identity_status == "restarting":
            lines.append("IDENTITY DOWN: restarting the embedder process; the gate is closed")
        if self.cue:
            lines.append(self.cue)
        return lines


def render_overlay(model: OverlayModel, *, image_bgr: np.ndarray | None = None) -> np.ndarray:
    """The overlay image (a copy of the frame with skeleton, face boxes and status text)."""
    src = model.image_bgr if image_bgr is None else image_bgr
    if src is None:
        raise ValueError("render_overlay: no frame yet")
    img = np.ascontiguousarray(src).copy()
    if model.hand is not None:
        draw.draw_hand(img, model.hand, show_indices=True)
    if model.faces:
        sim = "" if model.similarity is None else f"S={model.similarity:.2f}"
        color = (0, 200, 0) if model.authorized else (0, 128, 255)
        draw.draw_faces(img, model.faces, labels=[sim] * len(model.faces), color_bgr=color)
    draw.draw_text_lines(img, model.status_lines())
    return img


_DISPLAY_OK: bool | None = None


def check_display(*, timeout_s: float = 15.0) -> None:
    """Raise :class:`OverlayWindowError` unless a highgui window can be opened here.

    OpenCV's Qt backend does not raise when there is no display: it prints "could not
    connect to display" and *aborts the process* (SIGABRT, exit 134), which would
    end a flight without landing.  So a child process opens (and closes) a window
    first; only when that exits cleanly does this process touch highgui.  The
    verdict is cached (one probe, ~0.5 s, per process).
    """
    global _DISPLAY_OK
    if _DISPLAY_OK:
        return
    import os
    import subprocess
    import sys

    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise OverlayWindowError("cannot open the overlay window: no display (DISPLAY is not set); use --headless")
    probe = "import cv2; cv2.namedWindow('igate-probe'); cv2.waitKey(1); cv2.destroyAllWindows()"
    try:
        r = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=timeout_s)
    except subprocess.TimeoutExpired:
        raise OverlayWindowError(f"cannot open the overlay window: the display probe hung for {timeout_s:.0f} s; "
                                 "use --headless") from None
    if r.returncode != 0:
        why = (r.stderr.strip().splitlines() or [f"exit status {r.returncode}"])[0]
        raise OverlayWindowError(f"cannot open the overlay window ({why}); is there a display? use --headless")
    _DISPLAY_OK = True


#: Room left around the window for the title bar and the desktop's panels (px).
SCREEN_MARGIN_PX = 80


def fit_window(stream_wh: tuple[int, int], screen_wh: tuple[int, int] | None, *,
               margin_px: int = SCREEN_MARGIN_PX) -> tuple[int, int]:
    """The window's image size: the stream's own size, or the largest of its aspect ratio that
    fits the screen less ``margin_px`` (never larger than the stream: upscaling adds nothing)."""
    w, h = stream_wh
    if screen_wh is None:
        return w, h
    sw, sh = max(1, screen_wh[0] - margin_px), max(1, screen_wh[1] - margin_px)
    k = min(1.0, sw / w, sh / h)
    return max(1, int(w * k)), max(1, int(h * k))


def screen_size() -> tuple[int, int] | None:
    """The X screen's size from ``xwininfo -root`` (x11-utils), or None if it cannot be read."""
    import re
    import subprocess

    try:
        out = subprocess.run(["xwininfo", "-root"], capture_output=True, text=True, timeout=5).stdout
    except (OSError, subprocess.TimeoutExpired):
        return None
    mw, mh = re.search(r"Width:\s*(\d+)", out), re.search(r"Height:\s*(\d+)", out)
    return (int(mw.group(1)), int(mh.group(1))) if mw and mh else None


class OverlayWindow:
    """A highgui window: ``show(model)`` draws and returns the key code (-1: none).

    Opened at the stream's own size, or the largest that fits the screen (:func:`fit_window`),
    with no toolbar (``WINDOW_GUI_NORMAL``) and a fixed size (``WINDOW_AUTOSIZE``): Qt's
    ``WINDOW_NORMAL`` opened at 400x300 with a toolbar, scaling 960x720 frames down to 0.42x
    and the status text to ~5 px. When the window is smaller than the stream, the frame is
    resized *before* the overlay is drawn, so the text keeps its pixel size (0.6 Hershey,
    ~13 px capitals) on screen.
    """

    def __init__(self, *, name: str = WINDOW_NAME) -> None:
        import cv2

        check_display()
        self.name = name
        try:
            cv2.namedWindow(name, cv2.WINDOW_AUTOSIZE | cv2.WINDOW_GUI_NORMAL)
        except cv2.error as e:
            raise OverlayWindowError(
                f"cannot open the overlay window ({str(e).strip().splitlines()[-1]}); "
                "is there a display? use --headless"
            ) from None
        self._open = True
        self._screen = screen_size()
        self.size_px: tuple[int, int] | None = None  # (w, h) of the image shown, once known

    def show(self, model: OverlayModel) -> int:
        import cv2

        if not self._open or model.image_bgr is None:
            return -1
        h, w = model.image_bgr.shape[:2]
        if self.size_px is None:
            self.size_px = fit_window((w, h), self._screen)
        frame = model.image_bgr
        if self.size_px != (w, h):
            frame = cv2.resize(frame, self.size_px, interpolation=cv2.INTER_AREA)
        cv2.imshow(self.name, render_overlay(model, image_bgr=frame))
        return int(cv2.waitKey(1))

    def poll_key(self) -> int:
        import cv2

        return int(cv2.waitKey(1)) if self._open else -1

    def close(self) -> None:
        import cv2

        if self._open:
            try:
                cv2.destroyWindow(self.name)
            except cv2.error:
                pass
            self._open = False

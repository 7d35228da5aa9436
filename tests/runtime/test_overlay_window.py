"""The overlay is rendered offscreen (CI has no display): skeleton, face boxes, status text."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from igate.perception.types import FaceDetection, Frame, HandReading
from igate.runtime.overlay_window import OverlayModel, render_overlay


def _hand() -> HandReading:
    rng = np.random.default_rng(1)
    lm = np.column_stack([0.3 + 0.3 * rng.random(21), 0.3 + 0.3 * rng.random(21), np.zeros(21)])
    return HandReading(landmarks_norm=lm, handedness="Right", score=0.9,
                       box_norm=(lm[:, 0].min(), lm[:, 1].min(), lm[:, 0].max(), lm[:, 1].max()), seq=1, t_rx=0.0)


def _face() -> FaceDetection:
    return FaceDetection(box_norm=(0.6, 0.1, 0.2, 0.25), keypoints_norm=np.full((6, 2), 0.7), score=0.93,
                         seq=1, t_rx=0.0, image_w_px=640, image_h_px=480)


def _update(model: OverlayModel, seq: int, t: float, *, hands_ran: bool, faces_ran: bool, hand=None, faces=()):
    img = np.zeros((480, 640, 3), np.uint8)
    read = SimpleNamespace(frame=Frame(seq, img, t, t, 1.0), age_s=0.012, t_consumed=t + 0.012)
    pr = SimpleNamespace(hands=SimpleNamespace(ran=hands_ran), hand=hand, faces=SimpleNamespace(ran=faces_ran),
                         face_list=tuple(faces))
    gate = SimpleNamespace(authorized=True, reason="open", score=0.981)
    dec = SimpleNamespace(mode="GESTURE", reason_code="gesture", gesture="LEFT", battery_pct=87.0,
                          battery_failsafe_pct=15.0)
    model.update(read, pr, gate, dec)


def test_overlay_draws_skeleton_faces_and_status() -> None:
    m = OverlayModel(hover_lock=True)
    hand, face = _hand(), _face()
    _update(m, 1, 0.0, hands_ran=True, faces_ran=False, hand=hand)
    _update(m, 2, 0.1, hands_ran=False, faces_ran=True, faces=[face])  # the skeleton persists
    assert m.hand is hand and m.faces == (face,)
    assert m.fps == pytest.approx(10.0)
    img = render_overlay(m)
    assert img.shape == (480, 640, 3) and not np.shares_memory(img, m.image_bgr)
    assert not m.image_bgr.any()  # the frame itself is not drawn on
    for i in (0, 8, 20):  # joints
        x, y = (hand.landmarks_norm[i, :2] * (640, 480)).round().astype(int)
        assert img[y, x].any(), i
    x0, y0 = int(0.6 * 640), int(0.1 * 480)  # the face box corner, drawn in the authorized colour
    assert tuple(img[y0, x0 + 5]) == (0, 200, 0)
    lines = m.status_lines()
    assert lines[0] == "mode GESTURE  reason gesture"
    assert "authorized YES" in lines[1] and "S 0.981" in lines[1]
    assert "battery 87%" in lines[2] and "failsafe <= 15%" in lines[2]
    assert "fps 10.0" in lines[3] and "frame age 12 ms" in lines[3]
    assert lines[4].startswith("HOVER LOCK")
    assert img[:120, :300].any()  # the text strip


def test_render_without_a_frame_is_an_error() -> None:
    with pytest.raises(ValueError, match="no frame"):
        render_overlay(OverlayModel())


def test_no_display_is_a_clear_error_not_an_abort(monkeypatch) -> None:
    """OpenCV's Qt backend SIGABRTs without a display; check_display refuses first."""
    import igate.runtime.overlay_window as ow

    monkeypatch.setattr(ow, "_DISPLAY_OK", None)
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(ow.OverlayWindowError, match="no display"):
        ow.OverlayWindow()
    # a display that does not exist: the probe child aborts, this process does not
    monkeypatch.setenv("DISPLAY", ":987")
    with pytest.raises(ow.OverlayWindowError, match="use --headless"):
        ow.check_display()
    assert ow._DISPLAY_OK is None


def test_a_lost_or_restarting_embedder_is_said_on_the_overlay():
    """Issue 18 item 3: never a silent loss of identity."""
    assert not any("IDENTITY" in line for line in OverlayModel(identity_status="ok").status_lines())
    assert any(line.startswith("IDENTITY LOST") for line in OverlayModel(identity_status="lost").status_lines())
    assert any(line.startswith("IDENTITY DOWN") for line in OverlayModel(identity_status="restarting").status_lines())


# --------------------------------------------------------------------------- a real window (Xvfb)

from igate.runtime.overlay_window import fit_window  # noqa: E402


def test_fit_window_keeps_the_stream_size_when_it_fits_and_the_aspect_when_not() -> None:
    assert fit_window((960, 720), (1280, 900)) == (960, 720)
    assert fit_window((960, 720), None) == (960, 720)
    w, h = fit_window((960, 720), (800, 600))
    assert (w, h) == (693, 520) and abs(w / h - 960 / 720) < 0.01
    assert fit_window((640, 480), (3840, 2160)) == (640, 480)  # never upscaled


_SHOW_WINDOW = r"""
import sys, time, cv2, numpy as np
from types import SimpleNamespace
from igate.perception.types import Frame
from igate.runtime.overlay_window import OverlayModel, OverlayWindow
img = cv2.resize(cv2.imread(sys.argv[1]), (960, 720))
m = OverlayModel()
read = SimpleNamespace(frame=Frame(7, img, 0.0, 0.0, 1.0), age_s=0.002, t_consumed=0.002)
pr = SimpleNamespace(hands=SimpleNamespace(ran=False), hand=None, faces=SimpleNamespace(ran=False), face_list=())
m.update(read, pr, SimpleNamespace(authorized=True, reason="open", score=0.981),
         SimpleNamespace(mode="FACE_FOLLOW", reason_code="following", gesture="none", battery_pct=87.0,
                         battery_failsafe_pct=15.0))
win = OverlayWindow()
t0 = time.monotonic()
while time.monotonic() - t0 < float(sys.argv[2]):
    win.show(m)
print("shown", win.size_px, flush=True)
"""


def _window_geometry(display: str, child, timeout_s: float = 120.0) -> tuple[int, int] | None:
    import re
    import subprocess
    import time

    # A real X server and a real child: a bounded real-time poll until the window has shown a
    # frame (Qt maps it at a small initial size first) and its size is the same on two reads.
    # A child that has exited shows no window: stop at once (its stderr says why).
    deadline = time.monotonic() + timeout_s
    last = None
    while time.monotonic() < deadline and child.poll() is None:
        out = subprocess.run(["xwininfo", "-name", "IGate"], capture_output=True, text=True,
                             env={**__import__("os").environ, "DISPLAY": display}).stdout
        mw, mh = re.search(r"Width:\s*(\d+)", out), re.search(r"Height:\s*(\d+)", out)
        geom = (int(mw.group(1)), int(mh.group(1))) if mw and mh else None
        if geom is not None and geom == last and min(geom) > 100:
            return geom
        last = geom
        time.sleep(0.5)
    return last


def _show_window(display: str, photo: str):
    """The child that shows the overlay window until terminated, and the window's settled size.

    One retry when the first child exits without a window (beside a CPU hog, 1 of ~10 full runs:
    the window never appeared in 120 s; a fresh Xvfb can refuse a client that connects just after
    its socket appears).  A second failure is the test's: its stderr is in the message."""
    import subprocess
    import sys
    import time

    env = {**__import__("os").environ, "DISPLAY": display, "QT_QPA_PLATFORM": "xcb"}
    for attempt in (1, 2):
        child = subprocess.Popen([sys.executable, "-c", _SHOW_WINDOW, photo, "180"], env=env,
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        geom = _window_geometry(display, child)
        if geom is not None or child.poll() is None or attempt == 2:
            return child, geom
        time.sleep(1.0)  # the child exited without a window: once more
    raise AssertionError("unreachable")


_GRAB = r"""
import sys, av, numpy as np
with av.open(sys.argv[1], format="x11grab", options={"video_size": sys.argv[2]}) as c:
    np.save(sys.argv[3], next(c.decode(video=0)).to_ndarray(format="bgr24"))
"""


def _screenshot(display: str, wh: tuple[int, int], out_npy) -> np.ndarray:
    """The X screen through FFmpeg's x11grab (PyAV), in a child: x11grab and OpenCV's Qt
    backend in one process crash (two xcb stacks)."""
    import subprocess
    import sys

    subprocess.run([sys.executable, "-c", _GRAB, display, f"{wh[0]}x{wh[1]}", str(out_npy)], check=True,
                   timeout=60, capture_output=True)
    return np.load(out_npy)


def _status_text_height_px(shot: np.ndarray, win_wh: tuple[int, int]) -> int:
    """Height of the first status line's white glyphs, inside its black backing strip."""
    region = shot[: min(60, win_wh[1]), : min(500, win_wh[0])]
    white = (region.min(axis=2) > 200)
    rows = np.flatnonzero(white.any(axis=1))
    if rows.size == 0:
        return 0
    first = rows[rows <= rows[0] + 30]  # one line (line pitch 22 px)
    return int(first[-1] - first[0] + 1)


@pytest.mark.parametrize("screen,expected", [((1280, 900), (960, 720)), ((800, 600), (693, 520))])
def test_overlay_window_opens_at_the_stream_size_or_the_largest_that_fits(tmp_path, screen, expected) -> None:

    import cv2
    from matplotlib import cbook

    from xvfb import xvfb

    photo = cbook.get_sample_data("grace_hopper.jpg", asfileobj=False)
    with xvfb(*screen) as display:
        child, geom = _show_window(display, str(photo))
        shot, alive = None, False
        try:
            if geom == expected:
                import time
                # A real X server paints when the child gets the CPU: poll the screen until the
                # window shows the frame, up to 30 s (beside a loaded CPU one fixed 1 s wait showed a
                # black window; the paint cannot be driven by a manual clock).
                deadline = time.monotonic() + 30.0
                while True:
                    shot = _screenshot(display, screen, tmp_path / "shot.npy")
                    if shot[: expected[1], : expected[0]].std() > 20 or time.monotonic() > deadline:
                        break
                    time.sleep(0.25)
                alive = child.poll() is None  # still showing: it did not crash while we looked
        finally:
            child.terminate()
            out, err = child.communicate(timeout=60)
        assert geom == expected, f"window {geom}, expected {expected}; child exit {child.returncode}: {err[-1500:]}"
        assert alive, err[-2000:]
    cv2.imwrite(str(tmp_path / f"window-{screen[0]}x{screen[1]}.png"), shot)
    # the window shows the frame (not a blank or a toolbar) and the status text is legible
    win = shot[: expected[1], : expected[0]]
    assert win.std() > 20
    text_h = _status_text_height_px(shot, expected)
    assert text_h >= 10, f"status text {text_h} px tall"  # was ~5 px in a 400x300 window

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

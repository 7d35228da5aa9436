"""Camera calibration against the paper's measured optics, with real MediaPipe.

The paper: median sqrt(rho) * d = 0.258 m, i.e. a MediaPipe face box of
0.258 * sqrt(960 * 720) / d = 214.5 px*m / d on the aircraft's 960x720
stream.  A life-size face billboard rendered at distance d, H.264-encoded
and decoded as the host would see it, must give a full-range MediaPipe face
box within +-15 % of that.
"""

from __future__ import annotations

import math

import av
import cv2
import mediapipe as mp
import pytest

from igate.emulator.camera import (
    PAPER_FACE_BOX_PX_M,
    CameraPose,
    Renderer,
    Scene,
    face_billboard,
)
from igate.emulator.encoder import H264Encoder, packetise


@pytest.fixture(scope="module")
def face_detector():
    det = mp.solutions.face_detection.FaceDetection(model_selection=1, min_detection_confidence=0.5)
    yield det
    det.close()


def through_h264(images):
    enc = H264Encoder()
    dec = av.CodecContext.create("h264", "r")
    out = []
    for img in images:
        for pkt in dec.parse(b"".join(packetise(enc.encode(img)))):
            out += [f.to_ndarray(format="bgr24") for f in dec.decode(pkt)]
    for pkt in dec.parse(None):
        out += [f.to_ndarray(format="bgr24") for f in dec.decode(pkt)]
    out += [f.to_ndarray(format="bgr24") for f in dec.decode(None)]
    enc.close()
    return out


def test_paper_constant():
    assert PAPER_FACE_BOX_PX_M == pytest.approx(214.5, abs=0.2)
    assert PAPER_FACE_BOX_PX_M / 1.75 == pytest.approx(122.6, abs=0.2)  # the paper measured 132 px at 1.75 m
    # rho* = 0.075 of the frame area <-> d = 0.258 / sqrt(0.075) = 0.94 m
    assert 0.258 / math.sqrt(0.075) == pytest.approx(0.94, abs=0.01)


@pytest.mark.parametrize("photo", ["grace_hopper", "astronaut"])
def test_face_box_matches_paper_optics(face_detector, photo):
    distances = [0.7, 0.94, 1.5, 1.75]
    renderer = Renderer()
    images = []
    for d in distances:
        scene = Scene()
        scene.add(face_billboard(photo, distance_m=d, face_height_m=0.85))
        # Two identical frames per distance: the decoder returns all of them after flushing.
        images += [renderer.render(scene, CameraPose(0.0, 0.0, 0.85, 0.0))] * 2
    decoded = through_h264(images)
    assert len(decoded) == len(images)
    for i, d in enumerate(distances):
        frame = decoded[2 * i + 1]
        res = face_detector.process(cv2.cvtColor(frame, cv2.COLOR_BGR2RGB))
        assert res.detections, f"{photo}: no face found at {d} m"
        best = max(res.detections, key=lambda x: x.score[0])
        box = best.location_data.relative_bounding_box
        width_px = box.width * frame.shape[1]
        expected = PAPER_FACE_BOX_PX_M / d
        assert width_px == pytest.approx(expected, rel=0.15), f"{photo} at {d} m: {width_px:.0f} px vs {expected:.0f}"
        # And the face sits where the scene put it: on the optical axis.
        cx = (box.xmin + box.width / 2) * frame.shape[1]
        assert abs(cx - 480) < 0.1 * width_px + 5


def test_off_axis_and_yawed_views_move_the_face(face_detector):
    renderer = Renderer()
    scene = Scene()
    scene.add(face_billboard("grace_hopper", distance_m=1.2, face_height_m=0.85))
    xs = []
    for yaw in (-8.0, 0.0, 8.0):
        img = renderer.render(scene, CameraPose(0.0, 0.0, 0.85, yaw))
        res = face_detector.process(cv2.cvtColor(img, cv2.COLOR_BGR2RGB))
        box = res.detections[0].location_data.relative_bounding_box
        xs.append((box.xmin + box.width / 2) * 960)
    # Turning right (cw, +yaw) moves the face left in the image, by ~F * tan(8 deg) = 189 px.
    assert xs[0] > xs[1] > xs[2]
    assert xs[0] - xs[1] == pytest.approx(1344 * math.tan(math.radians(8.0)), rel=0.15)


def test_life_size_person_photo_shows_detectable_hands(face_detector, shared_data):
    """Scale a real photo by its face (0.16 m MediaPipe box) and the hands in it are
    life size too: MediaPipe Hands finds both at stand-off distances of the paper."""
    photo = cv2.imread(str(shared_data / "images" / "google_samples" / "google_sample_woman_hands.jpg"))
    res = face_detector.process(cv2.cvtColor(photo, cv2.COLOR_BGR2RGB))
    box = res.detections[0].location_data.relative_bounding_box
    renderer = Renderer()
    with mp.solutions.hands.Hands(static_image_mode=True, max_num_hands=2, model_complexity=1) as hands:
        for d in (1.0, 1.5):
            scene = Scene()
            scene.add(face_billboard(photo, distance_m=d, face_box_frac=box.width,
                                     face_center_frac=(box.xmin + box.width / 2, box.ymin + box.height / 2)))
            img = renderer.render(scene, CameraPose(0.0, 0.0, 0.85, 0.0))
            found = hands.process(cv2.cvtColor(img, cv2.COLOR_BGR2RGB)).multi_hand_landmarks or []
            assert len(found) == 2, f"{len(found)} hands at {d} m"

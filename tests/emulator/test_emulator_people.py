"""Whole people in the emulator (igate.emulator.people): bundled cut-outs, posed arms,
life-size staging, checked against the renderer's optics and real MediaPipe.

Cost: ~3 s (one MediaPipe face-detection graph, a few renders)."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from igate.emulator.camera import (
    PAPER_FACE_BOX_PX_M,
    CameraPose,
    PinholeCamera,
    Renderer,
    Scene,
)
from igate.emulator.people import (
    ArmPose,
    Person,
    PersonPhoto,
    load_person,
    person_names,
    pose_image,
    posed,
)


def test_the_bundled_people_load_with_alpha_and_landmarks() -> None:
    assert person_names() == ["bystander", "operator"]
    for name in person_names():
        p = load_person(name)
        assert p.image.ndim == 3 and p.image.shape[2] == 4 and p.image.dtype == np.uint8
        a = p.image[:, :, 3]
        assert 0.15 < (a > 0).mean() < 0.8  # a person, not the whole photo or nothing
        x, y, w, h = p.face_box_px
        assert a[int(y + h / 2), int(x + w / 2)] == 255  # her face is inside her cut-out
        assert a[int(p.wrist_px[1]), int(p.wrist_px[0])] > 0  # and so is her wrist


def test_unknown_person_and_pose_are_refused_with_the_names() -> None:
    with pytest.raises(ValueError, match="expected one of"):
        load_person("nobody")
    person = Person.stage("operator", {"rest": ArmPose()}, distance_m=1.3, face_height_m=0.85)
    with pytest.raises(ValueError, match="unknown pose 'UP'"):
        person.set_pose("UP")


def test_the_hand_in_the_photo_is_life_size() -> None:
    """Scaled by its face box (0.16 m), the photo's hand is an adult's: wrist to the tip
    of the extended index finger (operator, pointing) ~0.17 m; the bystander's open hand
    ("four") wrist to her hand box's top ~0.15-0.2 m."""
    for name, lo, hi in (("operator", 0.13, 0.21), ("bystander", 0.13, 0.22)):
        p = load_person(name)
        px_per_m = p.width_px / p.width_m
        x0, y0, x1, _ = p.hand_box_px
        length_m = math.hypot(p.wrist_px[0] - (x0 + x1) / 2, p.wrist_px[1] - y0) / px_per_m
        assert lo <= length_m <= hi, (name, length_m)


def test_the_identity_pose_is_the_photograph() -> None:
    p = load_person("operator")
    assert np.array_equal(pose_image("operator", ArmPose()), p.image)


def test_posing_keeps_the_face_and_mirroring_is_a_flip() -> None:
    p = load_person("operator")
    x, y, w, h = (round(v) for v in p.face_box_px)
    bent = pose_image("operator", ArmPose(elbow_deg=45.0, wrist_deg=45.0))
    assert np.array_equal(bent[y:y + h, x:x + w], p.image[y:y + h, x:x + w])
    mirrored = pose_image("operator", ArmPose(elbow_deg=45.0, wrist_deg=45.0, mirror=True))
    assert np.array_equal(mirrored, cv2.flip(bent, 1))


def _rotate(pt, centre, deg):
    """Counter-clockwise as seen in the image (y down), OpenCV's convention."""
    m = cv2.getRotationMatrix2D(tuple(map(float, centre)), deg, 1.0)
    return m @ np.array([pt[0], pt[1], 1.0])


def _synthetic_person() -> PersonPhoto:
    """A 400x400 cut-out with known parts: a grey body block, a blue forearm from the
    elbow (300, 300) up to the wrist (300, 150), a red hand above the wrist."""
    img = np.zeros((400, 400, 4), np.uint8)
    img[330:400, 20:120] = (128, 128, 128, 255)  # body, out of the arm's reach
    img[150:300, 290:311] = (255, 0, 0, 255)  # forearm (BGR blue)
    img[90:150, 285:316] = (0, 0, 255, 255)  # hand (BGR red)
    return PersonPhoto("synthetic", img, face_box_px=(60.0, 120.0, 80.0, 80.0), elbow_px=(300.0, 300.0),
                       wrist_px=(300.0, 150.0), hand_box_px=(290.0, 100.0, 311.0, 150.0))


def _centroid(img: np.ndarray, bgr) -> tuple[float, float, int]:
    m = np.all(np.abs(img[:, :, :3].astype(int) - np.array(bgr)) < 40, axis=2) & (img[:, :, 3] > 200)
    ys, xs = np.nonzero(m)
    return float(xs.mean()), float(ys.mean()), int(m.sum())


@pytest.mark.parametrize("elbow_deg,wrist_deg", [(0.0, 90.0), (90.0, 0.0), (45.0, 45.0), (30.0, 150.0), (-20.0, 10.0)])
def test_the_hand_moves_rigidly_with_the_forearm_about_the_elbow_then_the_wrist(elbow_deg, wrist_deg) -> None:
    """Known answer on a synthetic cut-out: the hand's pixels land where rotating it about
    the wrist, then the forearm (with the hand) about the elbow, puts them (the hand is
    drawn last, so all of it shows); the forearm where the elbow rotation puts it (within
    5 px: the hand may cover its end); the body does not move; mirroring is a flip."""
    p = _synthetic_person()
    hx, hy, hn = _centroid(p.image, (0, 0, 255))
    fx, fy, _ = _centroid(p.image, (255, 0, 0))
    out = posed(p, ArmPose(elbow_deg=elbow_deg, wrist_deg=wrist_deg))
    want_h = _rotate(_rotate((hx, hy), p.wrist_px, wrist_deg), p.elbow_px, elbow_deg)
    want_f = _rotate((fx, fy), p.elbow_px, elbow_deg)
    gx, gy, gn = _centroid(out, (0, 0, 255))
    assert math.hypot(gx - want_h[0], gy - want_h[1]) <= 2.0, ((gx, gy), want_h)
    assert gn == pytest.approx(hn, rel=0.1)
    gx, gy, gn = _centroid(out, (255, 0, 0))
    if wrist_deg < 120:  # folded back (150 deg) the hand hides much of the forearm
        assert math.hypot(gx - want_f[0], gy - want_f[1]) <= 5.0, ((gx, gy), want_f)
    assert np.array_equal(out[330:400, 20:120], p.image[330:400, 20:120])
    assert np.array_equal(posed(p, ArmPose(elbow_deg, wrist_deg, mirror=True)), cv2.flip(out, 1))


def test_set_pose_keeps_her_face_where_it_is_in_the_world() -> None:
    poses = {"rest": ArmPose(elbow_deg=167.0), "RIGHT": ArmPose(45.0, 45.0, mirror=True), "UP": ArmPose()}
    person = Person.stage("operator", poses, distance_m=1.3, face_height_m=0.85, bearing_deg=20.0)
    f0 = person.face_world()
    b = math.radians(20.0)
    assert f0 == pytest.approx([1.3 * math.sin(b), 1.3 * math.cos(b), 0.85], abs=1e-9)
    for pose in ("RIGHT", "UP", "rest", "RIGHT"):
        person.set_pose(pose)
        assert person.face_world() == pytest.approx(f0, abs=1e-9)
    person.set_face((0.1, 1.5, 0.97))
    person.set_pose("UP")
    assert person.face_world() == pytest.approx([0.1, 1.5, 0.97], abs=1e-9)


@pytest.mark.parametrize("name", ["operator", "bystander"])
@pytest.mark.parametrize("pose", [ArmPose(elbow_deg=167.0), ArmPose(elbow_deg=45.0, wrist_deg=45.0, mirror=True)])
def test_a_staged_person_renders_life_size_where_her_face_is(face_detector, name, pose) -> None:
    """MediaPipe's face box on the rendered frame: ~214.5 px*m / d wide (the paper's
    calibration) and centred where the camera projects her face point."""
    d = 1.3
    person = Person.stage(name, {"p": pose}, pose="p", distance_m=d, face_height_m=0.85)
    scene = Scene()
    scene.add(person.board)
    cam_pose = CameraPose(0.15, 0.0, 0.80, 5.0)  # off-axis, so the projection is exercised
    img = Renderer().render(scene, cam_pose)
    uv, depth = PinholeCamera().project(person.face_world()[None, :], cam_pose)
    dets = face_detector.detect_image(img)
    assert len(dets) == 1
    x, y, w, h = dets[0].box_norm
    assert w * 960 == pytest.approx(PAPER_FACE_BOX_PX_M / float(depth[0]), rel=0.1)
    assert (x + w / 2) * 960 == pytest.approx(uv[0, 0], abs=0.06 * w * 960 + 3)
    assert (y + h / 2) * 720 == pytest.approx(uv[0, 1], abs=0.1 * h * 720 + 3)


@pytest.fixture(scope="module")
def face_detector():
    from igate.perception.faces import FaceDetector

    with FaceDetector(model_selection=1) as fd:
        yield fd

"""The demo script's side-by-side staging does not depend on how well the aircraft's hold converged.

Pure geometry, no rendering (~0.1 s): the real :class:`igate.demo.scene.DemoScript` walks the
bystander in (``_start_side``) with the aircraft pinned at poses the demo's regain step accepts
(the standoff off by up to ``REGAIN_DISTANCE_TOL_M``, a yaw of ~1.5 deg that the follow's
deadband leaves), and her face must land at the same place in the camera's frame every time.
Before session 8 she was placed relative to the operator, so at 0.83 m or 1.5 deg her raised
hand left the picture (rendered: no hand detected), and one demo in seven beside a CPU hog read
it OTHER; ``tests/demo/test_demo_people.py`` judges the nominal picture with the real detectors.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import igate.demo.scene as S
from igate.clock import ManualClock
from igate.emulator.camera import CAMERA_ABOVE_BODY_M
from igate.emulator.flight import Pose


def _camera_frame(p: Pose, xyz: np.ndarray) -> tuple[float, float, float]:
    """(right, forward, up) of the world point ``xyz`` from the aircraft camera at pose ``p``."""
    yaw = math.radians(p.yaw_deg)
    right, fwd = np.array([math.cos(yaw), -math.sin(yaw)]), np.array([math.sin(yaw), math.cos(yaw)])
    d = np.array([xyz[0] - p.x_m, xyz[1] - p.y_m])
    return float(d @ right), float(d @ fwd), float(xyz[2] - (p.z_m + CAMERA_ABOVE_BODY_M))


def _walk_in(distance_m: float, yaw_deg: float, lateral_m: float = 0.0) -> tuple[Pose, np.ndarray, np.ndarray]:
    """The aircraft ``distance_m`` from the operator's face (camera level with it), turned
    ``yaw_deg`` and ``lateral_m`` to the side; returns its pose and both faces after she walks in."""
    clock = ManualClock()
    _scene, script = S.build_scene(clock=clock, on_step=lambda s: None)
    op = script.operator_person
    op.set_pose("rest")
    op.set_face((0.0, 2.0, S.STAND_FACE_HEIGHT_M))
    f = op.face_world()
    pose = Pose(clock.now(), float(f[0]) + lateral_m, float(f[1]) - distance_m, float(f[2]) - CAMERA_ABOVE_BODY_M, yaw_deg)
    script.emulator = S._PinnedAircraft(pose)
    script._start_side()
    assert script.phase == "side" and script.bystander_person.visible
    return pose, op.face_world(), script.bystander_person.face_world()


def test_at_the_nominal_hold_she_stands_where_the_offset_says() -> None:
    """At the standoff, centred, the staging is the documented offset from the operator's face."""
    pose, op, by = _walk_in(S.STANDOFF_M, 0.0)
    dr, dfw, dz = S.SIDE_BY_SIDE_OFFSET_M
    assert np.allclose(by - op, (dr, dfw, dz), atol=1e-9)
    assert _camera_frame(pose, by) == pytest.approx((dr, S.STANDOFF_M + dfw, dz), abs=1e-9)


@pytest.mark.parametrize("distance_m,yaw_deg,lateral_m", [
    (S.STANDOFF_M - 0.11, 0.0, 0.0),   # the regain accepts the standoff within REGAIN_DISTANCE_TOL_M (0.12)
    (S.STANDOFF_M + 0.11, 0.0, 0.0),
    (S.STANDOFF_M, 1.5, 0.0),          # the follow's 0.02-frame deadband: ~1.2 deg off the axis
    (S.STANDOFF_M - 0.11, -1.5, 0.03),
    (S.STANDOFF_M, 7.8, 0.0),          # a heading the demo held (2026-12-18)
])
def test_her_place_in_the_camera_frame_does_not_depend_on_the_hold(distance_m, yaw_deg, lateral_m) -> None:
    pose, op, by = _walk_in(distance_m, yaw_deg, lateral_m)
    dr, dfw, dz = S.SIDE_BY_SIDE_OFFSET_M
    assert _camera_frame(pose, by) == pytest.approx((dr, S.STANDOFF_M + dfw, dz), abs=1e-9)
    # ... and she is still beside and behind the operator, not in front of her
    assert _camera_frame(pose, by)[1] > _camera_frame(pose, op)[1]
    assert _camera_frame(pose, by)[0] < _camera_frame(pose, op)[0]


def test_a_hold_off_nominal_would_have_moved_her_relative_to_the_operator() -> None:
    """The test above can fail: placed relative to the operator (the pre-session-8 rule), her
    camera-frame place moves with the hold by the hold's own error."""
    pose, op, by = _walk_in(S.STANDOFF_M - 0.11, 1.5)
    dr, dfw, dz = S.SIDE_BY_SIDE_OFFSET_M
    yaw = math.radians(pose.yaw_deg)
    right, fwd = np.array([math.cos(yaw), -math.sin(yaw), 0.0]), np.array([math.sin(yaw), math.cos(yaw), 0.0])
    old_rule = op + dr * right + dfw * fwd + np.array([0.0, 0.0, dz])
    assert _camera_frame(pose, old_rule)[1] == pytest.approx(S.STANDOFF_M - 0.11 + dfw, abs=1e-3)  # 0.11 m nearer
    assert _camera_frame(pose, by)[1] == pytest.approx(S.STANDOFF_M + dfw, abs=1e-9)

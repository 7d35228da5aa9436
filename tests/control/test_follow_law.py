import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, strategies as st

from igate.config import ControlConfig
from igate.control.follow import FollowLaw, follow_command
from igate.control.inputs import ArbiterInputError, FaceTarget
from igate.perception.types import FaceDetection

LAW = FollowLaw.from_config(ControlConfig())
RHO = 0.075


def face(cx=0.5, cy=0.5, area=RHO):
    return FaceTarget(centre_x_norm=cx, centre_y_norm=cy, area_frac=area, t_s=0.0)


def test_on_target_is_zero():
    assert LAW.command(face()).is_zero


def test_sign_conventions():
    # Face right of centre -> yaw right (clockwise, positive).
    assert LAW.command(face(cx=0.7)).yaw > 0 and LAW.command(face(cx=0.3)).yaw < 0
    # Face above centre (y down in the image) -> climb.
    assert LAW.command(face(cy=0.3)).throttle > 0 and LAW.command(face(cy=0.7)).throttle < 0
    # Face too small (too far) -> pitch forward; too big -> back.
    assert LAW.command(face(area=0.03)).pitch > 0 and LAW.command(face(area=0.2)).pitch < 0
    # The law never rolls.
    assert LAW.command(face(cx=0.9, cy=0.1, area=0.01)).roll == 0


def test_gains_and_deadband():
    # 0.1 frame width * 120 rc/width = 12.
    assert LAW.command(face(cx=0.6)).yaw == 12
    assert LAW.command(face(cy=0.4)).throttle == 12
    # Under the 0.02 deadband: zero.
    assert LAW.command(face(cx=0.515, cy=0.485)).is_zero


def test_pitch_uses_relative_sqrt_area_error():
    # rho = rho*·0.9² -> relative sqrt error 0.1 -> 250·0.1 = 25.
    assert LAW.command(face(area=RHO * 0.81)).pitch == 25
    # Equal steps in sqrt-area give equal steps in pitch (linear in box side, not area).
    p = [replace(FollowLaw.from_config(ControlConfig()), max_rc=100).command(face(area=RHO * s * s)).pitch for s in (0.96, 0.92, 0.88)]
    assert p[1] - p[0] == p[2] - p[1] == 10


@given(st.floats(-0.5, 1.5), st.floats(-0.5, 1.5), st.floats(0.0, 1.0))
def test_every_axis_is_limited(cx, cy, area):
    c = LAW.command(face(cx, cy, area))
    assert max(abs(c.roll), abs(c.pitch), abs(c.throttle), abs(c.yaw)) <= 30


def test_from_detection_uses_centre_area_and_time():
    det = FaceDetection(box_norm=(0.6, 0.2, 0.2, 0.25), keypoints_norm=np.zeros((6, 2)), score=0.9,
                        seq=3, t_rx=12.5, image_w_px=960, image_h_px=720)
    f = FaceTarget.from_detection(det)
    assert (f.centre_x_norm, f.centre_y_norm) == pytest.approx((0.7, 0.325))
    assert f.area_frac == pytest.approx(0.05) and f.t_s == 12.5
    assert follow_command(f).yaw > 0


def test_bad_face_target_names_the_field():
    with pytest.raises(ArbiterInputError, match="FaceTarget.area_frac"):
        face(area=1.5)
    with pytest.raises(ArbiterInputError, match="FaceTarget.centre_x_norm"):
        face(cx=float("nan"))


def test_closed_loop_kinematics_converge():
    """Pinhole camera + the emulator's rc scale (1 m/s, 100 deg/s at |rc|=100) at 10 Hz.

    The operator stands still; the aircraft starts 2.5 m away, 20 deg off and 0.4 m low.
    The law must bring rho within ±15 % of rho* and the centre within 5 % of the frame,
    and keep it there for 3 s, within 20 s (the issue's emulator acceptance numbers).
    """
    hfov = math.radians(82.6)
    f_norm = 0.5 / math.tan(hfov / 2)  # focal length in frame widths
    aspect = 4 / 3
    face_side_m = 0.2  # gives rho* at ~0.94 m with this camera

    x, y, z, psi = 0.0, 0.0, 1.0, math.radians(20)  # aircraft; operator face at (2.5, 0, 1.4)
    fx, fy, fz = 2.5, 0.0, 1.4
    good_since = None
    for k in range(200):
        dx, dy, dz = fx - x, fy - y, fz - z
        fwd = dx * math.cos(psi) + dy * math.sin(psi)
        right = dx * math.sin(psi) - dy * math.cos(psi)
        cx = 0.5 + f_norm * right / fwd
        cy = 0.5 - f_norm * aspect * dz / fwd
        side_w = f_norm * face_side_m / fwd
        area = side_w * side_w * aspect
        if abs(area - RHO) <= 0.15 * RHO and abs(cx - 0.5) <= 0.05 and abs(cy - 0.5) <= 0.05:
            good_since = k if good_since is None else good_since
            if k - good_since >= 30:
                break
        else:
            good_since = None
        c = LAW.command(face(cx, cy, min(area, 1.0)))
        dt = 0.1
        psi -= math.radians(100 * c.yaw / 100) * dt  # clockwise seen from above = yaw right
        v_fwd, v_up = c.pitch / 100, c.throttle / 100
        x += v_fwd * math.cos(psi) * dt
        y += v_fwd * math.sin(psi) * dt
        z += v_up * dt
    else:
        pytest.fail(f"no 3 s window on target within 20 s (last cx={cx:.3f} cy={cy:.3f} rho={area:.4f})")
    assert k <= 200

"""Kinematic flight model: rc rates, response time constant, manoeuvre timing, battery."""

from __future__ import annotations

import math

import pytest

from igate.config import ControlConfig
from igate.emulator import flight as fl
from igate.emulator.flight import FlightModel, Phase


def hovering(t0: float = 100.0, **kw) -> FlightModel:
    m = FlightModel(t_s=t0, **kw)
    m.start_takeoff()
    done = m.step(t0 + 10.0)
    assert [x.kind for x in done] == ["takeoff"] and m.phase is Phase.HOVER
    return m


def test_rc_scale_matches_control_config():
    cc = ControlConfig()
    assert fl.RC_FULL_SCALE_M_S == cc.rc_full_scale_m_s
    assert fl.RC_FULL_SCALE_YAW_DEG_S == cc.rc_full_scale_yaw_deg_s


def test_takeoff_climbs_to_80cm_in_about_3s():
    m = FlightModel(t_s=0.0)
    m.start_takeoff()
    assert m.phase is Phase.TAKING_OFF and m.motors_on
    assert m.step(1.0) == [] and m.z_m == pytest.approx(0.0, abs=1e-9)  # motor spin-up
    assert m.step(2.0) == [] and m.z_m == pytest.approx(0.5, abs=1e-6)  # climbing at 0.5 m/s
    assert m.step(3.0) == [] and m.z_m == pytest.approx(0.8, abs=1e-6)  # settling
    done = m.step(3.2)
    assert [d.kind for d in done] == ["takeoff"] and m.phase is Phase.HOVER
    assert m.z_m == pytest.approx(fl.TAKEOFF_HEIGHT_M)


def test_yaw_rc_13_gives_13_deg_per_s():
    m = hovering()
    assert m.set_rc(0, 0, 0, 13)
    t = m.t_s
    m.step(t + 1.0)  # 10 yaw time constants: at rate
    y1 = m.yaw_deg
    m.step(t + 3.0)
    assert (m.yaw_deg - y1) / 2.0 == pytest.approx(13.0, rel=1e-3)
    assert m.x_m == pytest.approx(0.0) and m.y_m == pytest.approx(0.0)


def test_full_pitch_is_1_m_s_forward_with_first_order_response():
    m = hovering()
    m.set_rc(0, 100, 0, 0)
    t = m.t_s
    m.step(t + fl.VELOCITY_TAU_S)
    assert m.v_fwd == pytest.approx(1.0 - math.exp(-1.0), rel=1e-3)  # 63 % after one tau
    m.step(t + 3.0)
    assert m.v_fwd == pytest.approx(1.0, rel=1e-3)
    y2 = m.y_m
    m.step(t + 5.0)
    assert (m.y_m - y2) / 2.0 == pytest.approx(1.0, rel=1e-3)  # heading 0 = north = +y
    assert m.pitch_deg() == pytest.approx(-10.0, rel=1e-3)  # nose down going forward


def test_body_axes_follow_heading():
    m = hovering()
    m.yaw_deg = 90.0  # facing east
    m.set_rc(50, 0, 0, 0)  # right = south at heading 90
    m.step(m.t_s + 4.0)
    vx, vy, _ = m.world_velocity()
    assert vx == pytest.approx(0.0, abs=1e-6) and vy == pytest.approx(-0.5, rel=1e-3)


def test_rc_only_in_hover_and_clamped():
    m = FlightModel(t_s=0.0)
    assert not m.set_rc(0, 50, 0, 0)  # on the ground
    m = hovering()
    assert m.set_rc(0, 300, -300, 0) and m.rc == (0, 100, -100, 0)
    m.start_move("forward", 1.0, 0, 0)
    assert not m.set_rc(10, 10, 10, 10)


def test_throttle_down_never_lands():
    m = hovering()
    m.set_rc(0, 0, -100, 0)
    m.step(m.t_s + 10.0)
    assert m.z_m == pytest.approx(fl.MIN_FLYING_HEIGHT_M) and m.phase is Phase.HOVER


def test_move_timing_and_stop():
    m = hovering()
    m.speed_cm_s = 50.0
    t = m.t_s
    m.start_move("forward", 1.0, 0.0, 0.0)
    assert m.step(t + 2.0) == [] and m.y_m == pytest.approx(1.0, abs=1e-6)  # 1 m at 0.5 m/s
    assert [d.kind for d in m.step(t + 2.6)] == ["forward"]  # + 0.5 s settle
    m.start_rotate("cw", 90.0)
    m.step(m.t_s + 0.5)
    interrupted = m.stop()
    assert interrupted is not None and interrupted.kind == "cw"
    assert m.phase is Phase.HOVER and m.yaw_deg == pytest.approx(45.0, abs=1e-6)


def test_land_and_emergency():
    m = hovering()
    t = m.t_s
    m.start_land()
    assert [d.kind for d in m.step(t + 3.0)] == ["land"]
    assert m.phase is Phase.GROUND and m.z_m == 0.0 and not m.motors_on
    m = hovering()
    m.start_move("up", 0, 0, 2.0)
    assert m.emergency().kind == "up"
    assert m.phase is Phase.GROUND and m.z_m == 0.0


def test_battery_drains_with_motor_time_only():
    m = FlightModel(t_s=0.0, battery_pct=50.0)
    m.step(100.0)
    assert m.battery_pct == 50.0 and m.motor_time_s == 0.0
    m = hovering(t0=0.0, battery_pct=50.0)
    m.step(60.0)
    assert m.motor_time_s == pytest.approx(60.0)
    assert m.battery_pct == pytest.approx(50.0 - 60.0 * fl.BATTERY_DRAIN_PCT_PER_MOTOR_S)
    templ, temph = m.temperatures_c()
    assert fl.TEMP_START_C < templ < fl.TEMP_PLATEAU_C and temph == templ + 3


def test_attitude_and_accel_at_rest():
    m = FlightModel()
    assert m.accel_mg() == pytest.approx((0.0, 0.0, -1000.0))


@pytest.mark.parametrize("a,w", [(0, 0), (180, 180), (181, -179), (-180, 180), (540, 180), (-190, 170)])
def test_wrap(a, w):
    assert fl.wrap_deg(a) == pytest.approx(w)

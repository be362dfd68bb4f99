"""Autopilot command semantics (MAVLINK.md section 4): results, status texts, states."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mav

from autopilot_sim import Sim

from autopilot_bridge import arming
from autopilot_bridge.autopilot import (
    MAV_STATE_ACTIVE,
    MAV_STATE_BOOT,
    MAV_STATE_CRITICAL,
    MAV_STATE_STANDBY,
    Autopilot,
)
from autopilot_bridge.modes import ModeNumber
from autopilot_bridge.modes.yaw import YawRequest
from autopilot_bridge.parameters import ParameterStore
from flightsim.geodesy import CMAC
from flightsim.multirotor import Multirotor

Bench = Sim  # the in-process vehicle + autopilot (tests/autopilot_sim.py)


def test_result_and_severity_codes_match_mavlink() -> None:
    assert arming.MAV_RESULT_ACCEPTED == mav.MAV_RESULT_ACCEPTED
    assert arming.MAV_RESULT_DENIED == mav.MAV_RESULT_DENIED
    assert arming.MAV_RESULT_UNSUPPORTED == mav.MAV_RESULT_UNSUPPORTED
    assert arming.MAV_RESULT_FAILED == mav.MAV_RESULT_FAILED
    assert arming.SEVERITY_CRITICAL == mav.MAV_SEVERITY_CRITICAL
    assert arming.SEVERITY_INFO == mav.MAV_SEVERITY_INFO
    assert (MAV_STATE_BOOT, MAV_STATE_STANDBY, MAV_STATE_ACTIVE, MAV_STATE_CRITICAL) == (
        mav.MAV_STATE_BOOT, mav.MAV_STATE_STANDBY, mav.MAV_STATE_ACTIVE, mav.MAV_STATE_CRITICAL)
    names = {name.replace("_", ""): num for num, name in mavutil.mode_mapping_acm.items()}
    for n in ModeNumber:
        assert names[n.name.replace("_", "")] == int(n)


def test_boot_state_prearm_texts_then_arm_accepted_after_settle() -> None:
    b = Bench()
    ap = b.ap
    assert ap.mode == ModeNumber.STABILIZE and not ap.armed and ap.land_complete
    b.run(0.2)
    assert ap.system_status() == MAV_STATE_BOOT
    assert not ap.position_ok(b.t) and not ap.home_set
    texts = b.texts()
    assert texts and all(t.startswith("PreArm: ") for t in texts)
    out = ap.arm()
    assert out.result == mav.MAV_RESULT_FAILED and out.text.startswith("Arm: ")
    assert ap.request_mode(ModeNumber.GUIDED).accepted  # disarmed: any mode may be entered
    b.texts()
    assert not ap.arm(force=True).accepted  # mandatory: a position mode needs a position
    assert "Arm: Need Position Estimate" in b.texts()
    b.run(b.params["SIM_EKF_SETTLE"])
    assert ap.position_ok(b.t) and ap.home_set and ap.system_status() == MAV_STATE_STANDBY
    version = ap.home_version
    out = ap.arm()
    assert out.accepted and ap.armed and "Arming motors" in b.texts()
    assert ap.home_version == version + 1  # home reset at arming
    assert ap.arm().accepted  # already armed
    assert ap.disarm().accepted and "Disarming motors" in b.texts()  # landed: allowed
    assert ap.disarm().accepted  # already disarmed


def test_prearm_report_repeats_every_30_s() -> None:
    b = Bench(SIM_EKF_SETTLE=100)
    b.run(0.5)
    assert len(b.texts()) == 1
    b.run(29.0)
    assert b.texts() == []
    b.run(1.0)
    assert b.texts() == ["PreArm: AHRS: waiting for home"]
    b.run(30.0)
    assert b.texts() == ["PreArm: EKF3 still initialising"]


def test_not_armable_modes_and_throttle_check() -> None:
    b = Bench()
    b.run(6.0)
    for mode in (ModeNumber.LAND, ModeNumber.RTL, ModeNumber.BRAKE):
        assert b.ap.request_mode(mode).accepted
        b.texts()
        out = b.ap.arm(force=True)
        assert not out.accepted and out.text == f"Arm: {b.ap.mode_name} mode not armable"
    b.ap.request_mode(ModeNumber.STABILIZE)
    b.ap.set_rc([1500, 1500, 1500, 1500])
    assert b.ap.arm().text == "Arm: Throttle too high"
    b.ap.set_rc([0, 0, 1000, 0])
    assert b.ap.arm().accepted


def test_mode_changes() -> None:
    b = Bench()
    ap = b.ap
    assert ap.request_mode(ModeNumber.STABILIZE).accepted  # same mode
    out = ap.request_mode(8)
    assert out.result == mav.MAV_RESULT_FAILED and "No such mode 8" in b.texts()
    assert not ap.request_mode(ModeNumber.ACRO).accepted  # an ArduCopter mode not built here
    assert not ap.request_mode(1234).accepted
    ap.place((0.0, 0.0, 0.0), 0.0, airborne=False, reboot=True)
    b.run(0.5)
    ap.armed = True  # armed without a position (a test back door): position modes refuse
    out = ap.request_mode(ModeNumber.LOITER)
    assert out.text == "Mode change to LOITER failed: requires position"
    assert ap.mode == ModeNumber.STABILIZE
    assert "Mode change to LOITER failed: requires position" in b.texts()


def test_condition_yaw_and_change_speed_validation() -> None:
    b = Bench()
    b.ap.place((0.0, 0.0, -10.0), 0.0, airborne=True)
    assert b.ap.condition_yaw(90.0, 20.0, 1, 0).accepted
    assert not b.ap.condition_yaw(400.0, 20.0, 1, 0).accepted
    assert not b.ap.condition_yaw(90.0, 20.0, 1, 2).accepted
    assert not b.ap.condition_yaw(math.nan, 20.0, 1, 0).accepted
    b.run(6.0)
    assert math.degrees(b.vehicle.state.euler[2]) == pytest.approx(90.0, abs=3.0)
    assert b.ap.change_speed(1, 4.0).accepted and b.ap.pos.cfg.speed_xy == 4.0
    assert b.ap.change_speed(2, 1.0).accepted and b.ap.pos.cfg.speed_up == 1.0
    assert b.ap.change_speed(3, 0.5).accepted and b.ap.pos.cfg.speed_down == 0.5
    assert not b.ap.change_speed(1, 0.0).accepted
    b.ap.request_mode(ModeNumber.LOITER)
    assert not b.ap.change_speed(1, 4.0).accepted  # LOITER has no speed override


def test_guided_setpoints_validated_and_ignored_outside_guided() -> None:
    b = Bench()
    b.ap.place((0.0, 0.0, -10.0), 0.0, airborne=True)
    g = b.ap.guided
    assert b.ap.in_guided_mode()
    assert g.set_velaccel(np.array([1.0, 0.0, 0.0]), None, YawRequest())
    assert not g.set_velaccel(np.array([1e4, 0.0, 0.0]), None, YawRequest())
    assert not g.set_destination(np.array([math.inf, 0.0, 0.0]), YawRequest())
    assert not g.set_accel(np.array([0.0, 0.0, math.nan]), YawRequest())
    assert not g.set_velaccel(np.zeros(3), None, YawRequest("rate", rate_rads=math.nan))
    assert g.set_destination_posvelaccel(np.array([1.0, 0.0, -10.0]), np.zeros(3), np.zeros(3), YawRequest())
    pt = b.ap.position_target()
    assert pt is not None and pt.position_ned == (1.0, 0.0, -10.0)
    b.ap.request_mode(ModeNumber.LOITER)
    assert not b.ap.in_guided_mode() and b.ap.position_target() is None


def test_envelope_guard_never_outputs_non_finite() -> None:
    b = Bench()
    b.ap.place((0.0, 0.0, -10.0), 0.0, airborne=True)
    g = b.ap.guided
    rng = np.random.default_rng(3)
    for _ in range(40):
        choice = rng.integers(4)
        vec = rng.normal(0.0, 50.0, 3)
        if rng.random() < 0.3:
            vec[rng.integers(3)] = rng.choice([math.nan, math.inf, -math.inf, 1e300])
        yaw = YawRequest(rng.choice(["none", "angle", "rate", "angle_rate"]), float(rng.normal(0, 10)),
                         float(rng.normal(0, 10)), bool(rng.integers(2)))
        if choice == 0:
            g.set_velaccel(vec, rng.normal(0, 20, 3), yaw)
        elif choice == 1:
            g.set_destination(vec * 100, yaw)
        elif choice == 2:
            g.set_accel(vec, yaw)
        else:
            g.set_destination_posvelaccel(vec * 100, vec, vec, yaw)
        for _ in range(40):
            out = b.ap.update(b.t)
            assert out.shape == (4,) and np.all(np.isfinite(out)) and np.all((out >= 0) & (out <= 1))
            b.vehicle.step(out)
            b.t += b.vehicle.dt
    assert np.all(np.isfinite(b.vehicle.state.position_ned))


def test_place_and_clock_reset() -> None:
    b = Bench()
    b.run(7.0)
    b.ap.place((3.0, 4.0, -8.0), 1.0, airborne=True)
    assert b.ap.armed and b.ap.mode == ModeNumber.GUIDED and b.ap.home_set and not b.ap.land_complete
    b.t = 0.0  # the world restarts its clock
    b.run(3.0)
    s = b.vehicle.state
    assert np.linalg.norm(s.position_ned - np.array([3.0, 4.0, -8.0])) < 0.15
    assert s.yaw == pytest.approx(1.0, abs=0.02)
    assert b.ap.system_status() == MAV_STATE_ACTIVE
    b.ap.place((0.0, 0.0, 0.0), 0.0, airborne=False)
    assert not b.ap.armed and b.ap.mode == ModeNumber.STABILIZE and b.ap.land_complete
    b.run(1.0)
    assert list(b.ap.update(b.t)) == [0.0, 0.0, 0.0, 0.0]


def test_parameter_changes_take_effect() -> None:
    b = Bench()
    b.ap.place((0.0, 0.0, -10.0), 0.0, airborne=True)
    b.params.set("ANGLE_MAX", 1500, persist=False)
    b.params.set("WPNAV_ACCEL", 100, persist=False)
    b.run(0.1)
    assert b.ap.pos.cfg.angle_max == pytest.approx(math.radians(15.0))
    assert b.ap.pos.cfg.accel_xy == pytest.approx(1.0)
    b.params.set("GUID_TIMEOUT", 1.0, persist=False)
    b.run(0.1)
    assert b.ap.guided.timeout_s == 1.0


def test_battery_telemetry_drains_slowly() -> None:
    b = Bench()
    b.ap.place((0.0, 0.0, -10.0), 0.0, airborne=True)
    v0 = b.ap.battery_voltage()
    b.run(5.0)
    assert 12.0 < b.ap.battery_voltage() < v0 + 1e-9
    assert 5.0 < b.ap.battery_current() < 20.0
    assert b.ap.battery_remaining() == 99 or b.ap.battery_remaining() == 100
    assert 30 < b.ap.throttle_pct() < 70
    assert not b.ap.failsafe_active()


def test_crash_check_disarms_after_2_s_of_large_error_without_motion() -> None:
    b = Bench()
    b.ap.place((0.0, 0.0, -10.0), 0.0, airborne=True)
    b.run(0.5)
    ap = b.ap
    ap.nav.cos_tilt = math.cos(math.radians(60.0))  # lying on its side ...
    ap.att.angle_error = math.radians(50.0)  # ... far from the level target
    for _ in range(19):
        ap.failsafe._crash_check(0.1)
    assert ap.armed
    ap.failsafe._crash_check(0.1)
    assert not ap.armed
    assert any(text.startswith("Crash: Disarming") for _, text in ap.pop_statustexts())


def test_autopilots_of_old_episodes_are_not_kept_alive_by_the_store() -> None:
    import gc
    import weakref

    params = ParameterStore()
    ap = Autopilot(Multirotor(), params, CMAC, "old")
    ref = weakref.ref(ap)
    del ap
    gc.collect()
    assert ref() is None
    params.set("WPNAV_SPEED", 500, persist=False)  # a dead listener is harmless

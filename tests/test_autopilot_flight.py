"""The autopilot flying the real JSBSim Iris (flightsim.Multirotor): MAVLINK.md's observed figures.

Each test simulates at full speed (no pacing). Reference: ArduCopter SITL as measured in MAVLINK.md
("Observed on a real ArduCopter SITL"); tolerances allow for the different airframe model.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot_sim import NO_YAW, Sim

from autopilot_bridge.autopilot import LANDED_IN_AIR, LANDED_ON_GROUND, LANDED_TAKEOFF, Autopilot
from autopilot_bridge.modes import ModeNumber
from autopilot_bridge.modes.yaw import YawRequest


def test_takeoff_to_10m_timing_without_overshoot() -> None:
    sim = Sim()
    sim.arm_guided()
    home_down = sim.ap.home_ned[2]
    assert sim.ap.user_takeoff(10.0).accepted
    t0 = sim.t
    assert sim.ap.takeoff_running and sim.ap.landed_state() == LANDED_ON_GROUND
    alts: list[tuple[float, float, float]] = []
    sim.run(15.0, lambda: alts.append((sim.t - t0, -(sim.s.position_ned[2] - home_down),
                                       -sim.s.velocity_ned[2])))
    a = np.array(alts)
    t95 = a[np.argmax(a[:, 1] >= 9.5), 0]
    assert 7.0 < t95 < 10.0  # real SITL: 8.5 s to 9.5 m
    assert a[:, 2].max() < 2.5 * 1.1  # WPNAV_SPEED_UP
    assert a[:, 1].max() < 10.0 + 0.1  # "no overshoot" (a few cm here)
    assert a[-1, 1] == pytest.approx(10.0, abs=0.03)
    assert sim.ap.mode == ModeNumber.GUIDED and sim.ap.armed and not sim.ap.land_complete
    assert not sim.ap.takeoff_running and sim.ap.landed_state() == LANDED_IN_AIR
    assert abs(sim.s.position_ned[0]) < 0.05 and abs(sim.s.position_ned[1]) < 0.05


def test_velocity_step_reaches_90_percent_holds_altitude_and_faces_travel() -> None:
    sim = Sim()
    sim.hover()
    alt0 = -sim.s.position_ned[2]
    log: list[tuple[float, float, float, float]] = []
    t0 = sim.t
    sim.send_vel((0.0, 2.0, 0.0), 6.0, each=lambda: log.append(
        (sim.t - t0, sim.s.velocity_ned[1], -sim.s.position_ned[2] - alt0, sim.s.euler[2])))
    a = np.array(log)
    t90 = a[np.argmax(a[:, 1] >= 1.8), 0]
    assert 1.0 < t90 < 2.0  # real: ~1.45 s
    assert a[:, 1].max() < 2.1
    assert np.abs(a[-200:, 1] - 2.0).max() < 0.03  # steady 2.00
    assert np.abs(a[:, 2]).max() < 0.05  # altitude held within a few cm
    assert a[-1, 3] == pytest.approx(math.pi / 2, abs=math.radians(3))  # nose east, along travel


def test_yaw_rate_30_dps_is_achieved_while_flying_forward() -> None:
    sim = Sim()
    sim.hover()
    rates: list[float] = []
    yaw = YawRequest("rate", rate_rads=math.radians(30.0))
    sim.send_vel((0.0, 0.0, 0.0), 2.0, yaw)
    sim.send_vel((0.0, 0.0, 0.0), 3.0, yaw, each=lambda: rates.append(sim.s.body_rates[2]))
    assert math.degrees(float(np.mean(rates))) == pytest.approx(30.0, abs=1.5)


def test_guided_timeout_decelerates_and_holds_still_guided() -> None:
    sim = Sim()
    sim.hover()
    sim.send_vel((2.0, 0.0, 0.0), 4.0)
    last = sim.t - 0.25  # the last setpoint's time
    timeout = sim.params["GUID_TIMEOUT"]
    sim.run(last + timeout - sim.t)
    assert sim.speed() == pytest.approx(2.0, abs=0.05)  # not before the timeout
    t_out = sim.t
    sim.run(4.0, until=lambda: sim.speed() < 0.1)
    assert sim.t - t_out < 2.5  # real: falls after ~0.4 s, below 0.1 m/s ~1.3 s later
    sim.run(3.0)
    assert sim.speed() < 0.05
    assert sim.ap.mode == ModeNumber.GUIDED and sim.ap.armed and not sim.ap.land_complete
    pos = sim.s.position_ned.copy()
    sim.run(3.0)
    assert np.linalg.norm(sim.s.position_ned - pos) < 0.1  # holding


def test_stop_and_hold_and_bad_setpoint_stop_from_2mps() -> None:
    sim = Sim()
    sim.hover()
    sim.send_vel((2.0, 0.0, 0.0), 4.0)
    sim.ap.guided.stop_and_hold()
    t0 = sim.t
    sim.run(4.0, until=lambda: sim.speed() < 0.1)
    assert sim.t - t0 < 2.5  # real: below 0.1 m/s in ~1.5 s
    sim.send_vel((2.0, 0.0, 0.0), 4.0)
    assert sim.ap.guided.set_velaccel(np.array([math.nan, 0.0, 0.0]), None, NO_YAW) is False
    t0 = sim.t
    sim.run(4.0, until=lambda: sim.speed() < 0.1)
    assert sim.t - t0 < 2.5 and sim.ap.mode == ModeNumber.GUIDED


def test_position_target_travels_at_most_wpnav_speed() -> None:
    sim = Sim(WPNAV_SPEED=500)
    sim.hover()
    top = []
    sim.ap.guided.set_destination(np.array([30.0, 0.0, -12.0]), NO_YAW)
    sim.run(14.0, lambda: top.append(sim.speed()))
    assert max(top) < 5.0 * 1.05
    assert np.linalg.norm(sim.s.position_ned - np.array([30.0, 0.0, -12.0])) < 0.2
    assert sim.ap.position_target().type_mask & 0x8  # velocity ignored: a position target


def test_in_flight_disarm_refused_unless_forced() -> None:
    sim = Sim()
    sim.hover()
    assert not sim.ap.disarm().accepted and sim.ap.armed
    assert sim.ap.disarm(force=True).accepted and not sim.ap.armed
    sim.run(0.1)
    assert list(sim.ap.update(sim.t)) == [0.0, 0.0, 0.0, 0.0]


def test_land_descends_at_land_speed_touches_down_and_disarms() -> None:
    sim = Sim()
    sim.hover(alt=6.0)
    assert sim.ap.request_mode(ModeNumber.LAND).accepted
    climbs: list[float] = []
    touchdown: list[float] = []

    def each() -> None:
        climbs.append(-sim.s.velocity_ned[2])
        if not touchdown and sim.s.on_ground:
            touchdown.append(sim.t)
    sim.run(25.0, each, until=lambda: not sim.ap.armed)
    assert not sim.ap.armed and sim.ap.land_complete
    assert min(climbs) == pytest.approx(-0.5, abs=0.08)  # LAND_SPEED below LAND_ALT_LOW
    assert 1.0 < sim.t - touchdown[0] < 4.5  # real: disarms ~2.5 s after touchdown
    assert sim.ap.landed_state() == LANDED_ON_GROUND


def test_arm_without_takeoff_auto_disarms_after_disarm_delay() -> None:
    sim = Sim()
    sim.arm_guided()
    t0 = sim.t
    sim.ap.guided.set_velaccel(np.array([1.0, 0.0, -1.0]), None, NO_YAW)  # never takes off
    sim.run(12.0, until=lambda: not sim.ap.armed)
    assert not sim.ap.armed
    assert sim.t - t0 == pytest.approx(sim.params["DISARM_DELAY"], abs=0.1)
    assert sim.s.on_ground and -sim.s.position_ned[2] < 0.2
    assert ("Disarming motors" in [text for _, text in sim.ap.pop_statustexts()])


def test_velocity_command_during_takeoff_before_liftoff_stays_on_ground() -> None:
    sim = Sim()
    sim.arm_guided()
    assert sim.ap.user_takeoff(10.0).accepted
    sim.run(0.2)  # still spooling
    sim.ap.guided.set_velaccel(np.array([0.0, 0.0, -1.0]), None, NO_YAW)
    sim.run(3.0)
    assert sim.ap.land_complete and -sim.s.position_ned[2] < 0.2 and not sim.ap.takeoff_running


def test_takeoff_refusals() -> None:
    sim = Sim()
    sim.run(6.0)
    sim.ap.request_mode(ModeNumber.GUIDED)
    assert not sim.ap.user_takeoff(10.0).accepted  # disarmed
    sim.ap.arm()
    assert not sim.ap.user_takeoff(-1.0).accepted  # not above the current altitude
    assert sim.ap.user_takeoff(5.0).accepted
    assert sim.ap.landed_state() in (LANDED_ON_GROUND, LANDED_TAKEOFF)
    sim.run(8.0)
    assert not sim.ap.user_takeoff(10.0).accepted  # already flying


def test_brake_and_loiter_hold_position() -> None:
    sim = Sim()
    sim.hover()
    sim.send_vel((3.0, 0.0, 0.0), 3.0)
    assert sim.ap.request_mode(ModeNumber.BRAKE).accepted
    # BRAKE shapes with 7.5 m/s^2 but PSC_JERK_XY 5 m/s^3: an exponential stop (tau = a/j = 1.5 s)
    sim.run(1.0)
    assert sim.speed() < 2.0
    sim.run(5.0)
    assert sim.speed() < 0.1
    assert not sim.ap.in_guided_mode()
    assert sim.ap.request_mode(ModeNumber.LOITER).accepted
    pos = sim.s.position_ned.copy()
    sim.run(5.0)
    assert np.linalg.norm(sim.s.position_ned - pos) < 0.3


@pytest.mark.slow
def test_rtl_climbs_returns_and_lands_at_home() -> None:
    sim = Sim(RTL_LOIT_TIME=1000)
    sim.arm_guided()
    sim.ap.user_takeoff(5.0)
    sim.run(9.0)
    sim.ap.guided.set_destination(np.array([20.0, 10.0, -5.0]), NO_YAW)
    sim.run(12.0)
    assert sim.ap.request_mode(ModeNumber.RTL).accepted
    peak = []
    sim.run(60.0, lambda: peak.append(-sim.s.position_ned[2]), until=lambda: not sim.ap.armed)
    assert max(peak) > 14.0  # RTL_ALT 15 m
    assert not sim.ap.armed and np.linalg.norm(sim.s.position_ned[:2]) < 0.5


def test_gcs_failsafe_returns_to_launch_when_enabled() -> None:
    sim = Sim(FS_GCS_ENABLE=1)
    sim.arm_guided()
    sim.ap.gcs_heartbeat(sim.t)
    sim.ap.user_takeoff(5.0)
    sim.run(10.0)
    assert sim.ap.mode == ModeNumber.RTL and sim.ap.failsafe_active()
    assert any("GCS Failsafe" in text for _, text in sim.ap.pop_statustexts())


def test_body_frame_forward_with_yaw_rate_course_trails_heading() -> None:
    """A client re-rotating 'forward 2 m/s' by the current yaw at 10 Hz, yaw rate 30 deg/s."""
    sim = Sim()
    sim.hover()
    rates, trail = [], []
    for k in range(100):
        y = sim.s.yaw
        sim.ap.guided.set_velaccel(np.array([2.0 * math.cos(y), 2.0 * math.sin(y), 0.0]), None,
                                   YawRequest("rate", rate_rads=math.radians(30.0)))
        sim.run(0.1)
        if k > 50:
            v = sim.s.velocity_ned
            rates.append(math.degrees(sim.s.body_rates[2]))
            trail.append(math.degrees((math.atan2(v[1], v[0]) - sim.s.yaw + math.pi) % (2 * math.pi) - math.pi))
    assert float(np.mean(rates)) == pytest.approx(30.0, abs=1.5)
    assert float(np.mean(trail)) == pytest.approx(-18.0, abs=6.0)  # real: course trails by ~18 deg


def test_stabilize_with_throttle_low_idles_even_in_flight_and_mid_stick_hovers() -> None:
    sim = Sim()
    sim.hover()
    sim.ap.set_rc([1500, 1500, 1500, 1500])
    assert sim.ap.request_mode(ModeNumber.STABILIZE).accepted
    sim.run(3.0)
    assert abs(sim.s.velocity_ned[2]) < 0.5 and np.degrees(np.abs(sim.s.euler[:2])).max() < 1.0
    sim.ap.set_rc([1500, 1500, 1000, 1500])  # the SITL default: stick down
    sim.run(4.0)
    assert sim.s.on_ground and sim.ap.armed  # fell: motors at ground idle
    sim.run(13.0, until=lambda: not sim.ap.armed)
    assert not sim.ap.armed  # landed at idle: auto-disarm


def test_loiter_takeoff_and_hold() -> None:
    sim = Sim()
    sim.run(6.0)
    assert sim.ap.request_mode(ModeNumber.LOITER).accepted and sim.ap.arm().accepted
    assert sim.ap.user_takeoff(5.0).accepted
    sim.run(9.0)
    assert sim.ap.alt_above_home() == pytest.approx(5.0, abs=0.1)
    assert not sim.ap.takeoff_running and not sim.ap.land_complete


def test_battery_low_failsafe_lands_when_configured() -> None:
    sim = Sim(BATT_LOW_VOLT=12.55, BATT_FS_LOW_ACT=1)
    sim.hover(alt=4.0)
    sim.run(11.0)
    assert sim.ap.failsafe_active() and sim.ap.mode == ModeNumber.LAND
    assert any(text.startswith("Battery 1 is low") for _, text in sim.ap.pop_statustexts())


def test_velocity_targets_are_not_clipped_to_wpnav_speed() -> None:
    sim = Sim(WPNAV_SPEED=500)
    sim.hover(alt=20.0)
    sim.send_vel((8.0, 0.0, 0.0), 8.0)
    assert sim.speed() == pytest.approx(8.0, abs=0.2)  # WPNAV_SPEED 5 m/s limits positions only
    assert math.degrees(abs(sim.s.euler[1])) < 30.0 + 1.0  # ANGLE_MAX


def test_attitude_target_with_raw_thrust_descends_then_timeout_levels_and_holds_altitude() -> None:
    from autopilot_bridge.modes.guided_angle import AngleTarget

    sim = Sim()
    sim.hover(20.0)
    assert sim.ap.mode == ModeNumber.GUIDED and sim.ap.armed
    level = (0.0, 0.0, float(sim.s.euler[2]))
    for _ in range(8):  # 2 s of a low collective (GUID_OPTIONS bit 3): it sinks
        sim.ap.guided.set_angle(AngleTarget(level, thrust=0.15, use_thrust=True))
        sim.run(0.25)
    assert sim.s.velocity_ned[2] > 1.0
    # a body-rate target (attitude None) rolls, but never past ANGLE_MAX (30 deg)
    for _ in range(12):
        sim.ap.guided.set_angle(AngleTarget(None, (1.0, 0.0, 0.0), climb=0.0))
        sim.run(0.25)
    assert math.radians(25) < sim.s.euler[0] < math.radians(32)
    # silence: after GUID_TIMEOUT it levels and holds its height with the climb-rate controller
    sim.run(3.5)
    z0 = sim.s.position_ned[2]
    sim.run(3.0)
    assert abs(sim.s.euler[0]) < math.radians(2) and abs(sim.s.euler[1]) < math.radians(2)
    assert abs(sim.s.position_ned[2] - z0) < 0.5 and abs(sim.s.velocity_ned[2]) < 0.3


def test_auto_skips_bad_and_unknown_items_and_lands_at_the_end() -> None:
    from autopilot_bridge.mission_items import MissionCommand as C

    sim = Sim()
    sim.arm_guided()
    nan, inf = math.nan, math.inf
    sim.ap.set_mission([
        C(0, 16, 0),  # home: never flown
        C(1, 22, 3, alt_m=nan),  # takeoff to NaN: skipped
        C(2, 22, 3, alt_m=6.0),
        C(3, 16, 3, lat_deg=1e9, lon_deg=0.5, alt_m=6.0),  # impossible latitude: skipped
        C(4, 999, 3),  # not a command AUTO knows: skipped
        C(5, 178, 3, param2=inf),  # DO_CHANGE_SPEED to inf: ignored
        C(6, 16, 99, lat_deg=-35.3, lon_deg=149.1, alt_m=6.0),  # unknown frame: skipped
        C(7, 16, 3, alt_m=1e30),  # here, at an absurd height: skipped
        C(8, 19, 3, param1=nan),  # LOITER_TIME here for NaN s: no hold
        C(9, 21, 3),  # LAND here
    ])
    assert sim.ap.request_mode(ModeNumber.AUTO).accepted
    sim.run(60.0, until=lambda: not sim.ap.armed)
    assert not sim.ap.armed and sim.ap.land_complete
    texts = [t for _, t in sim.ap.pop_statustexts()]
    assert sum("Skipping" in t for t in texts) == 5, texts
    assert "Reached command #2" in texts and "Reached command #9" in texts
    assert np.all(np.isfinite(sim.s.position_ned)) and abs(sim.s.position_ned[0]) < 1.0
    assert sim.ap.mission_status() == (9, 9, 5, 1)  # seq 9 of 9, COMPLETE, in AUTO
    # a completed mission starts over from item 1 when AUTO is entered again (AP_Mission::resume)
    assert sim.ap.request_mode(ModeNumber.GUIDED).accepted and sim.ap.arm().accepted
    assert sim.ap.request_mode(ModeNumber.AUTO).accepted
    assert sim.ap.mission_current == 2  # item 1 (NaN takeoff) skipped again, takeoff 2 running


def test_auto_do_jump_repeats_a_leg_then_carries_on() -> None:
    from autopilot_bridge.mission_items import MissionCommand as C
    from flightsim.geodesy import CMAC, ned_to_geodetic

    def at(seq: int, north: float) -> C:
        lat, lon, _ = ned_to_geodetic(CMAC, north, 0.0, 0.0)
        return C(seq, 16, 3, lat_deg=lat, lon_deg=lon, alt_m=5.0)

    sim = Sim()
    sim.arm_guided()
    spline = at(3, 0.0)
    spline = C(3, 82, 3, lat_deg=spline.lat_deg, lon_deg=spline.lon_deg, alt_m=5.0)  # flown straight
    sim.ap.set_mission([C(0, 16, 0), C(1, 22, 3, alt_m=5.0), at(2, 6.0), spline,
                        C(4, 177, 0, param1=2, param2=2),  # back to item 2, twice
                        C(5, 177, 0, param1=5, param2=-1),  # a jump to itself for ever: must not hang
                        C(6, 21, 3)])
    assert sim.ap.request_mode(ModeNumber.AUTO).accepted
    auto = sim.ap.auto
    sim.run(120.0, until=lambda: auto.complete)
    texts = [t for _, t in sim.ap.pop_statustexts()]
    assert [t for t in texts if "Jump" in t][:2] == ["Mission: 4 Jump 1/2", "Mission: 4 Jump 2/2"]
    assert texts.count("Reached command #2") == 3 and texts.count("Reached command #3") == 3
    assert texts.count("Mission: 3 SplineWP") == 3
    # the endless self-jump ends the mission (AP_Mission finds no next command): it holds in the air
    assert "Mission: jump loop without a navigation command" in texts
    assert "Mission: 6 Land" not in texts
    sim.run(3.0)
    assert sim.ap.armed and sim.ap.mode == ModeNumber.AUTO and sim.speed() < 0.3
    assert sim.s.position_ned[2] == pytest.approx(-5.0, abs=0.5)


def test_auto_do_change_speed_sets_the_horizontal_or_the_climb_speed() -> None:
    from autopilot_bridge.mission_items import MissionCommand as C
    from flightsim.geodesy import CMAC, ned_to_geodetic

    lat, lon, _ = ned_to_geodetic(CMAC, 60.0, 0.0, 0.0)
    sim = Sim()
    sim.hover(10.0)
    sim.ap.set_mission([C(0, 16, 0), C(1, 178, 0, param1=1, param2=3.0), C(2, 178, 0, param1=2, param2=1.0),
                        C(3, 16, 3, lat_deg=lat, lon_deg=lon, alt_m=10.0),  # 60 m level leg
                        C(4, 16, 3, lat_deg=lat, lon_deg=lon, alt_m=20.0)])  # then straight up 10 m
    assert sim.ap.request_mode(ModeNumber.AUTO).accepted
    top_speed = top_climb = 0.0
    for _ in range(80):
        sim.run(0.5)
        top_speed = max(top_speed, sim.speed())
        top_climb = max(top_climb, -float(sim.s.velocity_ned[2]))
    assert 2.7 < top_speed < 3.3  # 3 m/s instead of WPNAV_SPEED 10 m/s
    assert 0.8 < top_climb < 1.2  # 1 m/s instead of WPNAV_SPEED_UP 2.5 m/s

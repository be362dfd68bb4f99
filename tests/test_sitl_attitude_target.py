"""SET_ATTITUDE_TARGET in GUIDED (MAVLINK.md section 5, ArduCopter's angle sub-mode) through a
lockstep ``chase sitl`` and a real pymavlink client over UDP: attitude with thrust 0.5 holds the
altitude, thrust above 0.5 climbs at up to WPNAV_SPEED_UP, body rates alone turn the vehicle, bad
messages stop and hold, GUID_TIMEOUT levels it, and a landed armed copter lifts off on a climb.
"""

from __future__ import annotations

import math
import os

import pytest

os.environ["MAVLINK20"] = "1"
from autopilot_bridge.mavlink.dialect import mavlink  # noqa: E402
from autopilot_bridge.mavlink.view import euler_to_quaternion  # noqa: E402
from test_sitl_guided import GUIDED, arm_when_ready, last, of, speed, takeoff, want  # noqa: E402

M = mavlink
GUIDED_NOGPS = 20
ATTITUDE_ONLY = 0x07  # body rates ignored: the quaternion and the thrust
RATES_ONLY = 0x80  # attitude ignored: body rates and the thrust


def quat(roll: float, pitch: float, yaw: float) -> list[float]:
    return euler_to_quaternion((roll, pitch, yaw))


def send(h, seconds: float, mask: int, q=(1.0, 0.0, 0.0, 0.0), rates=(0.0, 0.0, 0.0), thrust: float = 0.5):
    """Re-send at 10 Hz (well inside GUID_TIMEOUT) for ``seconds`` of simulated time."""
    out = []
    for _ in range(max(1, int(seconds * 10))):
        h.mav.mav.set_attitude_target_send(0, 1, 1, mask, list(q), *rates, thrust)
        out += h.advance(100)
    return out


def wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


@pytest.mark.slow
def test_attitude_target_leans_holds_altitude_climbs_turns_and_times_out(sitl) -> None:
    h = sitl
    want(h, 20.0)
    takeoff(h, 10.0)
    # ATTITUDE_TARGET is sent on request only, as ArduCopter's send_attitude_target
    ack = h.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE_TARGET, 1e5)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    h.advance(2000)
    yaw0 = last(h.log, "ATTITUDE").yaw
    # 10 deg nose down at the current heading, thrust 0.5: leans, speeds up forward, keeps 10 m.
    msgs = send(h, 4.0, ATTITUDE_ONLY, quat(0.0, math.radians(-10), yaw0))
    att, lp = last(msgs, "ATTITUDE"), last(msgs, "LOCAL_POSITION_NED")
    target = last(msgs, "ATTITUDE_TARGET")
    w, x, y, z = target.q
    assert math.asin(2 * (w * y - z * x)) == pytest.approx(math.radians(-10), abs=math.radians(0.5))
    assert target.type_mask == 0 and 0.2 < target.thrust < 0.8
    assert att.pitch == pytest.approx(math.radians(-10), abs=math.radians(2))
    assert abs(att.roll) < math.radians(2) and abs(wrap(att.yaw - yaw0)) < math.radians(3)
    assert speed(lp) > 3.0  # no velocity controller: the lean keeps accelerating it
    forward = lp.vx * math.cos(yaw0) + lp.vy * math.sin(yaw0)
    assert forward > 3.0
    assert lp.z == pytest.approx(-10.0, abs=1.0)
    hb = last(msgs, "HEARTBEAT")
    assert hb.custom_mode == GUIDED and hb.base_mode & 128
    # ArduCopter has no local target in angle mode: no POSITION_TARGET_LOCAL_NED while in it
    assert not of(msgs[len(msgs) // 2:], "POSITION_TARGET_LOCAL_NED")
    # Level, thrust 0.75: climbs at (0.75 - 0.5) * 2 * WPNAV_SPEED_UP (2.5 m/s) = 1.25 m/s.
    msgs = send(h, 5.0, ATTITUDE_ONLY, quat(0.0, 0.0, yaw0), thrust=0.75)
    climb = [-m.vz for m in of(msgs, "LOCAL_POSITION_NED")[-20:]]
    assert sum(climb) / len(climb) == pytest.approx(1.25, abs=0.15)
    # Attitude ignored, body yaw rate 0.5 rad/s: turns at that rate, thrust 0.5 holds the height.
    z0 = last(msgs, "LOCAL_POSITION_NED").z
    msgs = send(h, 4.0, RATES_ONLY, rates=(0.0, 0.0, 0.5))
    rate = [a.yawspeed for a in of(msgs, "ATTITUDE")[-30:]]
    assert sum(rate) / len(rate) == pytest.approx(0.5, abs=0.05)
    assert last(msgs, "LOCAL_POSITION_NED").z == pytest.approx(z0, abs=1.0)
    # Lean again, then go silent: after GUID_TIMEOUT (3 s) it levels and holds altitude, still GUIDED.
    yaw1 = last(msgs, "ATTITUDE").yaw
    msgs = send(h, 2.0, ATTITUDE_ONLY, quat(math.radians(8), 0.0, yaw1))
    assert last(msgs, "ATTITUDE").roll == pytest.approx(math.radians(8), abs=math.radians(2))
    msgs = h.advance(2000)
    assert last(msgs, "ATTITUDE").roll == pytest.approx(math.radians(8), abs=math.radians(2))  # not yet
    z1 = last(msgs, "LOCAL_POSITION_NED").z
    msgs = h.advance(3000)
    att = last(msgs, "ATTITUDE")
    assert abs(att.roll) < math.radians(1.5) and abs(att.pitch) < math.radians(1.5)
    assert last(msgs, "LOCAL_POSITION_NED").z == pytest.approx(z1, abs=1.0)
    assert last(msgs, "HEARTBEAT").custom_mode == GUIDED


@pytest.mark.slow
def test_bad_attitude_targets_stop_and_hold_and_outside_guided_are_ignored(sitl) -> None:
    h = sitl
    want(h, 20.0)
    takeoff(h, 10.0)
    yaw0 = last(h.log, "ATTITUDE").yaw
    lean = quat(0.0, math.radians(-10), yaw0)
    bad = {
        "not unit length": dict(mask=ATTITUDE_ONLY, q=[0.9, 0.0, -0.08, 0.0]),
        "NaN quaternion": dict(mask=ATTITUDE_ONLY, q=[float("nan"), 0.0, 0.0, 0.0]),
        "thrust ignored": dict(mask=ATTITUDE_ONLY | 0x40, q=lean),
        "some rates only": dict(mask=0x03, q=lean),
        "NaN body rate": dict(mask=0x00, q=lean, rates=(0.0, float("nan"), 0.0)),
    }
    for what, kw in bad.items():
        send(h, 3.0, ATTITUDE_ONLY, lean)
        assert speed(last(h.log, "LOCAL_POSITION_NED")) > 1.5, what
        msgs = send(h, 0.1, kw["mask"], kw["q"], kw.get("rates", (0.0, 0.0, 0.0)))
        msgs += h.advance(4000)
        # stopped: the velocity controller brakes to a hold (an accepted target would still lean)
        assert speed(last(msgs, "LOCAL_POSITION_NED")) < 0.2, what
        assert abs(last(msgs, "ATTITUDE").pitch) < math.radians(2), what
        assert last(msgs, "HEARTBEAT").custom_mode == GUIDED, what
    # Outside GUIDED (LOITER) the message is silently ignored.
    assert h.command(M.MAV_CMD_NAV_LOITER_UNLIM).result == M.MAV_RESULT_ACCEPTED
    msgs = send(h, 2.0, ATTITUDE_ONLY, lean)
    assert abs(last(msgs, "ATTITUDE").pitch) < math.radians(2)
    assert speed(last(msgs, "LOCAL_POSITION_NED")) < 0.3


@pytest.mark.slow
def test_landed_and_armed_a_climbing_attitude_target_takes_off(sitl) -> None:
    h = sitl
    want(h, 20.0)
    assert h.command(M.MAV_CMD_DO_SET_MODE, 1, GUIDED).result == M.MAV_RESULT_ACCEPTED
    arm_when_ready(h)
    yaw0 = last(h.log, "ATTITUDE").yaw
    # thrust 0.5 (hold) on the ground stays on the ground
    msgs = send(h, 2.0, ATTITUDE_ONLY, quat(0.0, 0.0, yaw0), thrust=0.5)
    assert abs(last(msgs, "LOCAL_POSITION_NED").z) < 0.3
    # thrust 1.0 climbs at WPNAV_SPEED_UP from the ground (a velocity target never takes off)
    msgs = send(h, 6.0, ATTITUDE_ONLY, quat(0.0, 0.0, yaw0), thrust=1.0)
    lp = last(msgs, "LOCAL_POSITION_NED")
    assert -lp.z > 5.0 and -lp.vz == pytest.approx(2.5, abs=0.3)
    ext = last(msgs, "EXTENDED_SYS_STATE") if of(msgs, "EXTENDED_SYS_STATE") else None
    if ext is not None:
        assert ext.landed_state == M.MAV_LANDED_STATE_IN_AIR


@pytest.mark.slow
def test_guided_nogps_arms_lifts_off_on_thrust_and_flies_attitude(sitl) -> None:
    # DroneKit's set_attitude example: GUIDED_NOGPS, arm, SET_ATTITUDE_TARGET with thrust > 0.5.
    h = sitl
    want(h, 20.0)
    assert h.command(M.MAV_CMD_DO_SET_MODE, 1, GUIDED_NOGPS).result == M.MAV_RESULT_ACCEPTED
    assert last(h.advance(1500), "HEARTBEAT").custom_mode == GUIDED_NOGPS
    arm_when_ready(h)
    yaw0 = last(h.log, "ATTITUDE").yaw
    msgs = send(h, 5.0, ATTITUDE_ONLY, quat(0.0, 0.0, yaw0), thrust=0.8)
    lp = last(msgs, "LOCAL_POSITION_NED")
    assert -lp.z > 4.0 and -lp.vz == pytest.approx(1.5, abs=0.25)  # (0.8 - 0.5) * 2 * 2.5 m/s
    msgs = send(h, 3.0, ATTITUDE_ONLY, quat(math.radians(-6), 0.0, yaw0))
    att, lp = last(msgs, "ATTITUDE"), last(msgs, "LOCAL_POSITION_NED")
    assert att.roll == pytest.approx(math.radians(-6), abs=math.radians(1.5))
    left = -lp.vx * math.sin(yaw0) + lp.vy * math.cos(yaw0)  # body-right component
    assert left < -1.0  # rolled left: moving left
    # a velocity target does nothing in GUIDED_NOGPS; a bad attitude message leaves the last target on
    for _ in range(10):
        h.mav.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0xDC7, 0, 0, 0, 0, 0, 0,
                                                     0, 0, 0, 0, 0)
        h.mav.mav.set_attitude_target_send(0, 1, 1, ATTITUDE_ONLY, [0.9, 0, 0, 0], 0, 0, 0, 0.5)
        msgs = h.advance(100)
    assert last(msgs, "ATTITUDE").roll == pytest.approx(math.radians(-6), abs=math.radians(1.5))
    assert last(h.log, "HEARTBEAT").custom_mode == GUIDED_NOGPS

"""The GUIDED workflow end to end: a lockstep ``chase sitl`` (real Autopilot, real JSBSim) and a
real pymavlink client over real UDP, checked against MAVLINK.md item by item.

Times are simulated seconds (``advance``), so results do not depend on the machine's load.
"""

from __future__ import annotations

import math
import os

import pytest

os.environ["MAVLINK20"] = "1"
from autopilot_bridge.mavlink.dialect import mavlink  # noqa: E402

M = mavlink
TELEMETRY = {"ATTITUDE", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "VFR_HUD", "SYS_STATUS", "GPS_RAW_INT",
             "RC_CHANNELS", "SERVO_OUTPUT_RAW", "BATTERY_STATUS", "EKF_STATUS_REPORT", "SYSTEM_TIME"}
GUIDED, LAND, STABILIZE = 4, 9, 0
VEL_ONLY = 0xDC7  # wiki masks (MAVLINK.md section 5)
VEL_YAW_RATE = 0x5C7  # velocity + yaw rate
POS_ONLY = 0xDF8


def of(msgs, mtype, sysid=1):
    return [m for m in msgs if m.get_type() == mtype and m.get_srcSystem() == sysid]


def texts(msgs):
    return [m.text for m in msgs if m.get_type() == "STATUSTEXT"]


def want(h, rate_hz=20.0, sysid=1):
    """The agent's usual telemetry via SET_MESSAGE_INTERVAL."""
    for mid in (M.MAVLINK_MSG_ID_ATTITUDE, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT):
        ack = h.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, mid, 1e6 / rate_hz, sysid=sysid)
        assert ack.result == M.MAV_RESULT_ACCEPTED


def last(msgs, mtype, sysid=1):
    got = of(msgs, mtype, sysid)
    assert got, f"no {mtype} from sysid {sysid}"
    return got[-1]


def speed(lp) -> float:
    return math.hypot(lp.vx, lp.vy)


def arm_when_ready(h, sysid=1, max_s=30.0):
    """Arming is refused while the estimator settles, then accepted (MAVLINK.md section 4)."""
    refused = []
    for _ in range(int(max_s)):
        ack = h.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, sysid=sysid)
        if ack.result == M.MAV_RESULT_ACCEPTED:
            return refused
        assert ack.result == M.MAV_RESULT_FAILED
        refused.append(ack)
        h.advance(1000)
    raise AssertionError("never armed")


def takeoff(h, alt=10.0, sysid=1):
    assert h.command(M.MAV_CMD_DO_SET_MODE, 1, GUIDED, sysid=sysid).result == M.MAV_RESULT_ACCEPTED
    arm_when_ready(h, sysid)
    assert h.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, alt, sysid=sysid).result == M.MAV_RESULT_ACCEPTED
    t = h.advance_until(lambda ms: any(-m.z > alt - 0.5 for m in of(ms, "LOCAL_POSITION_NED", sysid)),
                        20000, 250, "takeoff altitude")
    return t


def test_heartbeat_and_nothing_streamed_until_asked(sitl) -> None:
    msgs = sitl.advance(5000)
    hb1, hb2 = of(msgs, "HEARTBEAT", 1), of(msgs, "HEARTBEAT", 2)
    assert 5 <= len(hb1) <= 6 and 5 <= len(hb2) <= 6  # 1 Hz in sim time
    h = hb1[-1]
    assert (h.type, h.autopilot, h.custom_mode) == (M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA, STABILIZE)
    assert h.base_mode == 89 and h.mavlink_version == 3
    assert hb1[0].system_status == M.MAV_STATE_BOOT and h.system_status == M.MAV_STATE_STANDBY
    assert hb1[0].get_srcComponent() == 1
    # The chaser's heartbeat leads every cycle (pymavlink locks onto the first vehicle heartbeat).
    assert sitl.first_heartbeat.get_srcSystem() == 1
    order = [m.get_srcSystem() for m in msgs if m.get_type() == "HEARTBEAT"][1:]  # after the boot pair
    assert order[0] == 1 and all(order[i] == 1 and order[i + 1] == 2 for i in range(0, len(order) - 1, 2))
    assert sitl.mav.target_system == 1
    assert not {m.get_type() for m in msgs} & TELEMETRY


def test_streams_groups_and_message_intervals(sitl) -> None:
    h = sitl
    h.mav.mav.request_data_stream_send(1, 0, M.MAV_DATA_STREAM_POSITION, 4, 1)
    msgs = h.advance(2000)
    assert not of(msgs, "LOCAL_POSITION_NED")  # no position estimate yet
    assert len(of(msgs, "GLOBAL_POSITION_INT")) in (8, 9)
    assert not of(msgs, "ATTITUDE") and not of(msgs, "GLOBAL_POSITION_INT", 2)  # per vehicle, per group
    msgs = h.advance(8000)
    lp = of(msgs, "LOCAL_POSITION_NED")
    assert lp and abs(lp[-1].x) < 0.1 and abs(lp[-1].z) < 0.2
    # SET_MESSAGE_INTERVAL: 20 Hz measured in sim time (time_boot_ms).
    assert h.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 50000).result == 0
    att = of(h.advance(5000), "ATTITUDE")
    span = (att[-1].time_boot_ms - att[0].time_boot_ms) / 1000.0
    assert len(att) in (100, 101) and (len(att) - 1) / span == pytest.approx(20.0, abs=0.01)
    h.command(M.MAV_CMD_GET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE)
    mi = h.wait(lambda m: m.get_type() == "MESSAGE_INTERVAL", what="MESSAGE_INTERVAL")
    assert (mi.message_id, mi.interval_us) == (M.MAVLINK_MSG_ID_ATTITUDE, 50000)
    # REQUEST_DATA_STREAM resets every message of its group (MAVProxy's 15 s re-send does this).
    h.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 20000)
    h.mav.mav.request_data_stream_send(1, 0, M.MAV_DATA_STREAM_POSITION, 2, 1)
    msgs = h.advance(2000)
    assert len(of(msgs, "LOCAL_POSITION_NED")) in (4, 5)
    # Stop with -1; stop a group with start_stop 0.
    h.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, -1)
    h.mav.mav.request_data_stream_send(1, 0, M.MAV_DATA_STREAM_POSITION, 0, 0)
    h.advance(100)
    assert not {m.get_type() for m in h.advance(2000)} & TELEMETRY
    h.command(M.MAV_CMD_GET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE)
    assert h.wait(lambda m: m.get_type() == "MESSAGE_INTERVAL").interval_us == -1
    # Unknown id: DENIED plus the statustext; param3 != 0: DENIED; too fast for the loop: DENIED.
    assert h.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, 12345, 50000).result == M.MAV_RESULT_DENIED
    st = h.wait(lambda m: m.get_type() == "STATUSTEXT", what="statustext")
    assert st.text == "No ap_message for mavlink id (12345)"
    assert h.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, 30, 50000, 1).result == M.MAV_RESULT_DENIED
    assert h.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, 30, 1000).result == M.MAV_RESULT_DENIED
    # One-shot REQUEST_MESSAGE: ack first, then the message; unknown id FAILED.
    assert h.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION).result == 0
    av = h.wait(lambda m: m.get_type() == "AUTOPILOT_VERSION")
    assert av.capabilities & M.MAV_PROTOCOL_CAPABILITY_MAVLINK2 and av.flight_sw_version >> 24 == 4
    assert h.command(M.MAV_CMD_REQUEST_MESSAGE, 9999).result == M.MAV_RESULT_FAILED
    assert h.command(M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1).result == 0
    assert h.command(M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 0).result == M.MAV_RESULT_FAILED
    # HOME_POSITION on request; EXTENDED_SYS_STATE on request.
    assert h.command(M.MAV_CMD_GET_HOME_POSITION).result == 0
    home = h.wait(lambda m: m.get_type() == "HOME_POSITION")
    assert home.latitude == pytest.approx(-35.363261e7, abs=2) and home.altitude == pytest.approx(584000, abs=200)
    assert h.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE).result == 0
    assert h.wait(lambda m: m.get_type() == "EXTENDED_SYS_STATE").landed_state == M.MAV_LANDED_STATE_ON_GROUND


def test_commands_modes_and_arming(sitl) -> None:
    h = sitl
    assert h.command(12345).result == M.MAV_RESULT_UNSUPPORTED
    assert h.command(M.MAV_CMD_DO_SET_MODE, 0, GUIDED).result == M.MAV_RESULT_DENIED  # no custom-mode flag
    assert h.command(M.MAV_CMD_DO_SET_MODE, 1, 8).result == M.MAV_RESULT_FAILED  # mode 8 does not exist
    assert h.command(M.MAV_CMD_DO_SET_MODE, 1, GUIDED).result == M.MAV_RESULT_ACCEPTED
    assert h.command(M.MAV_CMD_DO_SET_MODE, 1, GUIDED).result == M.MAV_RESULT_ACCEPTED  # current mode
    hb = of(h.advance(1100), "HEARTBEAT")[-1]
    assert hb.custom_mode == GUIDED and h.mav.flightmode == "GUIDED"
    assert h.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10).result == M.MAV_RESULT_FAILED  # disarmed
    assert h.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 7).result == M.MAV_RESULT_UNSUPPORTED
    refused = arm_when_ready(h)
    assert refused, "arming must be refused while the estimator settles"
    early = texts(h.log)
    assert any(t.startswith(("Arm:", "PreArm:")) for t in early), early
    hb = of(h.advance(1100), "HEARTBEAT")[-1]
    assert hb.base_mode == 217 and h.mav.motors_armed()
    assert h.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED  # already armed
    # COMMAND_INT takeoff in a frame other than GLOBAL_RELATIVE_ALT is DENIED.
    h.mav.mav.command_int_send(1, 1, M.MAV_FRAME_GLOBAL, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0, 0, 10)
    ack = h.wait(lambda m: m.get_type() == "COMMAND_ACK" and m.command == M.MAV_CMD_NAV_TAKEOFF)
    assert ack.result == M.MAV_RESULT_DENIED
    # SET_MODE (message 11) changes the mode without an ACK (4.6).
    h.mav.mav.set_mode_send(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, STABILIZE)
    msgs = h.advance(1100)
    assert of(msgs, "HEARTBEAT")[-1].custom_mode == STABILIZE
    assert not [m for m in msgs if m.get_type() == "COMMAND_ACK" and m.command == 11]
    # Disarm on the ground is accepted.
    assert h.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0).result == M.MAV_RESULT_ACCEPTED


@pytest.mark.slow
def test_guided_flight_end_to_end(sitl) -> None:
    h = sitl
    want(h, 20.0)
    t_climb = takeoff(h, 10.0)
    assert 5.0 <= t_climb <= 14.0  # real SITL: 8.5 s to 9.5 m
    h.advance(3000)
    assert h.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0).result == M.MAV_RESULT_FAILED  # in flight
    assert h.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 20).result == M.MAV_RESULT_FAILED  # flying

    def fly(frame, mask, seconds, vx=0.0, vy=0.0, vz=0.0, yaw=0.0, yaw_rate=0.0):
        out = []
        for _ in range(int(seconds * 4)):  # re-sent at 4 Hz, inside GUID_TIMEOUT
            h.mav.mav.set_position_target_local_ned_send(0, 1, 1, frame, mask, 0, 0, 0, vx, vy, vz, 0, 0, 0,
                                                         yaw, yaw_rate)
            out += h.advance(250)
        return out

    # LOCAL_NED north 2 m/s, yaw ignored: reaches 2 m/s, holds altitude, turns to face the motion.
    msgs = fly(M.MAV_FRAME_LOCAL_NED, VEL_ONLY, 6.0, vx=2.0)
    lp, att = last(msgs, "LOCAL_POSITION_NED"), last(msgs, "ATTITUDE")
    assert lp.vx == pytest.approx(2.0, abs=0.15) and abs(lp.vy) < 0.15 and lp.z == pytest.approx(-10.0, abs=0.5)
    assert abs(att.yaw) < math.radians(10)
    # BODY_NED (MAVProxy's `velocity`) east after yawing: forward 2 m/s with yaw rate 30 deg/s.
    msgs = fly(M.MAV_FRAME_BODY_OFFSET_NED, VEL_YAW_RATE, 6.0, vx=2.0, yaw_rate=math.radians(30))
    att = of(msgs, "ATTITUDE")
    rate = sum(a.yawspeed for a in att[-40:]) / 40
    assert rate == pytest.approx(math.radians(30), abs=math.radians(5))
    lp = last(msgs, "LOCAL_POSITION_NED")
    assert speed(lp) == pytest.approx(2.0, abs=0.4)
    # BODY_NED velocity with an absolute... relative yaw of +90 deg: heading turns by about 90 deg.
    yaw0 = last(msgs, "ATTITUDE").yaw
    msgs = fly(M.MAV_FRAME_BODY_NED, 0x9C7, 0.25, vx=0.0, yaw=math.radians(90))
    msgs += fly(M.MAV_FRAME_LOCAL_NED, VEL_ONLY & ~0x400, 4.0, yaw=yaw0 + math.radians(90))
    dyaw = (last(msgs, "ATTITUDE").yaw - yaw0 + math.pi) % (2 * math.pi) - math.pi
    assert dyaw == pytest.approx(math.radians(90), abs=math.radians(8))
    # GLOBAL_INT velocity (frame 6) south 1.5 m/s.
    for _ in range(20):
        h.mav.mav.set_position_target_global_int_send(0, 1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, VEL_ONLY,
                                                      0, 0, 0, -1.5, 0, 0, 0, 0, 0, 0, 0)
        msgs = h.advance(250)
    assert last(msgs, "LOCAL_POSITION_NED").vx == pytest.approx(-1.5, abs=0.2)
    # Stop sending: after GUID_TIMEOUT (3 s) the copter brakes and holds, still GUIDED and armed.
    msgs = h.advance(3000)
    assert speed(last(msgs, "LOCAL_POSITION_NED")) > 1.0  # still going until the timeout
    msgs = h.advance(4000)
    assert speed(last(msgs, "LOCAL_POSITION_NED")) < 0.1
    hb = last(msgs, "HEARTBEAT")
    assert hb.custom_mode == GUIDED and hb.base_mode & 128
    # Bad input while moving stops the vehicle: NaN velocity, then an unsupported mask.
    for bad in (dict(vx=float("nan")), dict(mask=0x9FF)):
        fly(M.MAV_FRAME_LOCAL_NED, VEL_ONLY, 3.0, vx=2.0)
        h.mav.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, bad.get("mask", VEL_ONLY),
                                                     0, 0, 0, bad.get("vx", 0.0), 0, 0, 0, 0, 0, 0, 0)
        msgs = h.advance(2500)
        assert speed(last(msgs, "LOCAL_POSITION_NED")) < 0.1, bad
        assert last(msgs, "HEARTBEAT").custom_mode == GUIDED
    # A position target (LOCAL_NED, from the EKF origin).
    lp0 = last(msgs, "LOCAL_POSITION_NED")
    h.mav.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, POS_ONLY, lp0.x + 5, lp0.y, -12,
                                                 0, 0, 0, 0, 0, 0, 0, 0)
    msgs = h.advance(8000)
    lp = last(msgs, "LOCAL_POSITION_NED")
    assert (lp.x, lp.y, lp.z) == pytest.approx((lp0.x + 5, lp0.y, -12), abs=0.3)
    # Outside GUIDED setpoints are silently ignored.
    assert h.command(M.MAV_CMD_NAV_LOITER_UNLIM).result == M.MAV_RESULT_ACCEPTED
    fly(M.MAV_FRAME_LOCAL_NED, VEL_ONLY, 2.0, vx=3.0)
    assert speed(last(h.log, "LOCAL_POSITION_NED")) < 0.3
    # LAND: descends, touches down, disarms by itself (no command).
    assert h.command(M.MAV_CMD_NAV_LAND).result == M.MAV_RESULT_ACCEPTED
    h.advance_until(lambda ms: any(not (m.base_mode & 128) for m in of(ms, "HEARTBEAT")), 60000, 1000,
                    "landing and auto-disarm")
    lp = last(h.log, "LOCAL_POSITION_NED")
    assert abs(lp.z) < 0.3
    assert last(h.log, "HEARTBEAT").system_status == M.MAV_STATE_STANDBY


@pytest.mark.slow
def test_both_vehicles_addressable_by_sysid(sitl) -> None:
    h = sitl
    want(h, 10.0, sysid=2)
    takeoff(h, 6.0, sysid=2)
    msgs = h.advance(1000)
    assert last(msgs, "LOCAL_POSITION_NED", 2).z == pytest.approx(-6.0, abs=0.6)
    assert not of(msgs, "LOCAL_POSITION_NED", 1)  # the chaser's streams were never asked for
    hbs = of(msgs, "HEARTBEAT", 1)
    assert hbs[-1].base_mode == 89 and of(msgs, "HEARTBEAT", 2)[-1].base_mode == 217
    # Arm-then-no-takeoff auto-disarms after DISARM_DELAY (10 s) on the chaser.
    assert h.command(M.MAV_CMD_DO_SET_MODE, 1, GUIDED).result == 0
    assert h.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
    h.advance_until(lambda ms: any(not m.base_mode & 128 for m in of(ms, "HEARTBEAT", 1)), 15000, 1000,
                    "auto-disarm")

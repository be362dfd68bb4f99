"""The geofence over MAVLink: a real pymavlink client turns it on with PARAM_SET on the lockstep SITL
and sees what ArduCopter sends: SYS_STATUS's GEOFENCE bits, FENCE_STATUS, the breach text and RTL."""

from __future__ import annotations

import os

from test_sitl_guided import VEL_ONLY, last, of, takeoff, texts, want

os.environ["MAVLINK20"] = "1"
from autopilot_bridge.mavlink.dialect import mavlink as M  # noqa: E402

RTL = 6
GEOFENCE = M.MAV_SYS_STATUS_GEOFENCE


def _set(h, name: str, value: float) -> None:
    h.mav.mav.param_set_send(1, 1, name.encode(), value, M.MAV_PARAM_TYPE_REAL32)
    h.wait(lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == name, what=f"PARAM_VALUE {name}")


def test_a_chase_out_of_the_circle_breaches_it_and_returns_home(sitl) -> None:
    h = sitl
    want(h)
    for mid in (M.MAVLINK_MSG_ID_SYS_STATUS, M.MAVLINK_MSG_ID_FENCE_STATUS):
        assert h.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, mid, 5e5).result == M.MAV_RESULT_ACCEPTED
    off = last(h.advance(1000), "SYS_STATUS")
    # FENCE_TYPE 7 by default: present, not enabled, healthy (AC_Fence::sys_status_*); no FENCE_STATUS
    assert off.onboard_control_sensors_present & GEOFENCE and not off.onboard_control_sensors_enabled & GEOFENCE
    assert off.onboard_control_sensors_health & GEOFENCE
    assert not of(h.advance(1000), "FENCE_STATUS")
    for name, value in (("FENCE_ENABLE", 1), ("FENCE_RADIUS", 30), ("AVOID_ENABLE", 0)):
        _set(h, name, value)
    takeoff(h)
    msgs = h.advance(1000)
    on = last(msgs, "SYS_STATUS")
    assert on.onboard_control_sensors_enabled & GEOFENCE and on.onboard_control_sensors_health & GEOFENCE
    assert last(msgs, "FENCE_STATUS").breach_status == 0
    out = []
    for _ in range(40):  # north at 6 m/s, re-sent at 4 Hz, for up to 10 s
        h.mav.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, VEL_ONLY, 0, 0, 0,
                                                     6.0, 0, 0, 0, 0, 0, 0, 0)
        out += h.advance(250)
        if any(m.custom_mode == RTL for m in of(out, "HEARTBEAT")):
            break
    assert "Circle fence breached" in texts(out) and "Manual recovery started" in texts(out)
    assert last(out, "HEARTBEAT").custom_mode == RTL
    status = last(out, "FENCE_STATUS")
    assert (status.breach_status, status.breach_count, status.breach_type) == (1, 1, M.FENCE_BREACH_BOUNDARY)
    assert not last(out, "SYS_STATUS").onboard_control_sensors_health & GEOFENCE  # breached: unhealthy
    lp = last(out, "LOCAL_POSITION_NED")
    assert 29.0 < (lp.x ** 2 + lp.y ** 2) ** 0.5 < 36.0
    back: list = []
    h.advance_until(lambda ms: back.extend(ms) or "Fence breach cleared" in texts(ms), 30000, 500, "the breach cleared")
    assert last(back + h.advance(1000), "FENCE_STATUS").breach_status == 0

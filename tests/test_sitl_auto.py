"""AUTO through a lockstep ``chase sitl`` and a real pymavlink client over UDP: a mission uploaded
with the mission protocol (as QGC or MAVProxy's ``wp load`` do), then flown: takeoff, two
waypoints (one with a hold), RTL; MISSION_CURRENT, "Reached command #N" and MISSION_ITEM_REACHED
on the way; and ArduCopter's refusals (armed: no mission, or on the ground without a takeoff first).
"""

from __future__ import annotations

import math
import os

import pytest

os.environ["MAVLINK20"] = "1"
from autopilot_bridge.mavlink.dialect import mavlink  # noqa: E402
from flightsim.geodesy import CMAC, ned_to_geodetic  # noqa: E402
from test_sitl_guided import GUIDED, arm_when_ready, last, of, texts, want  # noqa: E402

M = mavlink
AUTO = 3
REL = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT


def item(seq: int, command: int, north: float = 0.0, east: float = 0.0, alt: float = 0.0, p1: float = 0.0,
         frame: int = REL) -> tuple:
    if north or east:
        lat, lon, _ = ned_to_geodetic(CMAC, north, east, 0.0)
        x, y = int(round(lat * 1e7)), int(round(lon * 1e7))
    else:
        x = y = 0
    return (seq, frame, command, 0, 1, p1, 0.0, 0.0, 0.0, x, y, alt)


def upload(h, items: list[tuple]) -> None:
    mav = h.mav.mav
    mav.mission_count_send(1, 1, len(items), 0)
    for _ in items:
        rq = h.wait(lambda m: m.get_type() == "MISSION_REQUEST_INT", what="MISSION_REQUEST_INT")
        seq, frame, cmd, cur, auto, p1, p2, p3, p4, x, y, z = items[rq.seq]
        mav.mission_item_int_send(1, 1, seq, frame, cmd, cur, auto, p1, p2, p3, p4, x, y, z, 0)
    assert h.wait(lambda m: m.get_type() == "MISSION_ACK").type == M.MAV_MISSION_ACCEPTED


HOME = item(0, M.MAV_CMD_NAV_WAYPOINT, frame=M.MAV_FRAME_GLOBAL_INT)


@pytest.mark.slow
def test_auto_flies_an_uploaded_mission_and_returns(sitl) -> None:
    h = sitl
    want(h, 10.0)
    assert h.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_MISSION_CURRENT, 2e5).result == 0
    upload(h, [HOME,
               item(1, M.MAV_CMD_NAV_TAKEOFF, alt=10.0),
               item(2, M.MAV_CMD_NAV_WAYPOINT, 25.0, 0.0, 10.0),
               item(3, M.MAV_CMD_NAV_WAYPOINT, 25.0, 20.0, 15.0, p1=3.0),
               item(4, M.MAV_CMD_NAV_RETURN_TO_LAUNCH)])
    msgs = h.advance(500)
    mc = last(msgs, "MISSION_CURRENT")
    assert (mc.seq, mc.total, mc.mission_state) == (0, 4, M.MISSION_STATE_NOT_STARTED)
    # AUTO cannot be armed in; arm in GUIDED, then AUTO on the ground takes off (first item a takeoff)
    assert h.command(M.MAV_CMD_DO_SET_MODE, 1, GUIDED).result == M.MAV_RESULT_ACCEPTED
    arm_when_ready(h)
    assert h.command(M.MAV_CMD_MISSION_START).result == M.MAV_RESULT_ACCEPTED
    reached: list[int] = []
    log: list = []

    def progress(ms) -> bool:
        log.extend(ms)
        reached.extend(m.seq for m in ms if m.get_type() == "MISSION_ITEM_REACHED")
        return 3 in reached

    h.advance_until(progress, 90000, 1000, "waypoint 3")
    assert reached[:3] == [1, 2, 3]
    assert {"Reached command #1", "Reached command #2", "Reached command #3"} <= set(texts(log))
    assert ["Mission: 1 Takeoff", "Mission: 2 WP", "Mission: 3 WP", "Mission: 4 RTL"] == [
        t for t in texts(h.log) if t.startswith("Mission:")]
    # the leg to waypoint 2 ended there: 25 m north at 10 m; waypoint 3 was held for 3 s
    lp = last(log, "LOCAL_POSITION_NED")
    assert (lp.x, lp.y, lp.z) == pytest.approx((25.0, 20.0, -15.0), abs=1.0)
    hb = last(log, "HEARTBEAT")
    assert hb.custom_mode == AUTO and hb.base_mode & 128
    active = [m for m in log if m.get_type() == "MISSION_CURRENT" and m.mission_state == M.MISSION_STATE_ACTIVE]
    assert active and {m.seq for m in active} >= {2, 3} and all(m.mission_mode == 1 for m in active)
    # RTL: home, land, disarm by itself; the mission then reads complete
    h.advance_until(lambda ms: any(m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1
                                   and not m.base_mode & 128 for m in ms), 120000, 1000, "RTL landing")
    lp = last(h.log, "LOCAL_POSITION_NED")
    assert math.hypot(lp.x, lp.y) < 1.5 and abs(lp.z) < 0.3
    msgs = h.advance(1000)
    assert last(msgs, "MISSION_CURRENT").mission_state == M.MISSION_STATE_COMPLETE


@pytest.mark.slow
def test_auto_on_the_ground_needs_a_takeoff_first_and_set_current_skips(sitl) -> None:
    h = sitl
    want(h, 10.0)
    assert h.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_MISSION_CURRENT, 2e5).result == 0
    assert h.command(M.MAV_CMD_DO_SET_MODE, 1, GUIDED).result == M.MAV_RESULT_ACCEPTED
    arm_when_ready(h)
    # armed with no mission: refused (disarmed, ArduCopter switches to any mode: ignore_checks)
    assert h.command(M.MAV_CMD_DO_SET_MODE, 1, AUTO).result == M.MAV_RESULT_FAILED
    assert "Mode change to AUTO failed: init failed" in texts(h.log + h.advance(300))
    upload(h, [HOME, item(1, M.MAV_CMD_NAV_WAYPOINT, 10.0, 0.0, 10.0)])
    assert h.command(M.MAV_CMD_DO_SET_MODE, 1, AUTO).result == M.MAV_RESULT_FAILED
    msgs = h.advance(300)
    assert "Auto: Missing Takeoff Cmd" in texts(h.log + msgs)
    assert last(h.log + msgs, "HEARTBEAT").custom_mode == GUIDED
    # airborne (GUIDED takeoff), a new mission; DO_SET_MISSION_CURRENT 2 skips the first waypoint
    assert h.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 8).result == M.MAV_RESULT_ACCEPTED
    h.advance(9000)
    upload(h, [HOME, item(1, M.MAV_CMD_NAV_WAYPOINT, 40.0, 0.0, 8.0),
               item(2, M.MAV_CMD_NAV_WAYPOINT, 0.0, 12.0, 8.0), item(3, M.MAV_CMD_NAV_LOITER_UNLIM)])
    assert h.command(M.MAV_CMD_DO_SET_MISSION_CURRENT, 2).result == M.MAV_RESULT_ACCEPTED
    assert h.command(M.MAV_CMD_DO_SET_MODE, 1, AUTO).result == M.MAV_RESULT_ACCEPTED
    h.advance(15000)
    lp = last(h.log, "LOCAL_POSITION_NED")
    assert (lp.x, lp.y) == pytest.approx((0.0, 12.0), abs=1.0)  # never went 40 m north
    assert max(m.x for m in of(h.log, "LOCAL_POSITION_NED")) < 2.0
    # LOITER_UNLIM at "here" (no location): it holds there, in AUTO, for as long as it is left
    msgs = h.advance(5000)
    lp = last(msgs, "LOCAL_POSITION_NED")
    assert (lp.x, lp.y, lp.z) == pytest.approx((0.0, 12.0, -8.0), abs=0.6)
    assert last(h.log, "HEARTBEAT").custom_mode == AUTO
    assert last(msgs, "MISSION_CURRENT").seq == 3

"""Upload a mission and fly it in AUTO with plain pymavlink: takeoff, two waypoints, return to launch.

    chase sitl &                                   # or: sim_vehicle.py -v ArduCopter
    python examples/auto_mission_pymavlink.py      # listens on udpin:0.0.0.0:14550

The mission protocol (MISSION_COUNT -> MISSION_REQUEST_INT -> MISSION_ITEM_INT -> MISSION_ACK),
arming in GUIDED (AUTO is not armable) and MAV_CMD_MISSION_START are what QGC and MAVProxy do, so
the same script flies a real ArduCopter SITL.
"""

from __future__ import annotations

import argparse
import math
import time

from pymavlink import mavutil

M = mavutil.mavlink
REL = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT


def wait_ack(m: mavutil.mavfile, command: int, timeout: float = 5.0) -> int:
    ack = m.recv_match(type="COMMAND_ACK", condition=f"COMMAND_ACK.command=={command}", blocking=True, timeout=timeout)
    if ack is None:
        raise TimeoutError(f"no COMMAND_ACK for command {command}")
    return ack.result


def offset(lat: float, lon: float, north_m: float, east_m: float) -> tuple[int, int]:
    """lat/lon (deg) moved by metres north/east, as MISSION_ITEM_INT's degE7."""
    dlat = north_m / 6_378_137.0
    dlon = east_m / (6_378_137.0 * math.cos(math.radians(lat)))
    return int(round((lat + math.degrees(dlat)) * 1e7)), int(round((lon + math.degrees(dlon)) * 1e7))


def upload(m: mavutil.mavfile, items: list[tuple]) -> None:
    m.mav.mission_count_send(m.target_system, m.target_component, len(items), M.MAV_MISSION_TYPE_MISSION)
    while True:
        msg = m.recv_match(type=["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], blocking=True, timeout=5)
        if msg is None:
            raise TimeoutError("mission upload stalled")
        if msg.get_type() == "MISSION_ACK":
            if msg.type != M.MAV_MISSION_ACCEPTED:
                raise RuntimeError(f"mission refused: {msg.type}")
            return
        seq, frame, command, p1, x, y, z = items[msg.seq]
        m.mav.mission_item_int_send(m.target_system, m.target_component, seq, frame, command, 0, 1,
                                    p1, 0, 0, 0, x, y, z, M.MAV_MISSION_TYPE_MISSION)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--connect", default="udpin:0.0.0.0:14550")
    ap.add_argument("--leg", type=float, default=20.0, help="metres to each waypoint")
    args = ap.parse_args()
    m = mavutil.mavlink_connection(args.connect, source_system=255, source_component=190)
    m.wait_heartbeat(timeout=30)
    for msg_id in (M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, M.MAVLINK_MSG_ID_MISSION_CURRENT):
        m.mav.command_long_send(m.target_system, m.target_component, M.MAV_CMD_SET_MESSAGE_INTERVAL,
                                0, msg_id, 200_000, 0, 0, 0, 0, 0)
        wait_ack(m, M.MAV_CMD_SET_MESSAGE_INTERVAL)
    pos = m.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=10)
    lat, lon = pos.lat * 1e-7, pos.lon * 1e-7
    a, b = offset(lat, lon, args.leg, 0.0), offset(lat, lon, args.leg, args.leg)
    upload(m, [(0, M.MAV_FRAME_GLOBAL_INT, M.MAV_CMD_NAV_WAYPOINT, 0, pos.lat, pos.lon, 0),  # home
               (1, REL, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 10),
               (2, REL, M.MAV_CMD_NAV_WAYPOINT, 0, a[0], a[1], 10),
               (3, REL, M.MAV_CMD_NAV_WAYPOINT, 2, b[0], b[1], 12),  # hold 2 s
               (4, REL, M.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, 0, 0, 0)])
    print("mission uploaded: 4 items after home")
    m.set_mode("GUIDED")
    wait_ack(m, M.MAV_CMD_DO_SET_MODE)
    while True:  # pre-arm checks fail for a few seconds after boot, as on a real SITL
        m.arducopter_arm()
        if wait_ack(m, M.MAV_CMD_COMPONENT_ARM_DISARM) == M.MAV_RESULT_ACCEPTED:
            break
        time.sleep(1)
    m.mav.command_long_send(m.target_system, m.target_component, M.MAV_CMD_MISSION_START, 0, 0, 0, 0, 0, 0, 0, 0)
    print("mission start:", wait_ack(m, M.MAV_CMD_MISSION_START))
    while True:
        msg = m.recv_match(type=["MISSION_ITEM_REACHED", "STATUSTEXT", "HEARTBEAT"], blocking=True, timeout=120)
        if msg is None:
            raise TimeoutError("the mission stalled")
        if msg.get_type() == "MISSION_ITEM_REACHED":
            print(f"reached item {msg.seq}")
        elif msg.get_type() == "STATUSTEXT":
            print("AP:", msg.text)
        elif msg.get_srcSystem() == m.target_system and msg.get_srcComponent() == 1 and not (
                msg.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED):
            print("landed and disarmed")
            return


if __name__ == "__main__":
    main()

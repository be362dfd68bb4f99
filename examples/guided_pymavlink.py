"""Fly the SITL (or any ArduCopter) in GUIDED with plain pymavlink: arm, take off, a velocity/yaw pattern, land.

    chase sitl &                                   # or: sim_vehicle.py -v ArduCopter
    python examples/guided_pymavlink.py            # listens on udpin:0.0.0.0:14550

Only standard ArduCopter messages are used, so the same script flies a real ArduCopter SITL.
"""

from __future__ import annotations

import argparse
import time

from pymavlink import mavutil

VEL_YAWRATE_MASK = 0b0000_0101_1100_0111  # 1479: use velocity and yaw rate, ignore the rest


def wait_ack(m: mavutil.mavfile, command: int, timeout: float = 5.0) -> int:
    ack = m.recv_match(type="COMMAND_ACK", condition=f"COMMAND_ACK.command=={command}", blocking=True, timeout=timeout)
    if ack is None:
        raise TimeoutError(f"no COMMAND_ACK for command {command}")
    return ack.result


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--connect", default="udpin:0.0.0.0:14550")
    args = ap.parse_args()
    m = mavutil.mavlink_connection(args.connect, source_system=255, source_component=190)
    hb = m.wait_heartbeat(timeout=30)
    print(f"heartbeat from system {m.target_system}: type {hb.type}, autopilot {hb.autopilot}, mode {m.flightmode}")
    # Copter streams nothing until asked: position and attitude at 10 Hz.
    for msg_id in (mavutil.mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, mavutil.mavlink.MAVLINK_MSG_ID_ATTITUDE):
        m.mav.command_long_send(m.target_system, m.target_component, mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                                0, msg_id, 100_000, 0, 0, 0, 0, 0)
        wait_ack(m, mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL)
    m.set_mode("GUIDED")
    print("mode change:", wait_ack(m, mavutil.mavlink.MAV_CMD_DO_SET_MODE))
    while True:  # pre-arm checks fail for a few seconds after boot, as on a real SITL
        m.arducopter_arm()
        if wait_ack(m, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM) == mavutil.mavlink.MAV_RESULT_ACCEPTED:
            break
        text = m.recv_match(type="STATUSTEXT", blocking=True, timeout=1)
        print("arming refused:", text.text if text else "?")
        time.sleep(1)
    m.mav.command_long_send(m.target_system, m.target_component, mavutil.mavlink.MAV_CMD_NAV_TAKEOFF,
                            0, 0, 0, 0, 0, 0, 0, 10)
    print("takeoff:", wait_ack(m, mavutil.mavlink.MAV_CMD_NAV_TAKEOFF))
    while (pos := m.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=5)).relative_alt < 9500:
        pass
    print(f"at {pos.relative_alt / 1000:.1f} m")
    # 2 m/s forward while turning at 30 deg/s, then 1 m/s right, re-sent at 10 Hz (GUID_TIMEOUT is 3 s).
    for vx, vy, yaw_rate, seconds in ((2.0, 0.0, 0.5236, 6.0), (0.0, 1.0, 0.0, 4.0)):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            m.mav.set_position_target_local_ned_send(0, m.target_system, m.target_component,
                                                     mavutil.mavlink.MAV_FRAME_BODY_OFFSET_NED, VEL_YAWRATE_MASK,
                                                     0, 0, 0, vx, vy, 0, 0, 0, 0, 0, yaw_rate)
            time.sleep(0.1)
            while m.recv_match(blocking=False) is not None:  # keep m.messages current
                pass
        att, pos = m.messages["ATTITUDE"], m.messages["GLOBAL_POSITION_INT"]
        print(f"v=({pos.vx / 100:.2f}, {pos.vy / 100:.2f}) m/s N/E, heading {pos.hdg / 100:.0f} deg, "
              f"yaw rate {att.yawspeed:.2f} rad/s")
    m.set_mode("LAND")
    print("land:", wait_ack(m, mavutil.mavlink.MAV_CMD_DO_SET_MODE))
    m.motors_disarmed_wait()
    print("landed and disarmed")


if __name__ == "__main__":
    main()

"""Message builders: one function per telemetry message, from the vehicle's state at sim time.

Field semantics follow ``GCS_Common.cpp`` (see MAVLINK.md §3): ATTITUDE in rad and rad/s,
LOCAL_POSITION_NED relative to the EKF origin and absent without a position estimate,
GLOBAL_POSITION_INT in degE7 / mm / cm/s / cdeg, VFR_HUD airspeed = ground speed, SYS_STATUS with
the PREARM_CHECK bit, etc. A builder returns None when ArduPilot would not send the message now.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from autopilot_bridge.mavlink.dialect import (FLIGHT_SW_VERSION, FW_GIT_HASH, MAVLinkMessage, mavlink)
from autopilot_bridge.mavlink.view import VehicleView, euler_to_quaternion, wrap_2pi

M = mavlink
UINT16_MAX = 65535
INT16_MAX = 32767

# Sensors ArduCopter SITL reports present/enabled/healthy (MAV_SYS_STATUS_SENSOR bits).
_S = M
SENSORS = (_S.MAV_SYS_STATUS_SENSOR_3D_GYRO | _S.MAV_SYS_STATUS_SENSOR_3D_ACCEL | _S.MAV_SYS_STATUS_SENSOR_3D_MAG
           | _S.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE | _S.MAV_SYS_STATUS_SENSOR_GPS
           | _S.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL | _S.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
           | _S.MAV_SYS_STATUS_SENSOR_YAW_POSITION | _S.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
           | _S.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL | _S.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
           | _S.MAV_SYS_STATUS_SENSOR_RC_RECEIVER | _S.MAV_SYS_STATUS_AHRS | _S.MAV_SYS_STATUS_SENSOR_BATTERY)
PREARM = M.MAV_SYS_STATUS_PREARM_CHECK  # 0x10000000

CAPABILITIES = (M.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
                | M.MAV_PROTOCOL_CAPABILITY_FLIGHT_TERMINATION | M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
                | M.MAV_PROTOCOL_CAPABILITY_COMPASS_CALIBRATION | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                | M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE | M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
                | M.MAV_PROTOCOL_CAPABILITY_FTP)

# EKF_STATUS_REPORT flags of a converged EKF3 in SITL (0x33F = 831) and of one still initialising.
EKF_OK = (M.EKF_ATTITUDE | M.EKF_VELOCITY_HORIZ | M.EKF_VELOCITY_VERT | M.EKF_POS_HORIZ_REL
          | M.EKF_POS_HORIZ_ABS | M.EKF_POS_VERT_ABS | M.EKF_PRED_POS_HORIZ_REL | M.EKF_PRED_POS_HORIZ_ABS)
EKF_INIT = M.EKF_ATTITUDE | M.EKF_VELOCITY_VERT | M.EKF_POS_VERT_ABS | M.EKF_CONST_POS_MODE


@dataclass(slots=True)
class Context:
    """What builders need beyond the vehicle view."""

    sysid: int
    unix_time: Callable[[float], float]  # sim seconds -> Unix seconds (GPS/RTC time)
    comm_errors: Callable[[], int] = lambda: 0
    gps_sats: int = 10


def _i(v: float, lo: int, hi: int) -> int:
    if not math.isfinite(v):
        return 0
    return int(max(lo, min(hi, round(v))))


def _cdeg(yaw: float) -> int:
    return int(round(math.degrees(wrap_2pi(yaw)) * 100.0)) % 36000


def _hspeed(v: np.ndarray) -> float:
    return math.hypot(float(v[0]), float(v[1]))


def _course_cdeg(v: np.ndarray) -> int:
    return _cdeg(math.atan2(float(v[1]), float(v[0]))) if _hspeed(v) > 0.05 else 0


# --- builders ---------------------------------------------------------------------------------
def attitude(v: VehicleView, now: float, c: Context) -> MAVLinkMessage:
    s = v.state
    r, p, y = (float(a) for a in s.euler)
    pr, qr, rr = (float(a) for a in s.body_rates)
    return M.MAVLink_attitude_message(v.boot_ms(now), r, p, y, pr, qr, rr)


def attitude_quaternion(v: VehicleView, now: float, c: Context) -> MAVLinkMessage:
    s = v.state
    q = [float(a) for a in s.quaternion]
    pr, qr, rr = (float(a) for a in s.body_rates)
    return M.MAVLink_attitude_quaternion_message(v.boot_ms(now), q[0], q[1], q[2], q[3], pr, qr, rr, [0.0] * 4)


def attitude_target(v: VehicleView, now: float, c: Context) -> MAVLinkMessage | None:
    """GCS_MAVLINK_Copter::send_attitude_target: the controller's target quaternion, body-rate target
    and throttle in, type_mask 0 (everything sent, whatever the last SET_ATTITUDE_TARGET ignored)."""
    t = v.attitude_target()
    if t is None:
        return None
    euler, (p, q, r), thrust = t
    return M.MAVLink_attitude_target_message(v.boot_ms(now), 0, euler_to_quaternion(euler), p, q, r, thrust)


def local_position_ned(v: VehicleView, now: float, c: Context) -> MAVLinkMessage | None:
    if not v.position_ok(now):
        return None  # send_local_position: not without a position estimate
    p, vel = v.state.position_ned, v.state.velocity_ned
    return M.MAVLink_local_position_ned_message(v.boot_ms(now), float(p[0]), float(p[1]), float(p[2]),
                                                float(vel[0]), float(vel[1]), float(vel[2]))


def global_position_int(v: VehicleView, now: float, c: Context) -> MAVLinkMessage:
    lat, lon, alt = v.lat_lon_alt()
    vel = v.state.velocity_ned
    return M.MAVLink_global_position_int_message(
        v.boot_ms(now), _i(lat * 1e7, -900000000, 900000000), _i(lon * 1e7, -1800000000, 1800000000),
        _i(alt * 1000, -2**31, 2**31 - 1), _i(v.relative_alt_m() * 1000, -2**31, 2**31 - 1),
        _i(vel[0] * 100, -32768, 32767), _i(vel[1] * 100, -32768, 32767), _i(vel[2] * 100, -32768, 32767),
        _cdeg(v.state.yaw))


def vfr_hud(v: VehicleView, now: float, c: Context) -> MAVLinkMessage:
    vel = v.state.velocity_ned
    gs = _hspeed(vel)
    _, _, alt = v.lat_lon_alt()
    heading = int(math.degrees(wrap_2pi(v.state.yaw))) % 360
    return M.MAVLink_vfr_hud_message(gs, gs, heading, _i(v.throttle() * 100, 0, 100), alt, -float(vel[2]))


def sys_status(v: VehicleView, now: float, c: Context) -> MAVLinkMessage:
    # The fence's bit (AC_Fence::sys_status_*): present with a fence type set, enabled with
    # FENCE_ENABLE and an action, unhealthy while breached. Off, it is not failed, so healthy, as
    # GCS_Common sends it; without that MAVProxy reports "fence breach".
    health = SENSORS | M.MAV_SYS_STATUS_GEOFENCE
    if not v.position_ok(now):
        health &= ~(M.MAV_SYS_STATUS_AHRS | M.MAV_SYS_STATUS_SENSOR_GPS)
    present = SENSORS | PREARM
    enabled = present
    fence = getattr(v.ap, "fence", None)
    if fence is not None and fence.present:
        present |= M.MAV_SYS_STATUS_GEOFENCE
        if fence.sys_status_enabled:
            enabled |= M.MAV_SYS_STATUS_GEOFENCE
        if fence.breaches:  # AC_Fence::sys_status_failed
            health &= ~M.MAV_SYS_STATUS_GEOFENCE
    if v.prearm_ok(now):
        health |= PREARM
    b = v.battery
    return M.MAVLink_sys_status_message(
        present, enabled, health, 250, _i(b.voltage * 1000, 0, 65535), _i(b.current_a * 100, -1, 32767),
        b.remaining_pct, 0, min(c.comm_errors(), 65535), 0, 0, 0, 0, 0, 0, 0)


def gps_raw_int(v: VehicleView, now: float, c: Context) -> MAVLinkMessage:
    lat, lon, alt = v.lat_lon_alt()
    vel = v.state.velocity_ned
    fix = M.GPS_FIX_TYPE_3D_FIX if v.position_ok(now) else M.GPS_FIX_TYPE_NO_FIX
    return M.MAVLink_gps_raw_int_message(
        int(c.unix_time(now) * 1e6) if fix else 0, fix, _i(lat * 1e7, -900000000, 900000000),
        _i(lon * 1e7, -1800000000, 1800000000), _i(alt * 1000, -2**31, 2**31 - 1), 121, 200,
        _i(_hspeed(vel) * 100, 0, 65534), _course_cdeg(vel), c.gps_sats if fix else 0,
        _i(alt * 1000, -2**31, 2**31 - 1), 300, 500, 150, 0, 0)


def home_position(v: VehicleView, now: float, c: Context) -> MAVLinkMessage | None:
    h = v.home()
    if h is None:
        return None
    from flightsim.geodesy import geodetic_to_ned  # local import: only on request
    n, e, d = geodetic_to_ned(v.origin, h.lat_deg, h.lon_deg, h.alt_m)
    return M.MAVLink_home_position_message(
        _i(h.lat_deg * 1e7, -900000000, 900000000), _i(h.lon_deg * 1e7, -1800000000, 1800000000),
        _i(h.alt_m * 1000, -2**31, 2**31 - 1), n, e, d, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
        int(c.unix_time(now) * 1e6))


def gps_global_origin(v: VehicleView, now: float, c: Context) -> MAVLinkMessage | None:
    if v.home() is None:
        return None
    o = v.origin
    return M.MAVLink_gps_global_origin_message(_i(o.lat_deg * 1e7, -900000000, 900000000),
                                               _i(o.lon_deg * 1e7, -1800000000, 1800000000),
                                               _i(o.alt_m * 1000, -2**31, 2**31 - 1), int(c.unix_time(now) * 1e6))


def extended_sys_state(v: VehicleView, now: float, c: Context) -> MAVLinkMessage:
    core = v.landed_state()
    if core is not None:
        landed = core
    elif v.land_complete:
        landed = M.MAV_LANDED_STATE_ON_GROUND
    elif v.is_landing():
        landed = M.MAV_LANDED_STATE_LANDING
    elif v.taking_off():
        landed = M.MAV_LANDED_STATE_TAKEOFF
    else:
        landed = M.MAV_LANDED_STATE_IN_AIR
    return M.MAVLink_extended_sys_state_message(M.MAV_VTOL_STATE_UNDEFINED, landed)


def battery_status(v: VehicleView, now: float, c: Context) -> MAVLinkMessage:
    b = v.battery
    cells = [_i(b.voltage * 1000, 0, 65534)] + [UINT16_MAX] * 9
    return M.MAVLink_battery_status_message(
        0, M.MAV_BATTERY_FUNCTION_UNKNOWN, M.MAV_BATTERY_TYPE_UNKNOWN, INT16_MAX, cells,
        _i(b.current_a * 100, -1, 32767), _i(b.consumed_mah, -1, 2**31 - 1), _i(b.consumed_wh * 36, -1, 2**31 - 1),
        b.remaining_pct, 0, M.MAV_BATTERY_CHARGE_STATE_OK, [0, 0, 0, 0], 0, 0)


def system_time(v: VehicleView, now: float, c: Context) -> MAVLinkMessage:
    unix_us = int(c.unix_time(now) * 1e6) if v.position_ok(now) else 0  # 0 until GPS time is known
    return M.MAVLink_system_time_message(unix_us, v.boot_ms(now))


def ekf_status_report(v: VehicleView, now: float, c: Context) -> MAVLinkMessage:
    ok = v.position_ok(now)
    return M.MAVLink_ekf_status_report_message(EKF_OK if ok else EKF_INIT, 0.02 if ok else 0.5,
                                               0.03 if ok else 1.0, 0.02, 0.03, 0.0, 0.0)


def servo_output_raw(v: VehicleView, now: float, c: Context) -> MAVLinkMessage:
    out = v.state.motor_outputs
    pwm = [_i(1000 + 1000 * float(u), 1000, 2000) for u in out] if v.armed else [1000] * 4
    pwm += [0] * (16 - len(pwm))
    return M.MAVLink_servo_output_raw_message(v.boot_us(now) & 0xFFFFFFFF, 0, *pwm)


def rc_channels(v: VehicleView, now: float, c: Context) -> MAVLinkMessage:
    # SITL's RC defaults: sticks centred, throttle low, ch5=1800 (FLTMODE6).
    ch = [1500, 1500, 1000, 1500, 1800, 1000, 1000, 1800] + [1500] * 8 + [0, 0]
    return M.MAVLink_rc_channels_message(v.boot_ms(now), 16, *ch, 255)


def raw_imu(v: VehicleView, now: float, c: Context) -> MAVLinkMessage:
    a = v.state.accel_body / 9.80665 * 1000.0
    g = v.state.body_rates * 1000.0
    return M.MAVLink_raw_imu_message(v.boot_us(now), *(_i(x, -32768, 32767) for x in a),
                                     *(_i(x, -32768, 32767) for x in g), 200, 0, 400, 0, 4500)


def scaled_imu2(v: VehicleView, now: float, c: Context) -> MAVLinkMessage:
    a = v.state.accel_body / 9.80665 * 1000.0
    g = v.state.body_rates * 1000.0
    return M.MAVLink_scaled_imu2_message(v.boot_ms(now), *(_i(x, -32768, 32767) for x in a),
                                         *(_i(x, -32768, 32767) for x in g), 200, 0, 400, 4500)


def scaled_pressure(v: VehicleView, now: float, c: Context) -> MAVLinkMessage:
    _, _, alt = v.lat_lon_alt()
    press_hpa = 1013.25 * (1.0 - 2.25577e-5 * alt) ** 5.25588
    return M.MAVLink_scaled_pressure_message(v.boot_ms(now), press_hpa, 0.0, 2500, 0)


def power_status(v: VehicleView, now: float, c: Context) -> MAVLinkMessage:
    return M.MAVLink_power_status_message(5000, 0, 0)


def meminfo(v: VehicleView, now: float, c: Context) -> MAVLinkMessage:
    return M.MAVLink_meminfo_message(65535, 65535, 131072)


def mission_current(v: VehicleView, now: float, c: Context) -> MAVLinkMessage:
    fn = getattr(v.ap, "mission_status", None)
    if not callable(fn):
        return M.MAVLink_mission_current_message(0, 0, M.MISSION_STATE_NO_MISSION, 0)
    seq, total, state, mode = fn()
    return M.MAVLink_mission_current_message(seq, total, state, mode)


def nav_controller_output(v: VehicleView, now: float, c: Context) -> MAVLinkMessage:
    pos, _, _, yaw, _ = v.target()
    s = v.state
    bearing = int(round(math.degrees(s.yaw)))
    dist, alt_err = 0, 0.0
    if pos is not None:
        d = np.asarray(pos, dtype=float) - s.position_ned
        if np.all(np.isfinite(d)):
            dist = _i(math.hypot(d[0], d[1]), 0, 65535)
            alt_err = float(-d[2])
            if dist > 0:
                bearing = int(round(math.degrees(math.atan2(d[1], d[0]))))
    return M.MAVLink_nav_controller_output_message(math.degrees(float(s.euler[0])), math.degrees(float(s.euler[1])),
                                                   int(round(math.degrees(s.yaw))), bearing, dist, alt_err, 0.0, 0.0)


def fence_status(v: VehicleView, now: float, c: Context) -> MAVLinkMessage | None:
    fence = getattr(v.ap, "fence", None)
    if fence is None or not fence.enabled:
        return None  # only with FENCE_ENABLE (GCS_MAVLINK::send_fence_status), off by default
    mitigation = M.FENCE_MITIGATE_UNKNOWN
    if fence.avoidance_on():
        mitigation = M.FENCE_MITIGATE_VEL_LIMIT if fence.limiting else M.FENCE_MITIGATE_NONE
    return M.MAVLink_fence_status_message(int(fence.breaches != 0), fence.breach_count, fence.breach_type(),
                                          fence.breach_time_ms, mitigation)


def position_target_local_ned(v: VehicleView, now: float, c: Context) -> MAVLinkMessage | None:
    pos, vel, acc, yaw, yaw_rate = v.target()
    if pos is None and vel is None and acc is None:
        return None  # ArduCopter sends it only in GUIDED
    mask = 0
    def vec(x, bits):  # noqa: E306
        nonlocal mask
        if x is None:
            mask |= bits
            return (0.0, 0.0, 0.0)
        return tuple(float(a) for a in x)
    p = vec(pos, 0x7)
    ve = vec(vel, 0x38)
    a = vec(acc, 0x1C0)
    if yaw is None:
        mask |= 0x400
    if yaw_rate is None:
        mask |= 0x800
    return M.MAVLink_position_target_local_ned_message(v.boot_ms(now), M.MAV_FRAME_LOCAL_NED, mask, *p, *ve, *a,
                                                       float(yaw or 0.0), float(yaw_rate or 0.0))


def position_target_global_int(v: VehicleView, now: float, c: Context) -> MAVLinkMessage | None:
    pos, vel, acc, yaw, yaw_rate = v.target()
    if pos is None:
        return None
    from flightsim.geodesy import ned_to_geodetic
    lat, lon, alt = ned_to_geodetic(v.origin, float(pos[0]), float(pos[1]), float(pos[2]))
    vel = vel if vel is not None else (0.0, 0.0, 0.0)
    acc = acc if acc is not None else (0.0, 0.0, 0.0)
    return M.MAVLink_position_target_global_int_message(
        v.boot_ms(now), M.MAV_FRAME_GLOBAL_INT, 0xC00 if yaw is None else 0x800, _i(lat * 1e7, -900000000, 900000000),
        _i(lon * 1e7, -1800000000, 1800000000), alt, *(float(x) for x in vel), *(float(x) for x in acc),
        float(yaw or 0.0), float(yaw_rate or 0.0))


def simstate(v: VehicleView, now: float, c: Context) -> MAVLinkMessage:
    s = v.state
    lat, lon, _ = v.lat_lon_alt()
    acc = s.accel_body
    return M.MAVLink_simstate_message(float(s.euler[0]), float(s.euler[1]), float(s.euler[2]), *(float(x) for x in acc),
                                      *(float(x) for x in s.body_rates), _i(lat * 1e7, -900000000, 900000000),
                                      _i(lon * 1e7, -1800000000, 1800000000))


def ahrs(v: VehicleView, now: float, c: Context) -> MAVLinkMessage:
    return M.MAVLink_ahrs_message(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def ahrs2(v: VehicleView, now: float, c: Context) -> MAVLinkMessage:
    s = v.state
    lat, lon, alt = v.lat_lon_alt()
    return M.MAVLink_ahrs2_message(float(s.euler[0]), float(s.euler[1]), float(s.euler[2]), alt,
                                   _i(lat * 1e7, -900000000, 900000000), _i(lon * 1e7, -1800000000, 1800000000))


def wind(v: VehicleView, now: float, c: Context) -> MAVLinkMessage:
    return M.MAVLink_wind_message(0.0, 0.0, 0.0)


def vibration(v: VehicleView, now: float, c: Context) -> MAVLinkMessage:
    return M.MAVLink_vibration_message(v.boot_us(now), 0.01, 0.01, 0.01, 0, 0, 0)


def autopilot_version(v: VehicleView, now: float, c: Context) -> MAVLinkMessage:
    return M.MAVLink_autopilot_version_message(
        CAPABILITIES, FLIGHT_SW_VERSION, 0, 0, 0, FW_GIT_HASH, b"\0" * 8, b"\0" * 8, 0, 0, 0, b"\0" * 18)


BUILDERS: dict[int, Callable[[VehicleView, float, Context], MAVLinkMessage | None]] = {
    M.MAVLINK_MSG_ID_ATTITUDE: attitude,
    M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: attitude_quaternion,
    M.MAVLINK_MSG_ID_ATTITUDE_TARGET: attitude_target,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: local_position_ned,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: global_position_int,
    M.MAVLINK_MSG_ID_VFR_HUD: vfr_hud,
    M.MAVLINK_MSG_ID_SYS_STATUS: sys_status,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: gps_raw_int,
    M.MAVLINK_MSG_ID_HOME_POSITION: home_position,
    M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: gps_global_origin,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: extended_sys_state,
    M.MAVLINK_MSG_ID_BATTERY_STATUS: battery_status,
    M.MAVLINK_MSG_ID_SYSTEM_TIME: system_time,
    M.MAVLINK_MSG_ID_EKF_STATUS_REPORT: ekf_status_report,
    M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: servo_output_raw,
    M.MAVLINK_MSG_ID_RC_CHANNELS: rc_channels,
    M.MAVLINK_MSG_ID_RAW_IMU: raw_imu,
    M.MAVLINK_MSG_ID_SCALED_IMU2: scaled_imu2,
    M.MAVLINK_MSG_ID_SCALED_PRESSURE: scaled_pressure,
    M.MAVLINK_MSG_ID_POWER_STATUS: power_status,
    M.MAVLINK_MSG_ID_MEMINFO: meminfo,
    M.MAVLINK_MSG_ID_MISSION_CURRENT: mission_current,
    M.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT: nav_controller_output,
    M.MAVLINK_MSG_ID_FENCE_STATUS: fence_status,
    M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: position_target_local_ned,
    M.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT: position_target_global_int,
    M.MAVLINK_MSG_ID_SIMSTATE: simstate,
    M.MAVLINK_MSG_ID_AHRS: ahrs,
    M.MAVLINK_MSG_ID_AHRS2: ahrs2,
    M.MAVLINK_MSG_ID_WIND: wind,
    M.MAVLINK_MSG_ID_VIBRATION: vibration,
    M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: autopilot_version,
}

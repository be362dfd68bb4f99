"""Telemetry streams: ArduCopter's stream groups and a per-link message-interval scheduler.

Copter's default for every SRx_* group is 0 Hz: nothing but HEARTBEAT is sent until a client asks
with REQUEST_DATA_STREAM (a whole group) or MAV_CMD_SET_MESSAGE_INTERVAL (one message). Rates are
per link, and every timer runs in simulated seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from autopilot_bridge.mavlink.dialect import mavlink

M = mavlink

# ArduCopter 4.6 STREAM_*_msgs, restricted to the messages this emulator builds (others are absent).
STREAM_GROUPS: dict[str, tuple[int, ...]] = {
    "RAW_SENS": (M.MAVLINK_MSG_ID_RAW_IMU, M.MAVLINK_MSG_ID_SCALED_IMU2, M.MAVLINK_MSG_ID_SCALED_IMU3,
                 M.MAVLINK_MSG_ID_SCALED_PRESSURE, M.MAVLINK_MSG_ID_SCALED_PRESSURE2,
                 M.MAVLINK_MSG_ID_SCALED_PRESSURE3),
    "EXT_STAT": (M.MAVLINK_MSG_ID_SYS_STATUS, M.MAVLINK_MSG_ID_POWER_STATUS, M.MAVLINK_MSG_ID_MEMINFO,
                 M.MAVLINK_MSG_ID_MISSION_CURRENT, M.MAVLINK_MSG_ID_GPS_RAW_INT,
                 M.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT, M.MAVLINK_MSG_ID_FENCE_STATUS,
                 M.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT),
    "RC_CHAN": (M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, M.MAVLINK_MSG_ID_RC_CHANNELS),
    "RAW_CTRL": (),
    "POSITION": (M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED),
    "EXTRA1": (M.MAVLINK_MSG_ID_ATTITUDE, M.MAVLINK_MSG_ID_SIMSTATE, M.MAVLINK_MSG_ID_AHRS2,
               M.MAVLINK_MSG_ID_PID_TUNING),
    "EXTRA2": (M.MAVLINK_MSG_ID_VFR_HUD,),
    "EXTRA3": (M.MAVLINK_MSG_ID_AHRS, M.MAVLINK_MSG_ID_SYSTEM_TIME, M.MAVLINK_MSG_ID_WIND,
               M.MAVLINK_MSG_ID_BATTERY_STATUS, M.MAVLINK_MSG_ID_EKF_STATUS_REPORT,
               M.MAVLINK_MSG_ID_VIBRATION),
    "PARAMS": (),
    "ADSB": (),
}
# GCS_MAVLINK::handle_request_data_stream: MAV_DATA_STREAM id -> group. ALL sets every group
# before PARAMS in ArduPilot's enum order (so neither PARAMS nor ADSB).
DATA_STREAM_GROUPS: dict[int, tuple[str, ...]] = {
    M.MAV_DATA_STREAM_ALL: ("RAW_SENS", "EXT_STAT", "RC_CHAN", "RAW_CTRL", "POSITION", "EXTRA1", "EXTRA2", "EXTRA3"),
    M.MAV_DATA_STREAM_RAW_SENSORS: ("RAW_SENS",),
    M.MAV_DATA_STREAM_EXTENDED_STATUS: ("EXT_STAT",),
    M.MAV_DATA_STREAM_RC_CHANNELS: ("RC_CHAN",),
    M.MAV_DATA_STREAM_RAW_CONTROLLER: ("RAW_CTRL",),
    M.MAV_DATA_STREAM_POSITION: ("POSITION",),
    M.MAV_DATA_STREAM_EXTRA1: ("EXTRA1",),
    M.MAV_DATA_STREAM_EXTRA2: ("EXTRA2",),
    M.MAV_DATA_STREAM_EXTRA3: ("EXTRA3",),
}
GROUP_OF: dict[int, str] = {mid: g for g, ids in STREAM_GROUPS.items() for mid in ids}

# Messages that exist only on request (SET_MESSAGE_INTERVAL / REQUEST_MESSAGE), beyond the groups.
ON_REQUEST: tuple[int, ...] = (
    M.MAVLINK_MSG_ID_HEARTBEAT, M.MAVLINK_MSG_ID_HOME_POSITION, M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED,
    M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, M.MAVLINK_MSG_ID_ATTITUDE_TARGET,
)
KNOWN_IDS: frozenset[int] = frozenset(GROUP_OF) | frozenset(ON_REQUEST)

_EPS = 1e-6  # sim-time comparisons: the clock is a sum of dt steps
MIN_INTERVAL_MS = 3  # set_ap_message_interval: at most 80% of the 2.5 ms main loop


@dataclass(slots=True)
class LinkStreams:
    """Intervals (s) of the messages streamed on one link, and when each is next due."""

    interval: dict[int, float] = field(default_factory=dict)
    next_due: dict[int, float] = field(default_factory=dict)
    group_rate: dict[str, float] = field(default_factory=dict)  # last REQUEST_DATA_STREAM rate, Hz
    earliest: float = math.inf

    def set_interval(self, msgid: int, interval_s: float | None, now_s: float) -> None:
        """Start (first copy at the next update), re-time, or stop (None) one message."""
        if interval_s is None or interval_s <= 0.0:
            self.interval.pop(msgid, None)
            self.next_due.pop(msgid, None)
        else:
            old = self.next_due.get(msgid)
            self.interval[msgid] = interval_s
            # A re-sent identical request (MAVProxy every 15 s) must not add an extra copy.
            self.next_due[msgid] = now_s if old is None else min(old, now_s + interval_s)
        self._recompute()

    def set_group_rate(self, group: str, rate_hz: float, now_s: float) -> None:
        """REQUEST_DATA_STREAM: re-set the interval of every message of the group.

        As ArduPilot: whole milliseconds (1000 / rate), never faster than 80% of the 400 Hz main loop.
        """
        self.group_rate[group] = rate_hz
        interval = max(int(1000.0 // rate_hz), MIN_INTERVAL_MS) / 1000.0 if rate_hz > 0 else None
        for mid in STREAM_GROUPS[group]:
            self.set_interval(mid, interval, now_s)

    def default_interval(self, msgid: int) -> float | None:
        """Interval 0 in SET_MESSAGE_INTERVAL means 'default': the group's stream rate."""
        rate = self.group_rate.get(GROUP_OF.get(msgid, ""), 0.0)
        return max(int(1000.0 // rate), MIN_INTERVAL_MS) / 1000.0 if rate > 0 else None

    def due(self, now_s: float) -> list[int]:
        """Message ids due now, in id order; advances their next due time."""
        if now_s + _EPS < self.earliest:
            return []
        out = []
        for mid, t in self.next_due.items():
            if t <= now_s + _EPS:
                out.append(mid)
                nxt = t + self.interval[mid]
                self.next_due[mid] = nxt if nxt > now_s + _EPS else now_s + self.interval[mid]
        self._recompute()
        return out

    def rebase(self, now_s: float) -> None:
        """The clock jumped: everything streamed becomes due now."""
        for mid in self.next_due:
            self.next_due[mid] = now_s
        self._recompute()

    def _recompute(self) -> None:
        self.earliest = min(self.next_due.values(), default=math.inf)

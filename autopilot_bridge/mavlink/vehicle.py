"""The vehicle component: one autopilot's MAVLink face (compid 1 on its sysid).

Heartbeat fields (MAVLINK.md §2 and the 4.7 observations), streams per link in sim time,
REQUEST_DATA_STREAM groups, commands, GUIDED setpoints, parameters, mission, TIMESYNC, HOME_POSITION
on change, STATUSTEXT from the core, and the GCS-failsafe heartbeat feed.
"""

from __future__ import annotations

import logging
import math
from typing import Any, Callable

from autopilot_bridge.mavlink import commands
from autopilot_bridge.mavlink.component import Component
from autopilot_bridge.mavlink.dialect import MAVLinkMessage, mavlink
from autopilot_bridge.mavlink.guided import GuidedInput
from autopilot_bridge.mavlink.links import Link
from autopilot_bridge.mavlink.mission import MissionProtocol
from autopilot_bridge.mavlink.params import ParamProtocol
from autopilot_bridge.mavlink.streams import DATA_STREAM_GROUPS, LinkStreams
from autopilot_bridge.mavlink.telemetry import BUILDERS, Context
from autopilot_bridge.mavlink.view import VehicleView
from autopilot_bridge.parameters import ParameterStore
from flightsim.geodesy import GeoPoint, geodetic_to_ned

log = logging.getLogger(__name__)
M = mavlink

# Observed on ArduCopter 4.7 SITL: GUIDED_ENABLED is set even in STABILIZE, so 89 / 217.
BASE_MODE_DISARMED = (M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_GUIDED_ENABLED
                      | M.MAV_MODE_FLAG_STABILIZE_ENABLED | M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED)
TIMESYNC_INTERVAL_S = 10.0
BATTERY_DT_S = 0.1
HOUSEKEEPING_DT_S = 0.01  # status texts, home changes, TIMESYNC, parameter streaming
INIT_TIME_S = 1.0  # HEARTBEAT says BOOT until the vehicle has run this long
GCS_TYPES = ("HEARTBEAT", "RC_CHANNELS_OVERRIDE", "MANUAL_CONTROL")
FTP_NAK, FTP_ERR_FILE_NOT_FOUND = 129, 10


class VehicleComponent(Component):
    def __init__(self, autopilot: Any, params: ParameterStore, *, sysid: int, origin: GeoPoint,
                 unix_time: Callable[[float], float], comm_errors: Callable[[], int] = lambda: 0) -> None:
        super().__init__(sysid, M.MAV_COMP_ID_AUTOPILOT1)
        self.store = params
        self.origin = origin
        self.ctx = Context(sysid, unix_time, comm_errors, gps_sats=int(params.get("SIM_GPS_NUMSATS", 10) or 10))
        self.params = ParamProtocol(params, self)
        self.mission = MissionProtocol(self)
        self.streams: dict[int, LinkStreams] = {}
        self._links: dict[int, Link] = {}
        self.bind(autopilot)

    def bind(self, autopilot: Any) -> None:
        """Attach (or, after an episode reset, re-attach) the autopilot this face speaks for."""
        self.ap = autopilot
        self.view = VehicleView(autopilot, self.origin)
        self.guided = GuidedInput(autopilot, self.origin)
        self._last_home: object = None
        self._next_timesync = 0.0
        self._next_battery = 0.0
        self._next_house = -1.0
        if hasattr(self, "mission"):  # a rebooted core keeps the stored mission, as ArduPilot's storage
            self.mission.resend_to_core()

    # --- heartbeat ----------------------------------------------------------------------------
    def base_mode(self) -> int:
        return BASE_MODE_DISARMED | (M.MAV_MODE_FLAG_SAFETY_ARMED if self.view.armed else 0)

    def system_status(self, now: float) -> int:
        core = self.view.system_status(now)
        if core is not None:
            return core
        if self.view.failsafe():
            return M.MAV_STATE_CRITICAL
        if now - float(getattr(self.ap, "boot_time_s", 0.0)) < INIT_TIME_S:
            return M.MAV_STATE_BOOT
        if self.view.land_complete:
            return M.MAV_STATE_STANDBY
        return M.MAV_STATE_ACTIVE

    def heartbeat(self) -> MAVLinkMessage:
        now = self.endpoint.now_s if self.endpoint is not None else 0.0
        return M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA, self.base_mode(),
                                           self.view.mode, self.system_status(now), 3)

    # --- links and streams --------------------------------------------------------------------
    def on_link_added(self, link: Link, now_s: float) -> None:
        self._links[link.index] = link
        self.streams[link.index] = LinkStreams()

    def on_link_closed(self, link: Link) -> None:
        self._links.pop(link.index, None)
        self.streams.pop(link.index, None)
        self.params.link_closed(link)

    def on_time_reset(self, now_s: float) -> None:
        for st in self.streams.values():
            st.rebase(now_s)
        self._next_timesync = now_s
        self._next_battery = now_s
        self._next_house = now_s

    def streams_of(self, link: Link) -> LinkStreams:
        return self.streams.setdefault(link.index, LinkStreams())

    def set_interval(self, link: Link, msgid: int, interval_s: float | None, now: float) -> None:
        if msgid == M.MAVLINK_MSG_ID_HEARTBEAT:
            if self.endpoint is not None:
                self.endpoint.set_heartbeat_interval(link, interval_s)
            return
        self.streams_of(link).set_interval(msgid, interval_s, now)

    def get_interval(self, link: Link, msgid: int) -> float | None:
        if msgid == M.MAVLINK_MSG_ID_HEARTBEAT:
            return self.endpoint.heartbeat_interval(link) if self.endpoint is not None else None
        return self.streams_of(link).interval.get(msgid)

    def can_build(self, msgid: int, now: float) -> bool:
        return msgid == M.MAVLINK_MSG_ID_HEARTBEAT or msgid in BUILDERS

    def build(self, msgid: int, now: float) -> MAVLinkMessage | None:
        if msgid == M.MAVLINK_MSG_ID_HEARTBEAT:
            return self.heartbeat()
        b = BUILDERS.get(msgid)
        return b(self.view, now, self.ctx) if b is not None else None

    def send_now(self, msgid: int, link: Link | None, now: float) -> None:
        m = self.build(msgid, now)
        if m is not None:
            self.send(m, link)

    def send_home(self, link: Link | None, now: float) -> None:
        self.send_now(M.MAVLINK_MSG_ID_HOME_POSITION, link, now)
        self.send_now(M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN, link, now)

    # --- periodic -----------------------------------------------------------------------------
    def update(self, now_s: float) -> None:
        if now_s >= self._next_house or self.params.busy:
            self._housekeeping(now_s)
        built: dict[int, MAVLinkMessage | None] = {}
        for idx, st in self.streams.items():
            if now_s + 1e-6 < st.earliest:
                continue
            link = self._links.get(idx)
            for mid in st.due(now_s):
                if mid not in built:
                    built[mid] = self.build(mid, now_s)
                m = built[mid]
                if m is not None and link is not None:
                    self.send(m, link)

    def _housekeeping(self, now_s: float) -> None:
        """At HOUSEKEEPING_DT_S (ArduPilot's texts and home go out from its 50-400 Hz send loop)."""
        self._next_house = now_s + HOUSEKEEPING_DT_S
        if now_s >= self._next_battery:
            self._next_battery = now_s + BATTERY_DT_S
            self.view.battery.update(now_s, self.view.throttle())
        for severity, text in self.ap.pop_statustexts():
            self.send_text(severity, text)
        reached = getattr(self.ap, "mission_reached", None)
        while reached:  # AUTO reached a command: MISSION_ITEM_REACHED to every link (after its text)
            self.send(M.MAVLink_mission_item_reached_message(reached.pop(0)))
        if self.view.home() is not None:
            version = self.view.home_version()
            if version != self._last_home:  # set or moved (arming resets home)
                self._last_home = version
                self.send_home(None, now_s)
        if now_s >= self._next_timesync:
            self._next_timesync = now_s + TIMESYNC_INTERVAL_S
            self.send(M.MAVLink_timesync_message(0, self._time_ns(now_s)))
        self.params.update()

    def _time_ns(self, now_s: float) -> int:
        return self.view.boot_us(now_s) * 1000

    # --- incoming -----------------------------------------------------------------------------
    def handle_message(self, msg: MAVLinkMessage, link: Link, now_s: float) -> None:
        t = msg.get_type()
        if t in GCS_TYPES and msg.get_srcSystem() == int(self.store.get("SYSID_MYGCS", 255) or 255):
            self._gcs_seen(now_s)
            if t == "RC_CHANNELS_OVERRIDE" and hasattr(self.ap, "set_rc"):
                self.ap.set_rc([getattr(msg, f"chan{i}_raw") for i in range(1, 9)])
        if t in GCS_TYPES:
            return
        if t in ("COMMAND_LONG", "COMMAND_INT"):
            commands.handle_command(self, msg, link, now_s)
        elif t == "SET_POSITION_TARGET_LOCAL_NED":
            self.guided.handle_local(msg)
        elif t == "SET_POSITION_TARGET_GLOBAL_INT":
            self.guided.handle_global(msg)
        elif t == "SET_ATTITUDE_TARGET":
            self.guided.handle_attitude(msg)
        elif t == "MISSION_SET_CURRENT":
            self._mission_set_current(int(msg.seq))
        elif t == "SET_MODE":
            commands.set_mode_common(self, msg.base_mode, msg.custom_mode)  # no ACK in 4.6
        elif t == "REQUEST_DATA_STREAM":
            self._request_data_stream(msg, link, now_s)
        elif t == "TIMESYNC":
            if msg.tc1 == 0:  # a request; tc1 = 0 would read as one too, so never reply 0
                self.send(M.MAVLink_timesync_message(max(1, self._time_ns(now_s)), msg.ts1), link)
        elif t == "FILE_TRANSFER_PROTOCOL":
            self._ftp_nak(msg, link)
        elif self.params.handle(msg, link) or self.mission.handle(msg, link):
            pass

    def _mission_set_current(self, seq: int) -> None:
        """MISSION_SET_CURRENT: AUTO flies from ``seq`` (at once when in AUTO), MISSION_CURRENT says so."""
        fn = getattr(self.ap, "set_mission_current", None)
        if callable(fn) and fn(seq):
            self.send_now(M.MAVLINK_MSG_ID_MISSION_CURRENT, None, self.endpoint.now_s if self.endpoint else 0.0)

    def _gcs_seen(self, now_s: float) -> None:
        for name in ("gcs_heartbeat", "note_gcs_heartbeat", "gcs_seen"):
            fn = getattr(self.ap, name, None)
            if callable(fn):
                fn(now_s)
                return

    def _request_data_stream(self, msg: MAVLinkMessage, link: Link, now_s: float) -> None:
        """``handle_request_data_stream``: start 0 -> off, 1 -> rate; resets every message of the group."""
        if msg.start_stop == 0:
            rate = 0.0
        elif msg.start_stop == 1:
            rate = float(msg.req_message_rate)
        else:
            return
        groups = DATA_STREAM_GROUPS.get(int(msg.req_stream_id))
        if groups is None:
            return
        st = self.streams_of(link)
        for g in groups:
            st.set_group_rate(g, rate, now_s)

    def _ftp_nak(self, msg: MAVLinkMessage, link: Link) -> None:
        """MAVFTP is not offered: NAK every request (FileNotFound) so MAVProxy falls back at once."""
        p = bytes(msg.payload)
        if len(p) < 12:
            return
        seq = int.from_bytes(p[0:2], "little")
        session, opcode = p[2], p[3]
        if opcode in (128, 129):  # ACK/NAK are replies, never answered
            return
        reply = bytearray(251)
        reply[0:2] = ((seq + 1) & 0xFFFF).to_bytes(2, "little")
        reply[2] = session
        reply[3] = FTP_NAK
        reply[4] = 1  # size
        reply[5] = opcode  # req_opcode
        reply[12] = FTP_ERR_FILE_NOT_FOUND
        self.send(M.MAVLink_file_transfer_protocol_message(0, msg.get_srcSystem(), msg.get_srcComponent(),
                                                           list(reply)), link)

    # --- geodesy for commands -----------------------------------------------------------------
    def global_to_ned(self, lat_e7: int, lon_e7: int, alt: float, frame: int) -> tuple[float, float, float] | None:
        if frame in (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT):
            amsl = alt
        elif frame in (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
            home = self.view.home() or self.origin
            amsl = home.alt_m + alt
        elif frame in (M.MAV_FRAME_GLOBAL_TERRAIN_ALT, M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT):
            amsl = self.origin.alt_m + alt
        else:
            return None
        if not math.isfinite(amsl):
            return None
        return geodetic_to_ned(self.origin, lat_e7 * 1e-7, lon_e7 * 1e-7, amsl)

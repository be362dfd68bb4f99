"""The mission protocol (``MissionItemProtocol.cpp``) for mission, fence and rally (types 0/1/2).

A fresh vehicle has count 0. Downloads: MISSION_REQUEST_LIST -> MISSION_COUNT, then one
MISSION_ITEM_INT per MISSION_REQUEST_INT (or MISSION_ITEM per MISSION_REQUEST); the GCS's final
MISSION_ACK is ignored. Uploads: MISSION_COUNT -> MISSION_REQUEST_INT for each item -> MISSION_ACK
ACCEPTED (count 0: immediate ACK). MISSION_CLEAR_ALL -> ACK. Each new mission (type 0) goes to the
core as MissionCommands, which AUTO flies (modes/auto.py); fence and rally items are stored only.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from autopilot_bridge.mavlink.dialect import MAVLinkMessage, mavlink
from autopilot_bridge.mission_items import MissionCommand

if TYPE_CHECKING:
    from autopilot_bridge.mavlink.component import Component
    from autopilot_bridge.mavlink.links import Link

M = mavlink
TYPES = (M.MAV_MISSION_TYPE_MISSION, M.MAV_MISSION_TYPE_FENCE, M.MAV_MISSION_TYPE_RALLY)
MAX_ITEMS = 724  # SITL's storage for a 4.6 copter mission


@dataclass(slots=True)
class _Upload:
    link: "Link"
    sysid: int
    compid: int
    count: int
    items: list[MAVLinkMessage] = field(default_factory=list)


class MissionProtocol:
    def __init__(self, component: "Component") -> None:
        self.comp = component
        self.items: dict[int, list[MAVLinkMessage]] = {t: [] for t in TYPES}
        self._uploads: dict[int, _Upload] = {}

    def resend_to_core(self) -> None:
        self._changed(M.MAV_MISSION_TYPE_MISSION)

    def _changed(self, mtype: int) -> None:
        """The mission (type 0) changed: hand the core its commands (a core without AUTO ignores them)."""
        if mtype != M.MAV_MISSION_TYPE_MISSION:
            return
        set_mission = getattr(getattr(self.comp, "ap", None), "set_mission", None)
        if callable(set_mission):
            set_mission([to_command(it) for it in self.items[mtype]])

    def _ack(self, src: MAVLinkMessage, link: "Link", result: int, mtype: int) -> None:
        self.comp.send(M.MAVLink_mission_ack_message(src.get_srcSystem(), src.get_srcComponent(), result, mtype), link)

    def _request(self, up: _Upload, mtype: int) -> None:
        self.comp.send(M.MAVLink_mission_request_int_message(up.sysid, up.compid, len(up.items), mtype), up.link)

    def handle(self, msg: MAVLinkMessage, link: "Link") -> bool:
        t = msg.get_type()
        if t not in ("MISSION_REQUEST_LIST", "MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_COUNT",
                     "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_CLEAR_ALL", "MISSION_ACK"):
            return False
        mtype = int(getattr(msg, "mission_type", 0))
        if t == "MISSION_ACK":
            return True  # the GCS's closing ack: nothing to do
        if t == "MISSION_CLEAR_ALL":
            if mtype == M.MAV_MISSION_TYPE_ALL:
                for k in self.items:
                    self.items[k] = []
                    self._changed(k)
            elif mtype in self.items:
                self.items[mtype] = []
                self._changed(mtype)
            else:
                self._ack(msg, link, M.MAV_MISSION_UNSUPPORTED, mtype)
                return True
            self._uploads.pop(mtype, None)
            self._ack(msg, link, M.MAV_MISSION_ACCEPTED, mtype)
            return True
        if mtype not in self.items:
            self._ack(msg, link, M.MAV_MISSION_UNSUPPORTED, mtype)
            return True
        if t == "MISSION_REQUEST_LIST":
            self.comp.send(M.MAVLink_mission_count_message(msg.get_srcSystem(), msg.get_srcComponent(),
                                                           len(self.items[mtype]), mtype), link)
        elif t in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            self._send_item(msg, link, mtype, as_int=t == "MISSION_REQUEST_INT")
        elif t == "MISSION_COUNT":
            count = int(msg.count)
            if count == 0:
                self.items[mtype] = []
                self._changed(mtype)
                self._uploads.pop(mtype, None)
                self._ack(msg, link, M.MAV_MISSION_ACCEPTED, mtype)
            elif count > MAX_ITEMS:
                self._ack(msg, link, M.MAV_MISSION_NO_SPACE, mtype)
            else:
                up = self._uploads[mtype] = _Upload(link, msg.get_srcSystem(), msg.get_srcComponent(), count)
                self._request(up, mtype)
        else:  # MISSION_ITEM_INT / MISSION_ITEM
            up = self._uploads.get(mtype)
            if up is None:
                return True  # not uploading: ignore as ArduPilot does outside a transfer
            if int(msg.seq) != len(up.items):
                self._request(up, mtype)  # out of sequence: ask again for the one we need
                return True
            up.items.append(msg)
            if len(up.items) < up.count:
                self._request(up, mtype)
            else:
                self.items[mtype] = up.items
                del self._uploads[mtype]
                self._changed(mtype)
                self._ack(msg, link, M.MAV_MISSION_ACCEPTED, mtype)
        return True

    def _send_item(self, msg: MAVLinkMessage, link: "Link", mtype: int, *, as_int: bool) -> None:
        seq = int(msg.seq)
        items = self.items[mtype]
        if not 0 <= seq < len(items):
            self._ack(msg, link, M.MAV_MISSION_INVALID_SEQUENCE, mtype)
            return
        it = items[seq]
        x, y = it.x, it.y
        is_int = it.get_type() == "MISSION_ITEM_INT"
        if as_int:
            xi = int(x) if is_int else int(round(x * 1e7))
            yi = int(y) if is_int else int(round(y * 1e7))
            out = M.MAVLink_mission_item_int_message(msg.get_srcSystem(), msg.get_srcComponent(), seq, it.frame,
                                                     it.command, 0, it.autocontinue, it.param1, it.param2, it.param3,
                                                     it.param4, xi, yi, it.z, mtype)
        else:
            xf = x * 1e-7 if is_int else x
            yf = y * 1e-7 if is_int else y
            out = M.MAVLink_mission_item_message(msg.get_srcSystem(), msg.get_srcComponent(), seq, it.frame,
                                                 it.command, 0, it.autocontinue, it.param1, it.param2, it.param3,
                                                 it.param4, xf, yf, it.z, mtype)
        self.comp.send(out, link)


def to_command(it: MAVLinkMessage) -> MissionCommand:
    """MISSION_ITEM(_INT) -> MissionCommand (lat/lon in degrees whichever message carried them)."""
    is_int = it.get_type() == "MISSION_ITEM_INT"
    lat = float(it.x) * 1e-7 if is_int else float(it.x)
    lon = float(it.y) * 1e-7 if is_int else float(it.y)
    return MissionCommand(int(it.seq), int(it.command), int(it.frame), float(it.param1), float(it.param2),
                          float(it.param3), float(it.param4), lat, lon, float(it.z))

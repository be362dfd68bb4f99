"""The parameter protocol (``GCS_Param.cpp``) over one vehicle's ParameterStore (MAVLINK.md §7).

- PARAM_REQUEST_LIST: the banner texts, then every parameter as PARAM_VALUE (param_count = total,
  param_index 0..N-1), a few per update and never more than the link can take (ArduPilot uses at
  most 30% of the link; on UDP it sends about 5 per scheduler tick).
- PARAM_REQUEST_READ by index (!= -1) or by name; an unknown one gets no reply.
- PARAM_SET: unknown name or NaN/Inf -> no reply; read-only -> "Param write denied (X)" and the
  old value; otherwise stored, saved, and echoed to *every* link with param_index 65535.
Values are C-cast floats (PARAM_FLOAT capability).
"""

from __future__ import annotations

import logging
import math
from collections import deque
from typing import TYPE_CHECKING

from autopilot_bridge.mavlink.dialect import BANNER, MAVLinkMessage, mavlink
from autopilot_bridge.parameters import ParameterError, ParameterStore

if TYPE_CHECKING:
    from autopilot_bridge.mavlink.component import Component
    from autopilot_bridge.mavlink.links import Link

log = logging.getLogger(__name__)
M = mavlink
PARAMS_PER_UPDATE = 5
MIN_TXSPACE = 4096  # bytes a link must have free before another PARAM_VALUE is queued on it


def _name(raw: object) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return str(raw).split("\0", 1)[0]


class ParamProtocol:
    def __init__(self, store: ParameterStore, component: "Component", frame_text: str = "Frame: QUAD/X") -> None:
        self.store = store
        self.comp = component
        self.frame_text = frame_text
        self._pending: dict[int, tuple["Link", deque[int]]] = {}  # link index -> indices still to send

    def value_msg(self, name: str, index: int) -> MAVLinkMessage:
        d = self.store.definition(name)
        return M.MAVLink_param_value_message(name.encode("ascii"), float(self.store[name]), d.ptype,
                                             len(self.store), index)

    def handle(self, msg: MAVLinkMessage, link: "Link") -> bool:
        t = msg.get_type()
        if t == "PARAM_REQUEST_LIST":
            self.comp.send_text(M.MAV_SEVERITY_INFO, BANNER, link)
            self.comp.send_text(M.MAV_SEVERITY_INFO, self.frame_text, link)
            self._pending[link.index] = (link, deque(range(len(self.store))))
        elif t == "PARAM_REQUEST_READ":
            idx = int(msg.param_index)
            name = self.store.name_at(idx) if idx != -1 else _name(msg.param_id)
            if name is None or name not in self.store:
                return True  # unknown: ArduPilot sends nothing
            self.comp.send(self.value_msg(name, self.store.index_of(name)), link)
        elif t == "PARAM_SET":
            self._set(msg, link)
        else:
            return False
        return True

    def _set(self, msg: MAVLinkMessage, link: "Link") -> None:
        name = _name(msg.param_id)
        value = float(msg.param_value)
        if name not in self.store or not math.isfinite(value):
            return  # no reply, as ArduPilot
        if self.store.definition(name).readonly:
            self.comp.send_text(M.MAV_SEVERITY_WARNING, f"Param write denied ({name})")
            self.comp.send(self.value_msg(name, self.store.index_of(name)), link)
            return
        try:
            self.store.set(name, value)
        except ParameterError as exc:
            log.info("PARAM_SET %s refused: %s", name, exc)
            return
        except OSError as exc:  # the value is set; only saving failed
            log.warning("PARAM_SET %s: could not save: %s", name, exc)
        self.comp.send(self.value_msg(name, 65535))  # echo to every link

    def update(self) -> None:
        if not self._pending:
            return
        for key in list(self._pending):
            link, queue = self._pending[key]
            n = 0
            while queue and n < PARAMS_PER_UPDATE and link.txspace() >= MIN_TXSPACE and not link.closed:
                i = queue.popleft()
                name = self.store.name_at(i)
                if name is not None:
                    self.comp.send(self.value_msg(name, i), link)
                n += 1
            if not queue or link.closed:
                del self._pending[key]

    def link_closed(self, link: "Link") -> None:
        self._pending.pop(link.index, None)

    @property
    def busy(self) -> bool:
        return bool(self._pending)

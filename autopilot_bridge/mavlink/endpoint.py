"""The MAVLink endpoint: links + routing + components + the telemetry log.

One endpoint per SITL process. The simulation loop calls :meth:`Endpoint.poll` (read every socket,
route each message) and :meth:`Endpoint.update` (components send what is due at the simulated
time). HEARTBEATs go out at 1 Hz per link in component order, so the chaser's (sysid 1) always
precedes the intruder's (sysid 2) in each cycle: pymavlink and MAVProxy lock onto the first vehicle
heartbeat they see.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Callable

from autopilot_bridge.mavlink.component import Component
from autopilot_bridge.mavlink.dialect import MAVLinkMessage, target_of
from autopilot_bridge.mavlink.links import Link, LinkSet
from autopilot_bridge.mavlink.tlog import TlogWriter

log = logging.getLogger(__name__)

HEARTBEAT_INTERVAL_S = 1.0


@dataclass(slots=True)
class EndpointStats:
    dispatched: int = 0
    dropped_own: int = 0  # packets carrying one of our own (sysid, compid): loops
    handler_errors: int = 0  # a component raised on a message (logged, never fatal)


class Endpoint:
    def __init__(self, links: LinkSet, *, tlog: TlogWriter | None = None,
                 unix_time: Callable[[float], float] | None = None) -> None:
        """``unix_time(sim_s)`` maps simulated time to the Unix time written to the tlog."""
        self.links = links
        self.tlog = tlog
        self.unix_time = unix_time or (lambda s: s)
        self.components: list[Component] = []
        self.stats = EndpointStats()
        self.now_s = 0.0
        self._own: set[tuple[int, int]] = set()
        self._hb_interval: dict[int, float] = {}  # link index -> s (None = off)
        self._hb_due: dict[int, float] = {}
        self._statustext_id = 0
        links.on_link_added = self._link_added
        links.on_link_closed = self._link_closed
        for link in links.links:  # links opened before we were attached
            self._link_added(link)

    # --- components ---------------------------------------------------------------------------
    def add(self, component: Component) -> Component:
        self.components.append(component)
        self._own.add((component.sysid, component.compid))
        component.attach(self)
        for link in self.links.links:
            component.on_link_added(link, self.now_s)
        return component

    def component(self, sysid: int, compid: int) -> Component | None:
        return next((c for c in self.components if c.sysid == sysid and c.compid == compid), None)

    def next_statustext_id(self) -> int:
        self._statustext_id = self._statustext_id % 65535 + 1
        return self._statustext_id

    # --- links --------------------------------------------------------------------------------
    def _link_added(self, link: Link) -> None:
        self._hb_interval[link.index] = HEARTBEAT_INTERVAL_S
        self._hb_due[link.index] = self.now_s
        for c in self.components:
            c.on_link_added(link, self.now_s)

    def _link_closed(self, link: Link) -> None:
        self._hb_interval.pop(link.index, None)
        self._hb_due.pop(link.index, None)
        for c in self.components:
            c.on_link_closed(link)

    def set_heartbeat_interval(self, link: Link, interval_s: float | None) -> None:
        if interval_s is None or interval_s <= 0:
            self._hb_interval.pop(link.index, None)
            self._hb_due.pop(link.index, None)
        else:
            self._hb_interval[link.index] = interval_s
            self._hb_due.setdefault(link.index, self.now_s)

    def heartbeat_interval(self, link: Link) -> float | None:
        return self._hb_interval.get(link.index)

    # --- receive ------------------------------------------------------------------------------
    def poll(self, timeout: float = 0.0) -> int:
        return self.links.poll(timeout, self._dispatch)

    def _dispatch(self, link: Link, msg: MAVLinkMessage) -> None:
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if src in self._own:
            self.stats.dropped_own += 1
            return
        if self.tlog is not None:
            self.tlog.write(self.unix_time(self.now_s), bytes(msg.get_msgbuf()), link.index)
        try:
            ts, tc = target_of(msg)
        except Exception:  # noqa: BLE001
            self.stats.handler_errors += 1
            return
        self.stats.dispatched += 1
        for c in self.components:
            if not c.accepts(ts, tc):
                continue
            try:
                c.handle_message(msg, link, self.now_s)
            except Exception:  # noqa: BLE001 - hostile input must never stop the simulation
                self.stats.handler_errors += 1
                log.warning("%s:%s failed on %s", c.sysid, c.compid, msg.get_type(), exc_info=True)

    # --- send ---------------------------------------------------------------------------------
    def send(self, component: Component, msg: MAVLinkMessage, link: Link | None = None) -> None:
        targets = self.links.links if link is None else (link,)
        logged = False
        for l in targets:
            buf = l.send(msg, component.sysid, component.compid)
            if buf is not None and not logged and self.tlog is not None:
                self.tlog.write(self.unix_time(self.now_s), buf, l.index)
                logged = True

    def send_heartbeats(self, link: Link | None = None) -> None:
        for c in self.components:
            hb = c.heartbeat()
            if hb is not None:
                self.send(c, hb, link)

    # --- periodic -----------------------------------------------------------------------------
    def update(self, now_s: float) -> None:
        """Everything due at simulated time ``now_s``: heartbeats, then each component's work."""
        self.now_s = now_s
        for link in self.links.links:
            due = self._hb_due.get(link.index)
            if due is not None and due <= now_s + 1e-6:
                interval = self._hb_interval[link.index]
                nxt = due + interval
                self._hb_due[link.index] = nxt if nxt > now_s else now_s + interval
                self.send_heartbeats(link)
        for c in self.components:
            try:
                c.update(now_s)
            except Exception:  # noqa: BLE001
                self.stats.handler_errors += 1
                log.exception("%s:%s update failed", c.sysid, c.compid)
        self.links.flush()
        if self.tlog is not None:
            self.tlog.maybe_flush()

    def time_reset(self, now_s: float) -> None:
        """The simulated clock jumped (episode reset): re-base every timer to ``now_s``."""
        self.now_s = now_s
        for k in self._hb_due:
            self._hb_due[k] = now_s
        for c in self.components:
            c.on_time_reset(now_s)

    def close(self) -> None:
        self.links.close()
        if self.tlog is not None:
            self.tlog.close()


def finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)

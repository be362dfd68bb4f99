"""The Component interface: one MAVLink (sysid, compid) living inside the endpoint.

The endpoint owns the links and routing; a component only handles what is addressed to it and sends
what it wants. Vehicles (compid 1 on sysid 1 and 2), the world-control component (compid 250 on
sysid 1) and the camera (compid 100 on sysid 1, added by the camera work) all implement it::

    class Camera(Component):
        def __init__(self): super().__init__(sysid=1, compid=100)
        def accepts(self, ts, tc): return ts in (None, 0, 1) and tc == 100   # explicit only
        def handle_message(self, msg, link, now_s): ...   # e.g. DATA_TRANSMISSION_HANDSHAKE
        def update(self, now_s): ...                      # called after every physics step
        def heartbeat(self): return camera HEARTBEAT or None

A component sends with ``self.send(msg)`` (every link) or ``self.send(msg, link)`` (one link; replies
such as COMMAND_ACK go back only on the link the request came in on, as ArduPilot's channels do).
``update`` runs after each physics step in sim time, so in lockstep everything a component sends
during a CMD_ADVANCE span is out before the span's COMMAND_ACK.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from autopilot_bridge.mavlink.dialect import MAVLinkMessage, mavlink

if TYPE_CHECKING:
    from autopilot_bridge.mavlink.endpoint import Endpoint
    from autopilot_bridge.mavlink.links import Link


class Component:
    """Base class: routing test, message handling, periodic work, heartbeat, send helpers."""

    #: Whether a message with target_component 0 (broadcast) is for this component.
    accepts_broadcast = True

    def __init__(self, sysid: int, compid: int) -> None:
        self.sysid = sysid
        self.compid = compid
        self.endpoint: Endpoint | None = None
        self._deferred_texts: list[tuple[int, str, "Link | None"]] | None = None

    # --- wiring -------------------------------------------------------------------------------
    def attach(self, endpoint: "Endpoint") -> None:
        self.endpoint = endpoint

    def accepts(self, target_system: int | None, target_component: int | None) -> bool:
        """MAVLink routing (``MAVLink_routing.cpp``): ours if the target system is 0/absent or ours,
        and the target component is 0/absent or ours."""
        if target_system not in (None, 0, self.sysid):
            return False
        if target_component in (None, 0):
            return self.accepts_broadcast
        return target_component == self.compid

    # --- behaviour (override) -----------------------------------------------------------------
    def handle_message(self, msg: MAVLinkMessage, link: "Link", now_s: float) -> None:
        """A message routed to this component."""

    def update(self, now_s: float) -> None:
        """Periodic work after each physics step (and while paused in lockstep, with now unchanged)."""

    def heartbeat(self) -> MAVLinkMessage | None:
        """This component's HEARTBEAT, sent at 1 Hz by the endpoint in component order."""
        return None

    def on_link_added(self, link: "Link", now_s: float) -> None:
        """A new peer (TCP client or UDP output) appeared."""

    def on_link_closed(self, link: "Link") -> None:
        """A peer went away."""

    def on_time_reset(self, now_s: float) -> None:
        """The simulated clock jumped (episode reset): re-base every timer."""

    # --- sending ------------------------------------------------------------------------------
    def send(self, msg: MAVLinkMessage, link: "Link | None" = None) -> None:
        if self.endpoint is not None:
            self.endpoint.send(self, msg, link)

    def send_text(self, severity: int, text: str, link: "Link | None" = None) -> None:
        """STATUSTEXT, chunked by 50 characters with id/chunk_seq (MAVLink2) when longer."""
        if self._deferred_texts is not None:
            self._deferred_texts.append((severity, text, link))
        elif self.endpoint is not None:
            for m in statustext_chunks(severity, text, self.endpoint.next_statustext_id()):
                self.send(m, link)

    def defer_texts(self) -> None:
        """Hold STATUSTEXTs back (while a command runs: ArduPilot's texts queue behind the ack)."""
        if self._deferred_texts is None:
            self._deferred_texts = []

    def release_texts(self) -> None:
        texts, self._deferred_texts = self._deferred_texts or [], None
        for severity, text, link in texts:
            self.send_text(severity, text, link)

    def ack(self, link: "Link", src: MAVLinkMessage, command: int, result: int, result_param2: int = 0) -> None:
        """COMMAND_ACK back to the sender of ``src`` on the link it came from."""
        self.send(mavlink.MAVLink_command_ack_message(
            command & 0xFFFF, result, 0, _i32(result_param2), src.get_srcSystem(), src.get_srcComponent()), link)


def _i32(v: int) -> int:
    v = int(v) & 0xFFFFFFFF
    return v - (1 << 32) if v >= (1 << 31) else v


def statustext_chunks(severity: int, text: str, chunk_id: int) -> list[MAVLinkMessage]:
    raw = text.encode("utf-8", "replace")
    if len(raw) <= 50:
        return [mavlink.MAVLink_statustext_message(severity, raw, 0, 0)]
    chunks = [raw[i:i + 50] for i in range(0, len(raw), 50)]
    if len(chunks[-1]) == 50:
        chunks.append(b"")  # a NUL in the text marks the last chunk; a full last chunk has none
    return [mavlink.MAVLink_statustext_message(severity, c, chunk_id, seq) for seq, c in enumerate(chunks)]

"""The world-control component (compid 250 on sysid 1): lockstep advance, episode reset, poses.

Commands are the simulator-only numbers of :mod:`autopilot_bridge.world_control`. The component
only validates and queues them; the SITL runner executes the queue in order, between physics
spans, and calls back with the result, which is when the COMMAND_ACK goes out. So an ADVANCE is
acked after its whole span was simulated and every message due within it was sent. Only messages
explicitly addressed to compid 250 are handled (a broadcast stays with the autopilots).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable, Protocol

from autopilot_bridge import world_control as wc
from autopilot_bridge.mavlink.component import Component
from autopilot_bridge.mavlink.dialect import MAVLinkMessage, mavlink

if TYPE_CHECKING:
    from autopilot_bridge.mavlink.links import Link

M = mavlink


@dataclass(slots=True)
class WorldRequest:
    kind: str  # "advance" | "reset" | "set_pose"
    advance_ms: int = 0
    seed: int = 0
    airborne: bool = False
    sysid: int = 0
    ned: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw_deg: float = 0.0
    reply: Callable[[int, int], None] = lambda result, p2: None


class WorldController(Protocol):
    """What the SITL runner offers the component."""

    lockstep: bool

    def submit(self, request: WorldRequest) -> None: ...

    def vehicle_sysids(self) -> tuple[int, ...]: ...


class WorldControlComponent(Component):
    accepts_broadcast = False

    def __init__(self, controller: WorldController, sysid: int = 1) -> None:
        super().__init__(sysid, wc.WORLD_CONTROL_COMPID)
        self.controller = controller

    def handle_message(self, msg: MAVLinkMessage, link: "Link", now_s: float) -> None:
        if msg.get_type() not in ("COMMAND_LONG", "COMMAND_INT"):
            return
        cmd = int(msg.command)
        p = [float(getattr(msg, f"param{i}", 0.0)) for i in range(1, 5)]
        if msg.get_type() == "COMMAND_LONG":
            p += [float(msg.param5), float(msg.param6), float(msg.param7)]
        else:
            p += [float(msg.x), float(msg.y), float(msg.z)]

        def reply(result: int, p2: int = 0) -> None:
            self.ack(link, msg, cmd, result, p2)

        req = self._parse(cmd, p, reply)
        if isinstance(req, int):
            reply(req)
        else:
            self.controller.submit(req)

    def _parse(self, cmd: int, p: list[float], reply: Callable[[int, int], None]) -> WorldRequest | int:
        if cmd == wc.CMD_ADVANCE:
            if not self.controller.lockstep:
                return M.MAV_RESULT_DENIED
            if not math.isfinite(p[0]) or not 1 <= round(p[0]) <= wc.MAX_ADVANCE_MS:
                return M.MAV_RESULT_DENIED
            return WorldRequest("advance", advance_ms=int(round(p[0])), reply=reply)
        if cmd == wc.CMD_RESET:
            if not (math.isfinite(p[0]) and math.isfinite(p[1])) or p[0] < 0 or p[0] >= 2**31 or p[1] not in (0.0, 1.0):
                return M.MAV_RESULT_DENIED
            return WorldRequest("reset", seed=int(p[0]), airborne=p[1] == 1.0, reply=reply)
        if cmd == wc.CMD_SET_POSE:
            if not all(math.isfinite(v) for v in p[:5]) or int(p[0]) not in self.controller.vehicle_sysids():
                return M.MAV_RESULT_DENIED
            ned = (p[1], p[2], p[3])
            if any(abs(v) > 10000.0 for v in ned) or ned[2] > 0.0:
                return M.MAV_RESULT_DENIED  # absurd or underground
            return WorldRequest("set_pose", sysid=int(p[0]), ned=ned, yaw_deg=p[4], reply=reply)
        return M.MAV_RESULT_UNSUPPORTED

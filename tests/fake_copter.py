"""A tiny scripted ArduCopter stand-in for vehicle-client tests that need a misbehaving peer.

It speaks real MAVLink 2 (pymavlink) over a real UDP socket, sending to the agent's port as
ArduPilot SITL's MAVProxy output does, from a thread: HEARTBEAT (quad, ArduPilot), COMMAND_ACK for
every COMMAND_LONG, PreArm texts while ``prearm_failure`` is set, telemetry when streams are
requested and ``has_position`` is set. ``freeze()`` makes it stop answering (as a hung or
unplugged autopilot). End-to-end behaviour is tested against the real SITL elsewhere.
"""

from __future__ import annotations

import threading
import time

from agent.mavconn import connect


class FakeCopter:
    def __init__(self, agent_port: int, *, sysid: int = 1, mode: int = 0, prearm_failure: str | None = None,
                 has_position: bool = True, extra_heartbeats: bool = True, armable: bool = True,
                 camera: bool = True) -> None:
        self.conn = connect(f"udpout:127.0.0.1:{agent_port}", source_system=sysid, source_component=1)
        self.sysid = sysid
        self.mode = mode
        self.armed = False
        self.prearm_failure = prearm_failure
        self.has_position = has_position
        self.extra_heartbeats = extra_heartbeats
        self.armable = armable
        self.camera = camera
        self.streaming = False
        self.frozen = threading.Event()
        self._stop = threading.Event()
        self.commands: list[int] = []
        self._thread = threading.Thread(target=self._run, daemon=True)

    def start(self) -> "FakeCopter":
        self._thread.start()
        return self

    def freeze(self) -> None:
        self.frozen.set()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        self.conn.close()

    def _heartbeat(self) -> None:
        base = 1 | 16 | 64 | (128 if self.armed else 0)
        self.conn.mav.heartbeat_send(2, 3, base, self.mode, 4 if self.armed else 3)
        if self.extra_heartbeats:  # a camera and a GCS on the same link must be ignored
            cam = self.conn.mav.srcComponent
            self.conn.mav.srcComponent = 100
            self.conn.mav.heartbeat_send(30, 8, 0, 0, 4)
            self.conn.mav.srcComponent = cam

    def _run(self) -> None:
        last_hb = last_tel = 0.0
        boot = time.monotonic()
        while not self._stop.is_set():
            now = time.monotonic()
            if self.frozen.is_set():
                self.conn.recv_msg()  # swallow input, answer nothing
                time.sleep(0.01)
                continue
            if now - last_hb >= 0.2:
                last_hb = now
                self._heartbeat()
            if self.streaming and now - last_tel >= 0.1:
                last_tel = now
                ms = int((now - boot) * 1000)
                self.conn.mav.attitude_send(ms, 0, 0, 0.1, 0, 0, 0)
                if self.has_position:
                    self.conn.mav.local_position_ned_send(ms, 1, 2, -10 if self.armed else 0, 0, 0, 0)
                    self.conn.mav.global_position_int_send(ms, 0, 0, 0, 10000 if self.armed else 0, 0, 0, 0, 0)
                if self.camera:  # an onboard tracker on compid 100 that sees nothing
                    nan = float("nan")
                    self.conn.mav.srcComponent = 100
                    self.conn.mav.camera_tracking_image_status_send(0, 0, 0, *([nan] * 7))
                    self.conn.mav.srcComponent = 1
            msg = self.conn.recv_msg()
            if msg is None:
                time.sleep(0.005)
                continue
            if msg.get_type() == "COMMAND_LONG" and msg.target_system == self.sysid:
                self.commands.append(msg.command)
                result = self._answer(msg)
                if msg.target_component not in (0, 1):
                    continue  # no such component: a real autopilot routes it and nobody answers
                self.conn.mav.command_ack_send(msg.command, result, 0, 0, msg.get_srcSystem(),
                                               msg.get_srcComponent())

    def _answer(self, msg) -> int:
        if msg.target_component not in (0, 1):
            return 3  # nothing on other components (no world control on a real copter)
        if msg.command == 511:
            self.streaming = True
            return 0
        if msg.command == 176:
            self.mode = int(msg.param2)
            return 0
        if msg.command == 400 and msg.param1 == 1:
            if self.prearm_failure or not self.armable:
                if self.prearm_failure:
                    self.conn.mav.statustext_send(2, f"PreArm: {self.prearm_failure}".encode())
                return 4
            self.armed = True
            return 0
        if msg.command == 22:
            return 0 if self.armed else 4
        return 3

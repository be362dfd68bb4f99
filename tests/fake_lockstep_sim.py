"""A kinematic lockstep world speaking the SITL's MAVLink surface, for fast agent-side tests.

Not the simulator: point-mass vehicles with a first-order velocity response, a pinhole camera that
reports CAMERA_TRACKING_IMAGE_STATUS from the true geometry, and the world-control commands
(CMD_RESET / CMD_ADVANCE) with the contract of ``autopilot_bridge.world_control``. Real MAVLink 2
over real UDP (sent to the agent's port, as the SITL does). The end-to-end tests run the real SITL.
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np

from agent.mavconn import connect

CMD_ADVANCE, CMD_RESET, WC = 31010, 31011, 250
HFOV = math.radians(90.0)
W_IMG, H_IMG = 320, 240


class FakeLockstepSim:
    def __init__(self, agent_port: int, *, tau_s: float = 0.3, dt_ms: int = 10) -> None:
        self.conn = connect(f"udpout:127.0.0.1:{agent_port}", source_system=1, source_component=1)
        self.tau, self.dt_ms = tau_s, dt_ms
        self.frames_on = False  # a DATA_TRANSMISSION_HANDSHAKE request turns JPEG frames on
        self.camera_sends_attitude = True  # CAMERA_IMAGE_CAPTURED.q; False: NaN, as a camera without an IMU
        self.image_index = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self.reset(0)

    def reset(self, seed: int) -> None:
        rng = np.random.default_rng(seed)
        self.t_ms = 0
        self.pos = {1: np.array([0.0, 0.0, -10.0]), 2: np.array([6.0, 0.0, -10.0]) + rng.uniform(-2, 2, 3)}
        speed = rng.uniform(1, 3)
        heading = rng.uniform(-0.5, 0.5)
        self.vel = {1: np.zeros(3), 2: np.array([math.cos(heading), math.sin(heading), 0.0]) * speed}
        self.cmd_body = np.zeros(3)
        self.yaw, self.yaw_rate_cmd = 0.0, 0.0
        self.last_tel = self.last_cam = self.last_hb = -10**9

    def start(self) -> "FakeLockstepSim":
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        self.conn.close()

    def _send_as(self, sysid: int, compid: int, fn, *args) -> None:
        mav = self.conn.mav
        mav.srcSystem, mav.srcComponent = sysid, compid
        fn(*args)
        mav.srcSystem, mav.srcComponent = 1, 1

    def _heartbeats(self) -> None:
        for sysid in (1, 2):
            self._send_as(sysid, 1, self.conn.mav.heartbeat_send, 2, 3, 1 | 16 | 64 | 128, 4, 4)

    def _physics(self) -> None:
        dt = self.dt_ms / 1000.0
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        f, r, d = self.cmd_body
        target = np.array([c * f - s * r, s * f + c * r, d])
        self.vel[1] += (target - self.vel[1]) * dt / self.tau
        self.yaw = (self.yaw + self.yaw_rate_cmd * dt + math.pi) % (2 * math.pi) - math.pi
        for k in (1, 2):
            self.pos[k] = self.pos[k] + self.vel[k] * dt
        self.t_ms += self.dt_ms

    def _telemetry(self) -> None:
        mav = self.conn.mav
        for sysid in (1, 2):
            yaw = self.yaw if sysid == 1 else math.atan2(self.vel[2][1], self.vel[2][0])
            p, v = self.pos[sysid], self.vel[sysid]
            self._send_as(sysid, 1, mav.attitude_send, self.t_ms, 0, 0, yaw, 0, 0, 0)
            self._send_as(sysid, 1, mav.local_position_ned_send, self.t_ms, *p, *v)

    def _camera(self) -> None:
        rel = self.pos[2] - self.pos[1]
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        fwd, right, down = c * rel[0] + s * rel[1], -s * rel[0] + c * rel[1], rel[2]
        nan = float("nan")
        fx = 0.5 / math.tan(HFOV / 2)  # normalised focal length (x by width)
        fy = fx * W_IMG / H_IMG
        if fwd > 0.2:
            cx, cy = 0.5 + fx * right / fwd, 0.5 + fy * down / fwd
            hw, hh = fx * 0.25 / fwd, fy * 0.1 / fwd
            box = (cx - hw, cy - hh, cx + hw, cy + hh)
            if box[2] > 0 and box[0] < 1 and box[3] > 0 and box[1] < 1:
                box = tuple(min(max(b, 0.0), 1.0) for b in box)
                self._send_as(1, 100, self.conn.mav.camera_tracking_image_status_send, 1, 2, 4,
                              nan, nan, nan, *box)
                self._frame(box)
                return
        self._send_as(1, 100, self.conn.mav.camera_tracking_image_status_send, 0, 0, 0, *([nan] * 7))
        self._frame(None)

    def _frame(self, box) -> None:
        """A sky-blue 160x120 JPEG with the intruder as a dark rectangle, over the image protocol."""
        if not self.frames_on:
            return
        import cv2

        w, h = 160, 120
        img = np.full((h, w, 3), (200, 160, 90), np.uint8)  # BGR sky
        if box is not None:
            x0, y0, x1, y1 = box
            cv2.rectangle(img, (int(x0 * w), int(y0 * h)), (max(int(x1 * w) - 1, int(x0 * w)),
                          max(int(y1 * h) - 1, int(y0 * h))), (20, 20, 20), -1)
        data = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 90])[1].tobytes()
        packets = -(-len(data) // 253)
        mav = self.conn.mav
        self._send_as(1, 100, mav.camera_image_captured_send, self.t_ms, 0, 1, 0, 0, 0, 0,
                      [math.cos(self.yaw / 2), 0, 0, math.sin(self.yaw / 2)] if self.camera_sends_attitude
                      else [math.nan] * 4,  # level, yawed: the camera's attitude, or "unknown"
                      self.image_index, 1, b"")
        self._send_as(1, 100, mav.data_transmission_handshake_send, 0, len(data), w, h, packets, 253, 90)
        for seq in range(packets):
            self._send_as(1, 100, mav.encapsulated_data_send, seq, list(data[seq * 253:(seq + 1) * 253].ljust(253, b"\0")))
        self.image_index += 1

    def _advance(self, ms: int) -> None:
        end = self.t_ms + ms
        while self.t_ms < end:
            self._physics()
            if self.t_ms - self.last_tel >= 100:
                self.last_tel = self.t_ms
                self._telemetry()
            if self.t_ms - self.last_cam >= 66:
                self.last_cam = self.t_ms
                self._camera()
            if self.t_ms - self.last_hb >= 1000:
                self.last_hb = self.t_ms
                self._heartbeats()

    def _run(self) -> None:
        next_hb = 0.0
        while not self._stop.is_set():
            if time.monotonic() >= next_hb:  # idle: announce in wall time so a new client can find us
                next_hb = time.monotonic() + 0.5
                self._heartbeats()
            msg = self.conn.recv_msg()
            if msg is None:
                self.conn.select(0.01)
                continue
            next_hb = time.monotonic() + 0.5
            mtype = msg.get_type()
            if mtype == "SET_POSITION_TARGET_LOCAL_NED" and msg.target_system == 1:
                self.cmd_body = np.array([msg.vx, msg.vy, msg.vz])
                self.yaw_rate_cmd = msg.yaw_rate
            elif mtype == "DATA_TRANSMISSION_HANDSHAKE":
                self.frames_on = bool(msg.jpg_quality)
            elif mtype == "COMMAND_LONG":
                result = 0
                if msg.target_component == WC and msg.command == CMD_RESET:
                    self.reset(int(msg.param1))
                elif msg.target_component == WC and msg.command == CMD_ADVANCE:
                    self._advance(int(msg.param1))
                elif msg.command != 511:
                    result = 3
                self._send_as(msg.target_system, msg.target_component, self.conn.mav.command_ack_send,
                              msg.command, result, 0, self.t_ms, msg.get_srcSystem(), msg.get_srcComponent())


if __name__ == "__main__":  # a separate process, for benchmarking the agent side alone
    import sys

    sim = FakeLockstepSim(int(sys.argv[1])).start()
    try:
        while True:
            time.sleep(1)
    except KeyboardInterrupt:
        sim.close()

"""Frames/s delivered over MAVLink (image transmission protocol) to a receiver in another process.

A lockstep ``chase sitl --camera frames`` subprocess renders and sends JPEG frames; this process
requests them with a DATA_TRANSMISSION_HANDSHAKE, advances simulated time and decodes every frame
with ``agent.frames.FrameReceiver``. The baseline, measured in the same run, is the raw render
loop (ChaseRenderer.render at the same size, no JPEG, no MAVLink) in this process.

    python bench/bench_camera_mavlink.py [--seconds 4] [--fps 60] [--instance 83]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
os.environ.setdefault("MAVLINK20", "1")


def raw_render_fps(frames: int, width: int, height: int) -> float:
    from flightsim.render.camera import CameraConfig
    from flightsim.render.renderer import ChaseRenderer
    from flightsim.render.scene import SceneConfig
    from flightsim.state import Pose

    r = ChaseRenderer(SceneConfig(seed=0), CameraConfig(width=width, height=height))
    chaser = Pose((0.0, 0.0, -10.0), (0.0, 0.0, 0.0))
    r.render(chaser, Pose((6.0, 0.5, -10.5), (0.0, 0.0, 0.3)))  # warm-up
    t0 = time.perf_counter()
    for i in range(frames):
        r.render(chaser, Pose((6.0 + 0.01 * i, 0.5, -10.5), (0.05, 0.0, 0.3)), i / 30.0)
    return frames / (time.perf_counter() - t0)


def delivered_fps(seconds: float, fps: float, instance: int) -> tuple[float, int, int]:
    from pymavlink import mavutil

    from agent.frames import FrameReceiver
    from agent.mavconn import raise_rcvbuf
    from agent.mavlink_numbers import CMD_ADVANCE, CMD_RESET, WORLD_CONTROL_COMPID

    port = 14550 + 10 * instance
    mav = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, dialect="ardupilotmega")
    raise_rcvbuf(mav.port, "the bench GCS")
    proc = subprocess.Popen([sys.executable, "-m", "chase", "sitl", "-I", str(instance), "--lockstep", "--no-tlog",
                             "--no-tcp", "--camera", "frames", "--camera-fps", str(fps), "--wipe",
                             "--state-dir", f"/tmp/bench-camera-I{instance}"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        if mav.wait_heartbeat(timeout=30) is None:
            raise SystemExit("no heartbeat from the SITL: " + proc.stderr.read(2000).decode())

        def command(cmd: int, *p: float) -> None:
            q = list(p) + [0.0] * (7 - len(p))
            mav.mav.command_long_send(1, WORLD_CONTROL_COMPID, cmd, 0, *q)
            end = time.monotonic() + 60
            while time.monotonic() < end:
                m = mav.recv_match(blocking=True, timeout=1)
                if m is not None:
                    f = receiver.handle(m)
                    if f is not None:
                        frames.append(f)
                    if m.get_type() == "COMMAND_ACK" and m.command == cmd:
                        return
            raise SystemExit(f"no ack for command {cmd}")

        receiver = FrameReceiver(camera_sysid=1, jpg_quality=80)
        frames: list = []
        command(CMD_RESET, 1, 1)
        receiver.start(mav.mav)
        command(CMD_ADVANCE, 200)  # first frame builds the renderer (EGL set-up)
        frames.clear()
        t0 = time.perf_counter()
        command(CMD_ADVANCE, int(seconds * 1000))
        wall = time.perf_counter() - t0
        return len(frames) / wall, len(frames), receiver.stats.lost
    finally:
        proc.terminate()
        proc.wait(10)
        mav.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=4.0, help="simulated seconds of streaming")
    ap.add_argument("--fps", type=float, default=60.0, help="camera frames per simulated second")
    ap.add_argument("--instance", type=int, default=83)
    args = ap.parse_args()
    raw = raw_render_fps(60, 320, 240)
    fps, n, lost = delivered_fps(args.seconds, args.fps, args.instance)
    print(f"raw render loop 320x240:                 {raw:8.1f} frames/s (baseline)")
    print(f"delivered over MAVLink 320x240 (JPEG 80): {fps:8.1f} frames/s  ({n} frames, {lost} lost)"
          f"  ratio to raw render {fps / raw:.2f}")


if __name__ == "__main__":
    main()

"""SITL speed: real-time factor of a lockstep run as fast as possible, against a bare JSBSim loop of
the same model in the same run, and setpoint-to-actuation latency in physics steps.

Set-up as the issue asks: 2 vehicles, 400 Hz physics, telemetry at 10 Hz, no camera. The lockstep
run is a real ``chase sitl --lockstep`` child process driven over UDP by a pymavlink client that
does what the agent does each 100 ms control period (one velocity setpoint + CMD_ADVANCE, wait for
the ack). Prints figures only; never asserts timings.

Usage: python bench/bench_sitl.py [--sim-s 60] [--span-ms 100] [--instance 57]
"""

from __future__ import annotations

import argparse
import logging
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from agent.mavconn import raise_rcvbuf  # noqa: E402
from autopilot_bridge import world_control as wc  # noqa: E402
from autopilot_bridge.mavlink.dialect import mavlink as M  # noqa: E402
from flightsim.world import World, WorldConfig  # noqa: E402

log = logging.getLogger("bench_sitl")
AGENT_SET = (M.MAVLINK_MSG_ID_ATTITUDE, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
             M.MAVLINK_MSG_ID_VFR_HUD)


def bare_jsbsim_rtf(sim_s: float, hz: float) -> float:
    """Two JSBSim quads stepped with hover commands, nothing else: simulated s per wall s."""
    w = World(WorldConfig(physics_hz=hz))
    for v in w.vehicles.values():
        v.reset((0.0, 0.0, -10.0), 0.0, airborne=True)
    cmds = {n: np.full(4, v.config.hover_throttle) for n, v in w.vehicles.items()}
    steps = int(sim_s * hz)
    t0 = time.perf_counter()
    for _ in range(steps):
        w.step(cmds)
    return sim_s / (time.perf_counter() - t0)


def inprocess_rtf(sim_s: float, hz: float, telemetry_hz: float) -> float:
    """The Sitl loop in this process (autopilots + physics + endpoint, no client): sim s per wall s."""
    from autopilot_bridge.sitl import Sitl, SitlConfig

    with tempfile.TemporaryDirectory() as d:
        s = Sitl(SitlConfig(lockstep=True, rate_hz=hz, udp_default=False, tcp=False, no_tlog=True, state_dir=Path(d)))
        s._reset(1, airborne=True)
        t0 = time.perf_counter()
        for _ in range(int(sim_s * hz)):
            s.step()
        rtf = sim_s / (time.perf_counter() - t0)
        s.close()
    return rtf


def command(gcs, cmd: int, *p: float, compid: int = 1, sysid: int = 1, timeout: float = 10.0):
    p = list(p) + [0.0] * (7 - len(p))
    gcs.mav.command_long_send(sysid, compid, cmd, 0, *p)
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        m = gcs.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.5)
        if m is not None and m.command == cmd:
            return m
    raise RuntimeError(f"no ack for command {cmd}")


def lockstep_rtf(sim_s: float, span_ms: int, instance: int, hz: float, telemetry_hz: float,
                 all_streams: bool) -> tuple[float, int]:
    """A real `chase sitl --lockstep` driven like the agent: returns (sim s per wall s, msgs received)."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    with tempfile.TemporaryDirectory() as d:
        proc = subprocess.Popen([sys.executable, "-m", "chase", "sitl", "--lockstep", "-I", str(instance),
                                 "--rate", str(hz), "--state-dir", d, "--tlog", str(Path(d) / "b.tlog")],
                                env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{14550 + 10 * instance}", source_system=255,
                                         source_component=191, dialect="ardupilotmega")
        raise_rcvbuf(gcs.port, "the bench GCS")
        try:
            if gcs.wait_heartbeat(timeout=30) is None:
                raise RuntimeError("no heartbeat")
            command(gcs, wc.CMD_RESET, 1, 1, compid=wc.WORLD_CONTROL_COMPID)
            for sysid in (1, 2):
                if all_streams:
                    gcs.mav.request_data_stream_send(sysid, 0, M.MAV_DATA_STREAM_ALL, int(telemetry_hz), 1)
                else:
                    for mid in AGENT_SET:
                        command(gcs, M.MAV_CMD_SET_MESSAGE_INTERVAL, mid, 1e6 / telemetry_hz, sysid=sysid)
            n_msgs = 0
            spans = int(sim_s * 1000 / span_ms)
            t0 = time.perf_counter()
            for k in range(spans):
                gcs.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_BODY_OFFSET_NED, 0x5C7, 0, 0, 0,
                                                           1.0 if (k // 50) % 2 == 0 else -1.0, 0, 0, 0, 0, 0, 0, 0.2)
                gcs.mav.command_long_send(1, wc.WORLD_CONTROL_COMPID, wc.CMD_ADVANCE, 0, span_ms, 0, 0, 0, 0, 0, 0)
                while True:
                    m = gcs.recv_match(blocking=True, timeout=10)
                    if m is None:
                        raise RuntimeError("lockstep span not acked")
                    n_msgs += 1
                    if m.get_type() == "COMMAND_ACK" and m.command == wc.CMD_ADVANCE:
                        break
            wall = time.perf_counter() - t0
        finally:
            gcs.close()
            proc.terminate()
            proc.wait(15)
    return spans * span_ms / 1000.0 / wall, n_msgs


def latency_steps(hz: float) -> dict[str, float]:
    """Steps from a setpoint's arrival to the first motor command that differs from a twin run.

    Two identical in-process SITLs hover; one receives a BODY_OFFSET_NED velocity setpoint over a
    real UDP socket just before a lockstep span. Within a span sockets are read every 10 ms of
    simulated time, so a setpoint arriving mid-span waits up to that long: both figures are given.
    """
    from autopilot_bridge.sitl import Sitl, SitlConfig

    res: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as d:
        mk = lambda i: Sitl(SitlConfig(instance=i, lockstep=True, rate_hz=hz, tcp=False, no_tlog=True,  # noqa: E731
                                       state_dir=Path(d) / str(i)))
        a, b = mk(58), mk(59)
        try:
            for s in (a, b):
                s._reset(2, airborne=True)
                for _ in range(int(2 * hz)):
                    s.step()
            sock = a.endpoint.links.links[0].sock.getsockname()
            enc = M.MAVLink(None, srcSystem=255, srcComponent=191)
            pkt = M.MAVLink_set_position_target_local_ned_message(0, 1, 1, M.MAV_FRAME_BODY_OFFSET_NED, 0xDC7, 0, 0, 0,
                                                                  2.0, 0, 0, 0, 0, 0, 0, 0).pack(enc)
            import socket as _s
            u = _s.socket(_s.AF_INET, _s.SOCK_DGRAM)
            u.sendto(pkt, sock)
            time.sleep(0.05)
            a.endpoint.poll(0.0)  # what the lockstep loop does when the ADVANCE arrives with it
            for n in range(1, 200):
                cmd_a = a.autopilots["chaser"].update(a.world.time_s)
                cmd_b = b.autopilots["chaser"].update(b.world.time_s)
                if not np.array_equal(cmd_a, cmd_b):
                    res["before_span"] = n
                    break
                a.world.step({"chaser": cmd_a, "intruder": a.autopilots["intruder"].update(a.world.time_s)})
                b.world.step({"chaser": cmd_b, "intruder": b.autopilots["intruder"].update(b.world.time_s)})
            u.close()
            res["mid_span_worst"] = res.get("before_span", float("nan")) + a._poll_every - 1
        finally:
            a.close()
            b.close()
    return res


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sim-s", type=float, default=60.0, help="simulated seconds per measurement")
    p.add_argument("--span-ms", type=int, default=100, help="CMD_ADVANCE span (the agent's control period)")
    p.add_argument("--rate", type=float, default=400.0)
    p.add_argument("--telemetry-hz", type=float, default=10.0)
    p.add_argument("--instance", type=int, default=57)
    args = p.parse_args()
    logging.basicConfig(level=logging.WARNING, format="%(message)s")
    hz = args.rate
    bare = bare_jsbsim_rtf(args.sim_s, hz)
    print(f"bare JSBSim, 2 vehicles at {hz:.0f} Hz:             {bare:7.1f}x real time")
    inproc = inprocess_rtf(args.sim_s, hz, args.telemetry_hz)
    print(f"Sitl.step in-process (autopilots+endpoint):     {inproc:7.1f}x real time  ({inproc / bare:.2f} of bare)")
    for all_streams in (False, True):
        rtf, n = lockstep_rtf(args.sim_s, args.span_ms, args.instance, hz, args.telemetry_hz, all_streams)
        what = "REQUEST_DATA_STREAM ALL" if all_streams else "agent set (ATT, LPOS, GPOS, HUD)"
        print(f"lockstep over UDP, {args.span_ms} ms spans, {what} at {args.telemetry_hz:g} Hz, "
              f"both vehicles: {rtf:7.1f}x real time ({rtf / bare:.2f} of bare; {n / args.sim_s:.0f} msgs per sim s)")
    rtf, _ = lockstep_rtf(args.sim_s, 1000, args.instance, hz, args.telemetry_hz, False)
    print(f"lockstep over UDP, 1000 ms spans, agent set:    {rtf:7.1f}x real time ({rtf / bare:.2f} of bare)")
    lat = latency_steps(hz)
    print(f"setpoint -> first changed motor command: {lat.get('before_span')} physics step(s) when it arrives "
          f"with the ADVANCE; up to {lat.get('mid_span_worst')} when it arrives mid-span "
          f"(sockets read every {1000 * 4 / hz:.0f} ms of sim time)")


if __name__ == "__main__":
    main()

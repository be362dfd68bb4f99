"""Bad input: >= 100 000 random and mutated datagrams on every port of a running ``chase sitl``.

The SITL runs as its own process (free-running, real time), the chaser hovering in GUIDED after a
world-control reset. Garbage, truncated packets, bad CRCs and valid messages of every dialect message
type with hostile field values (NaN, inf, huge, negative, random strings) go to both UDP sockets
and, as byte streams, to several TCP connections (one of which never reads). Afterwards the process
is alive, still answers commands, and the vehicles' telemetry stayed finite and physical.
"""

from __future__ import annotations

import math
import os
import random
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

from agent.mavconn import raise_rcvbuf  # noqa: E402
from autopilot_bridge import world_control as wc  # noqa: E402
from autopilot_bridge.mavlink.dialect import MAVLink, mavlink  # noqa: E402

from conftest import free_sitl_instance  # noqa: E402

M = mavlink
ROOT = Path(__file__).resolve().parents[1]
N_DATAGRAMS = 100_000
HOSTILE_FLOATS = (float("nan"), float("inf"), -float("inf"), 0.0, -0.0, 1.0, -1.0, 1e38, -1e38, 3.4e38,
                  1e-45, 999.0, 1001.0, -1001.0, 65535.0, 2989.0, 4.0, 9.0)
# Message ids whose hostile values would be legitimate orders to leave the envelope (force disarm
# is excluded by never drawing param2 = 21196) are still sent: the vehicle obeys ArduCopter's rules.
NEVER = {M.MAVLINK_MSG_ID_PARAM_SET}  # random values on real names could detune the controllers


def _hostile_value(rng: random.Random, ftype: str, length: int):
    def one():
        if ftype in ("float", "double"):
            return rng.choice(HOSTILE_FLOATS) if rng.random() < 0.6 else rng.uniform(-2000, 2000)
        if ftype == "char":
            return bytes(rng.getrandbits(8) for _ in range(length or 1))
        bits = {"int8_t": 8, "uint8_t": 8, "int16_t": 16, "uint16_t": 16, "int32_t": 32, "uint32_t": 32,
                "int64_t": 64, "uint64_t": 64}[ftype]
        v = rng.getrandbits(bits) if rng.random() < 0.7 else rng.choice((0, 1, 2, (1 << bits) - 1))
        if ftype.startswith("int") and v >= 1 << (bits - 1):
            v -= 1 << bits
        return v
    if ftype == "char":
        return one()
    return [one() for _ in range(length)] if length else one()


def _hostile_message(rng: random.Random, ids: list[int]):
    cls = M.mavlink_map[rng.choice(ids)]
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths))
    kwargs = {}
    for name, ftype in zip(cls.fieldnames, cls.fieldtypes):
        kwargs[name] = _hostile_value(rng, ftype, lengths.get(name, 0))
        if name == "target_system" and rng.random() < 0.8:
            kwargs[name] = rng.choice((0, 1, 2))
        if name == "target_component" and rng.random() < 0.8:
            kwargs[name] = rng.choice((0, 1, 100, 250))
    if "param2" in kwargs and kwargs["param2"] == 21196.0:
        kwargs["param2"] = 0.0
    return cls(**kwargs)


def _num(rng: random.Random) -> float:
    return rng.choice(HOSTILE_FLOATS) if rng.random() < 0.3 else rng.uniform(-20.0, 20.0)


def _targeted_setpoint(rng: random.Random):
    """A setpoint the chaser actually acts on: a supported frame and mask, hostile numbers."""
    mask = rng.choice((0xDC7, 0xDF8, 0xC3F, 0xDC0, 0xC00, 0x5C7, 0x9C7, 0x1C7, 0xFFF, 0))
    vals = [_num(rng) for _ in range(11)]
    return M.MAVLink_set_position_target_local_ned_message(0, rng.choice((1, 1, 2, 0)), 1, rng.choice((1, 7, 8, 9)),
                                                         mask, *vals)


def _targeted_attitude(rng: random.Random):
    """SET_ATTITUDE_TARGET as a companion computer sends it, with hostile quaternions, rates and thrust."""
    mask = rng.choice((0x07, 0x80, 0x47, 0x00, 0x03, 0xFF, 0x87))
    if rng.random() < 0.5:
        a = rng.uniform(-math.pi, math.pi)
        q = [math.cos(a / 2), 0.0, math.sin(a / 2) * rng.choice((1, 0)), 0.0]
    else:
        q = [_num(rng) for _ in range(4)]
    return M.MAVLink_set_attitude_target_message(0, rng.choice((1, 1, 2, 0)), 1, mask, q,
                                                 _num(rng), _num(rng), _num(rng), _num(rng))


def _targeted_command(rng: random.Random):
    """A command the autopilot handles, with hostile parameters (never the forced-disarm magic)."""
    cmd = rng.choice((M.MAV_CMD_DO_SET_MODE, M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_CMD_NAV_TAKEOFF,
                      M.MAV_CMD_CONDITION_YAW, M.MAV_CMD_DO_CHANGE_SPEED, M.MAV_CMD_SET_MESSAGE_INTERVAL,
                      M.MAV_CMD_REQUEST_MESSAGE, M.MAV_CMD_DO_REPOSITION, M.MAV_CMD_GET_HOME_POSITION,
                      M.MAV_CMD_MISSION_START, M.MAV_CMD_DO_SET_MISSION_CURRENT))
    p = [_num(rng) for _ in range(7)]
    if cmd == M.MAV_CMD_DO_SET_MODE and rng.random() < 0.5:
        p[0], p[1] = 1.0, rng.choice((0, 2, 3, 4, 5, 6, 9, 17, 20, 8, 99))
    return M.MAVLink_command_long_message(rng.choice((1, 2, 0)), rng.choice((1, 0)), cmd, 0, *p)


def _datagrams(rng: random.Random, n: int):
    ids = [i for i in M.mavlink_map if i not in NEVER]
    # weight the messages the vehicle acts on
    hot = [M.MAVLINK_MSG_ID_COMMAND_LONG, M.MAVLINK_MSG_ID_COMMAND_INT, M.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED,
           M.MAVLINK_MSG_ID_SET_POSITION_TARGET_GLOBAL_INT, M.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET, M.MAVLINK_MSG_ID_SET_MODE, M.MAVLINK_MSG_ID_PARAM_REQUEST_READ,
           M.MAVLINK_MSG_ID_MISSION_COUNT, M.MAVLINK_MSG_ID_MISSION_ITEM_INT, M.MAVLINK_MSG_ID_MISSION_SET_CURRENT,
           M.MAVLINK_MSG_ID_REQUEST_DATA_STREAM,
           M.MAVLINK_MSG_ID_TIMESYNC, M.MAVLINK_MSG_ID_HEARTBEAT, M.MAVLINK_MSG_ID_FILE_TRANSFER_PROTOCOL]
    enc = MAVLink(None, srcSystem=255, srcComponent=0)
    valid_pool: list[bytes] = []
    for i in range(n):
        r = rng.random()
        if not valid_pool and r >= 0.25:
            r = 0.99  # mutations need something valid to start from
        if r < 0.25:
            ln = rng.choice((1, 2, 5, 10, 12, 20, 50, 100, 280, 281, 1000, 4000)) if rng.random() < 0.5 else rng.randrange(1, 300)
            data = bytes(rng.getrandbits(8) for _ in range(ln))
            if rng.random() < 0.3:
                data = bytes([rng.choice((0xFD, 0xFE))]) + data
            yield data
        elif r < 0.45:  # mutated valid packet
            b = bytearray(rng.choice(valid_pool))
            for _ in range(rng.randrange(1, 4)):
                b[rng.randrange(len(b))] = rng.getrandbits(8)
            yield bytes(b)
        elif r < 0.55:  # truncated or concatenated
            b = rng.choice(valid_pool)
            yield b[: rng.randrange(1, len(b))] if rng.random() < 0.7 else b + rng.choice(valid_pool)
        elif r < 0.62:  # bad CRC
            b = bytearray(rng.choice(valid_pool))
            b[-1] ^= 0x5A
            yield bytes(b)
        else:  # valid, hostile values
            r2 = rng.random()
            if r2 < 0.15:
                msg = _targeted_setpoint(rng)
            elif r2 < 0.22:
                msg = _targeted_attitude(rng)
            elif r2 < 0.3:
                msg = _targeted_command(rng)
            else:
                msg = _hostile_message(rng, hot if rng.random() < 0.6 else ids)
            enc.srcSystem = rng.choice((255, 255, 254, 1, 2, 0, 42))
            enc.srcComponent = rng.choice((0, 190, 1, 250, 100))
            try:
                b = msg.pack(enc)
            except Exception:  # noqa: BLE001 - a value pymavlink cannot pack (e.g. out-of-range int)
                continue
            enc.seq = (enc.seq + 1) % 256
            if len(valid_pool) < 4000:
                valid_pool.append(b)
            else:
                valid_pool[rng.randrange(len(valid_pool))] = b
            yield b


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_fuzz_every_port(tmp_path) -> None:
    inst = free_sitl_instance()
    extra_port = 15000 + 10 * inst + 7
    logf = open(tmp_path / "sitl.log", "wb")
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen([sys.executable, "-m", "chase", "-v", "sitl", "-I", str(inst), "--state-dir",
                             str(tmp_path / "state"), "--out", f"127.0.0.1:{extra_port}",
                             "--tlog", str(tmp_path / "fuzz.tlog")],
                            stdout=logf, stderr=subprocess.STDOUT, env=env, cwd=str(tmp_path))
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{14550 + 10 * inst}", source_system=255,
                                     source_component=190, dialect="ardupilotmega")
    raise_rcvbuf(gcs.port, "the fuzz GCS")
    extra = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    extra.bind(("127.0.0.1", extra_port))
    extra.settimeout(10)
    tcp_socks: list[socket.socket] = []
    try:
        hb = gcs.wait_heartbeat(timeout=30)
        assert hb is not None and proc.poll() is None
        _, extra_addr = extra.recvfrom(4096)  # where the second UDP output sends from
        gcs_addr = next(iter(gcs.clients))  # where the default UDP output sends from
        # The chaser hovering in GUIDED, armed; telemetry at 10 Hz to watch its envelope.
        gcs.mav.command_long_send(1, wc.WORLD_CONTROL_COMPID, wc.CMD_RESET, 0, 7, 1, 0, 0, 0, 0, 0)
        ack = gcs.recv_match(type="COMMAND_ACK", blocking=True, timeout=10)
        assert ack is not None and ack.command == wc.CMD_RESET and ack.result == 0
        # A monitor on its own TCP link (never fuzzed, so its stream rates stay as asked).
        mon = mavutil.mavlink_connection(f"tcp:127.0.0.1:{5760 + 10 * inst}", source_system=253,
                                         dialect="ardupilotmega")
        assert mon.wait_heartbeat(timeout=10) is not None
        for sysid in (1, 2):
            mon.mav.request_data_stream_send(sysid, 0, M.MAV_DATA_STREAM_ALL, 10, 1)

        # Send to every port: the default UDP output's socket, the --out socket, TCP connections.
        udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        udp.setblocking(False)
        for _ in range(3):
            s = socket.create_connection(("127.0.0.1", 5760 + 10 * inst), timeout=5)
            s.setblocking(False)
            tcp_socks.append(s)  # tcp_socks[0] never reads: its queue must be bounded, not fatal
        rng = random.Random(20240607)
        worst = {"speed": 0.0, "tilt": 0.0, "nonfinite": 0, "samples": 0}
        sent = 0
        t_start = time.monotonic()
        for data in _datagrams(rng, N_DATAGRAMS):
            target = gcs_addr if sent % 2 == 0 else extra_addr
            try:
                udp.sendto(data, target)
            except (BlockingIOError, OSError):
                time.sleep(0.002)
            if sent % 7 == 0:
                s = tcp_socks[1 + (sent // 7) % 2]
                try:
                    s.send(data)
                except (BlockingIOError, OSError):
                    pass
            sent += 1
            if sent % 200 == 0:
                time.sleep(0.004)  # pace a little: the kernel would drop the rest anyway
                for s in tcp_socks[1:]:
                    try:
                        while s.recv(65536):
                            pass
                    except (BlockingIOError, OSError):
                        pass
                _watch(mon, worst)
                _drain(gcs)
                assert proc.poll() is None, "SITL died during the fuzz"
            if sent % 25_000 == 0 and sent:
                # a peer that vanishes mid-stream
                tcp_socks[2].close()
                tcp_socks[2] = socket.create_connection(("127.0.0.1", 5760 + 10 * inst), timeout=5)
                tcp_socks[2].setblocking(False)
        elapsed = time.monotonic() - t_start
        assert sent >= N_DATAGRAMS * 0.95

        # Still alive and answering, still flying physically.
        assert proc.poll() is None
        deadline = time.monotonic() + 20
        answered = False
        while time.monotonic() < deadline and not answered:
            gcs.mav.command_long_send(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                                      0, 0, 0, 0, 0, 0)
            end = time.monotonic() + 1.0
            while time.monotonic() < end:
                m = gcs.recv_match(blocking=True, timeout=0.2)
                if m is not None and m.get_type() == "COMMAND_ACK" and m.command == M.MAV_CMD_REQUEST_MESSAGE \
                        and m.get_srcSystem() == 1:
                    answered = True
                    break
            _watch(mon, worst)
        assert answered, "SITL stopped answering after the fuzz"
        hb = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=5)
        assert hb is not None
        status = mon.recv_match(type="SYS_STATUS", blocking=True, timeout=5)
        assert worst["samples"] > 10, worst  # the monitor really watched the flight
        assert worst["nonfinite"] == 0
        assert worst["speed"] < 60.0, worst
        print(f"fuzz: {sent} datagrams in {elapsed:.1f} s; worst speed {worst['speed']:.1f} m/s, "
              f"tilt {math.degrees(worst['tilt']):.0f} deg; SYS_STATUS errors_comm "
              f"{status.errors_comm if status else '?'}")
    finally:
        for s in tcp_socks:
            s.close()
        if "mon" in locals():
            mon.close()
        gcs.close()
        extra.close()
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(15)
            except subprocess.TimeoutExpired:
                proc.kill()
        logf.close()
    assert proc.returncode == 0, (tmp_path / "sitl.log").read_text()[-3000:]
    # The tlog of the run reads back, and holds the whole story: check the envelope on all of it.
    conn = mavutil.mavlink_connection(str(tmp_path / "fuzz.tlog"), dialect="ardupilotmega")
    story = {"resets": 0, "arms": 0, "modes": [], "max_speed": 0.0, "max_alt": 0.0, "lpos": 0, "bad": 0,
             "sim_s": 0.0}
    armed_before = {1: False, 2: False}
    while (m := conn.recv_match()) is not None:
        t = m.get_type()
        if t == "COMMAND_ACK" and m.get_srcComponent() == wc.WORLD_CONTROL_COMPID and m.command == wc.CMD_RESET \
                and m.result == 0:
            story["resets"] += 1
        elif t == "HEARTBEAT" and m.get_srcComponent() == 1 and m.get_srcSystem() in (1, 2):
            armed = bool(m.base_mode & 128)
            story["arms"] += armed and not armed_before[m.get_srcSystem()]
            armed_before[m.get_srcSystem()] = armed
            if m.get_srcSystem() == 1 and (not story["modes"] or story["modes"][-1] != m.custom_mode):
                story["modes"].append(m.custom_mode)
        elif t == "LOCAL_POSITION_NED" and m.get_srcSystem() in (1, 2) and m.get_srcComponent() == 1:
            story["lpos"] += 1
            story["sim_s"] = max(story["sim_s"], m.time_boot_ms / 1000.0)
            vals = (m.x, m.y, m.z, m.vx, m.vy, m.vz)
            if not all(math.isfinite(v) for v in vals):
                story["bad"] += 1
                continue
            story["max_speed"] = max(story["max_speed"], math.sqrt(m.vx ** 2 + m.vy ** 2 + m.vz ** 2))
            story["max_alt"] = max(story["max_alt"], -m.z)
    print(f"fuzz story: {story}")
    for line in (tmp_path / "sitl.log").read_text().splitlines():
        if "link " in line or "endpoint:" in line:
            print(line.split(": ", 1)[-1])
    assert story["lpos"] > 20 and story["bad"] == 0
    assert story["max_speed"] < 60.0


def _watch(mon, worst) -> None:
    while (m := mon.recv_match(blocking=False)) is not None:
        _watch_msg(m, worst)


def _drain(conn) -> None:
    while conn.recv_match(blocking=False) is not None:
        pass


def _watch_msg(m, worst) -> None:
    t = m.get_type()
    if t == "LOCAL_POSITION_NED":
        worst["samples"] += 1
        vals = (m.x, m.y, m.z, m.vx, m.vy, m.vz)
        if not all(math.isfinite(v) for v in vals):
            worst["nonfinite"] += 1
        else:
            worst["speed"] = max(worst["speed"], math.sqrt(m.vx ** 2 + m.vy ** 2 + m.vz ** 2))
    elif t == "ATTITUDE":
        if not all(math.isfinite(v) for v in (m.roll, m.pitch, m.yaw)):
            worst["nonfinite"] += 1
        else:
            worst["tilt"] = max(worst["tilt"], abs(m.roll), abs(m.pitch))

"""Unit tests of the MAVLink face's parts that need no simulation: parsing robustness, per-source
sequence numbers, stream scheduling in sim time, STATUSTEXT chunking, the tlog format, routing and
the frame / type_mask conversion of GUIDED setpoints (recorded at the autopilot's guided API)."""

from __future__ import annotations

import math
import os
import random
import socket
import struct

import numpy as np
import pytest

os.environ["MAVLINK20"] = "1"

from autopilot_bridge.mavlink.component import Component, statustext_chunks  # noqa: E402
from autopilot_bridge.mavlink.dialect import MAVLink, mavlink  # noqa: E402
from autopilot_bridge.mavlink.guided import GuidedInput  # noqa: E402
from autopilot_bridge.mavlink.links import Link, parse_hostport  # noqa: E402
from autopilot_bridge.mavlink.streams import DATA_STREAM_GROUPS, STREAM_GROUPS, LinkStreams  # noqa: E402
from autopilot_bridge.mavlink.tlog import TlogWriter  # noqa: E402
from flightsim.geodesy import CMAC, ned_to_geodetic  # noqa: E402
from flightsim.state import VehicleState  # noqa: E402

M = mavlink


class _MemLink(Link):
    def __init__(self) -> None:
        super().__init__("mem", 0)
        self.sent: list[bytes] = []

    def write(self, data: bytes) -> bool:
        self.sent.append(data)
        return True


def _packet(msg, sysid=255, compid=0, seq=0) -> bytes:
    enc = MAVLink(None, srcSystem=sysid, srcComponent=compid)
    enc.seq = seq
    return msg.pack(enc)


def test_parser_survives_garbage_truncation_and_bad_crc() -> None:
    link = _MemLink()
    rng = random.Random(1)
    good = _packet(M.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
    bad_crc = bytearray(good)
    bad_crc[-1] ^= 0xFF
    chunks = [bytes(rng.getrandbits(8) for _ in range(rng.randrange(1, 300))) for _ in range(300)]
    chunks += [good[: rng.randrange(1, len(good))] for _ in range(50)] + [bytes(bad_crc)] * 20
    chunks += [bytes([0xFD, 0xFF, 0xFF, 0, 0, 1, 1, 0xFF, 0xFF, 0xFF]) + b"\0" * 300]  # unknown id, huge len
    for c in chunks:
        link.parse(c)
    # After all that, a clean packet still parses (the stream resynchronises on the next magic).
    msgs = link.parse(good + good)
    assert [m.get_type() for m in msgs][-1] == "HEARTBEAT"
    assert link.stats.rx_errors > 0


def test_sequence_numbers_are_per_link_and_source() -> None:
    link = _MemLink()
    hb = M.MAVLink_heartbeat_message(2, 3, 81, 0, 3, 3)
    for _ in range(3):
        link.send(hb, 1, 1)
    link.send(hb, 2, 1)
    parser = MAVLink(None)
    seqs = [(m.get_srcSystem(), m.get_seq()) for m in parser.parse_buffer(b"".join(link.sent))]
    assert seqs == [(1, 0), (1, 1), (1, 2), (2, 0)]


def test_stream_scheduler_is_exact_in_sim_time() -> None:
    st = LinkStreams()
    st.set_interval(30, 0.05, 0.0)  # 20 Hz
    st.set_interval(33, 1 / 3.0, 0.0)  # 3 Hz
    sent = {30: 0, 33: 0}
    dt = 1 / 400.0
    for k in range(1, 400 * 10 + 1):
        for mid in st.due(k * dt):
            sent[mid] += 1
    assert sent[30] == 1 + 200 and sent[33] == 1 + 30  # the first copy goes out at once
    # Re-sending the same request (MAVProxy does every 15 s) does not add copies.
    st.set_interval(30, 0.05, 10.0)
    assert st.due(10.0) == [] and st.next_due[30] == pytest.approx(10.05)
    st.set_interval(30, None, 10.0)
    assert 30 not in st.interval


def test_request_data_stream_groups() -> None:
    assert "PARAMS" not in DATA_STREAM_GROUPS[M.MAV_DATA_STREAM_ALL]
    assert "ADSB" not in DATA_STREAM_GROUPS[M.MAV_DATA_STREAM_ALL]
    st = LinkStreams()
    st.set_group_rate("POSITION", 4, 0.0)
    assert st.interval == {M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 0.25, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 0.25}
    st.set_interval(M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 0.02, 0.0)
    st.set_group_rate("POSITION", 4, 1.0)  # resets every message of the group
    assert st.interval[M.MAVLINK_MSG_ID_LOCAL_POSITION_NED] == 0.25
    assert st.default_interval(M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT) == 0.25
    assert M.MAVLINK_MSG_ID_ATTITUDE in STREAM_GROUPS["EXTRA1"]


def test_statustext_chunking() -> None:
    assert len(statustext_chunks(6, "short", 1)) == 1
    long = "x" * 120
    chunks = statustext_chunks(6, long, 7)
    assert [c.chunk_seq for c in chunks] == [0, 1, 2] and all(c.id == 7 for c in chunks)
    assert b"".join(c.text.encode() if isinstance(c.text, str) else c.text for c in chunks) == long.encode()
    assert len(statustext_chunks(6, "y" * 100, 2)) == 3  # a full last chunk is followed by an empty one


def test_tlog_format_reads_back_with_pymavlink(tmp_path) -> None:
    from pymavlink import mavutil

    path = tmp_path / "t.tlog"
    w = TlogWriter(path)
    link = _MemLink()
    t0 = 1_700_000_000.0
    for i in range(5):
        buf = link.send(M.MAVLink_attitude_message(i * 100, 0.1 * i, 0, 0, 0, 0, 0), 1, 1)
        w.write(t0 + i * 0.1, buf, 0)
    w.close()
    raw = path.read_bytes()
    assert struct.unpack(">Q", raw[:8])[0] // 1000 == int(t0 * 1000)
    conn = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    got = []
    while (m := conn.recv_match(type="ATTITUDE")) is not None:
        got.append((m.time_boot_ms, round(m._timestamp - t0, 3)))
    assert got == [(i * 100, round(i * 0.1, 3)) for i in range(5)]


def test_routing_rules() -> None:
    c = Component(1, 1)
    assert c.accepts(None, None) and c.accepts(0, 0) and c.accepts(1, 1) and c.accepts(1, 0)
    assert not c.accepts(2, 1) and not c.accepts(1, 100)
    wc = Component(1, 250)
    wc.accepts_broadcast = False
    assert wc.accepts(1, 250) and not wc.accepts(1, 0) and not wc.accepts(0, 0)


def test_parse_hostport() -> None:
    assert parse_hostport("127.0.0.1:14551") == ("127.0.0.1", 14551)
    assert parse_hostport("udp:10.0.0.2:14552") == ("10.0.0.2", 14552)
    with pytest.raises(ValueError):
        parse_hostport("nonsense")


# --- GUIDED conversion ------------------------------------------------------------------------
class _Recorder:
    def __init__(self) -> None:
        self.calls: list[tuple] = []

    def __getattr__(self, name):
        return lambda *a: self.calls.append((name, *a))


class _AP:
    def __init__(self, yaw: float = 0.0, pos=(10.0, 20.0, -5.0), guided: bool = True) -> None:
        self.state = VehicleState(position_ned=np.array(pos), euler=np.array([0.0, 0.0, yaw]))
        self.guided = _Recorder()
        self._in = guided
        self.home, self.home_set = CMAC, True
        self.params = {"GUID_OPTIONS": 0, "WPNAV_SPEED_UP": 250.0, "WPNAV_SPEED_DN": 150.0}

    def in_guided_mode(self) -> bool:
        return self._in


def _local(frame, mask, x=0.0, y=0.0, z=0.0, vx=0.0, vy=0.0, vz=0.0, ax=0.0, ay=0.0, az=0.0, yaw=0.0, yr=0.0):
    return M.MAVLink_set_position_target_local_ned_message(0, 1, 1, frame, mask, x, y, z, vx, vy, vz, ax, ay, az, yaw, yr)


VEL, POS, ACC, POSVEL = 0xDC7, 0xDF8, 0xC3F, 0xDC0


def test_local_frames_and_body_rotation() -> None:
    ap = _AP(yaw=math.pi / 2)  # facing east
    g = GuidedInput(ap, CMAC)
    g.handle_local(_local(M.MAV_FRAME_BODY_NED, VEL, vx=2.0))
    name, vel, acc, yaw = ap.guided.calls[-1]
    assert name == "set_velaccel" and np.allclose(vel, [0, 2, 0], atol=1e-12) and yaw.kind == "none"
    g.handle_local(_local(M.MAV_FRAME_LOCAL_NED, VEL, vx=2.0))
    assert np.allclose(ap.guided.calls[-1][1], [2, 0, 0])
    g.handle_local(_local(M.MAV_FRAME_BODY_OFFSET_NED, POS & ~0x400, x=1.0, z=-1.0, yaw=0.5))
    name, pos, yaw = ap.guided.calls[-1]
    assert name == "set_destination" and np.allclose(pos, [10, 21, -6]) and yaw.relative and yaw.kind == "angle"
    g.handle_local(_local(M.MAV_FRAME_LOCAL_OFFSET_NED, POS, x=1.0))
    assert np.allclose(ap.guided.calls[-1][1], [11, 20, -5])
    g.handle_local(_local(M.MAV_FRAME_BODY_NED, POS, x=1.0))  # BODY_NED position is an offset (code)
    assert np.allclose(ap.guided.calls[-1][1], [10, 21, -5])
    g.handle_local(_local(M.MAV_FRAME_LOCAL_NED, VEL & ~0x800, vx=1.0, yr=0.3))
    assert ap.guided.calls[-1][3].kind == "rate" and ap.guided.calls[-1][3].rate_rads == pytest.approx(0.3)
    g.handle_local(_local(M.MAV_FRAME_LOCAL_NED, POSVEL, x=1, vx=1))
    assert ap.guided.calls[-1][0] == "set_destination_posvelaccel"
    g.handle_local(_local(M.MAV_FRAME_LOCAL_NED, ACC, ax=1))
    assert ap.guided.calls[-1][0] == "set_accel"


@pytest.mark.parametrize("msg", [
    _local(M.MAV_FRAME_GLOBAL, VEL, vx=1.0),  # unsupported frame
    _local(M.MAV_FRAME_LOCAL_NED, 0x9FF),  # yaw only
    _local(M.MAV_FRAME_LOCAL_NED, 0x0DF8 & ~0x1C0),  # pos + acc without vel
    _local(M.MAV_FRAME_LOCAL_NED, VEL, vx=float("nan")),
    _local(M.MAV_FRAME_LOCAL_NED, VEL, vx=1001.0),
    _local(M.MAV_FRAME_LOCAL_NED, ACC, ax=float("inf")),
    _local(M.MAV_FRAME_LOCAL_NED, POS, x=float("nan")),
])
def test_bad_local_setpoints_stop_and_hold(msg) -> None:
    ap = _AP()
    GuidedInput(ap, CMAC).handle_local(msg)
    assert ap.guided.calls == [("stop_and_hold",)]


def test_ignored_outside_guided_and_force_set() -> None:
    ap = _AP(guided=False)
    g = GuidedInput(ap, CMAC)
    g.handle_local(_local(M.MAV_FRAME_GLOBAL, VEL, vx=1.0))  # not even a bad frame stops outside GUIDED
    ap2 = _AP()
    GuidedInput(ap2, CMAC).handle_local(_local(M.MAV_FRAME_LOCAL_NED, ACC | 0x200, ax=1.0))
    assert ap.guided.calls == [] and ap2.guided.calls == []


def test_global_int_frames() -> None:
    ap = _AP()
    g = GuidedInput(ap, CMAC)
    lat, lon, _ = ned_to_geodetic(CMAC, 30.0, -40.0, 0.0)

    def glob(frame, mask, alt=0.0, vx=0.0, la=lat, lo=lon):
        return M.MAVLink_set_position_target_global_int_message(0, 1, 1, frame, mask, int(round(la * 1e7)),
                                                                int(round(lo * 1e7)), alt, vx, 0, 0, 0, 0, 0, 0, 0)
    g.handle_global(glob(M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, POS, alt=12.0))
    name, pos, _ = ap.guided.calls[-1]
    assert name == "set_destination" and np.allclose(pos, [30, -40, -12], atol=0.02)
    g.handle_global(glob(M.MAV_FRAME_GLOBAL_INT, POS, alt=CMAC.alt_m + 7.0))
    assert np.allclose(ap.guided.calls[-1][1], [30, -40, -7], atol=0.02)
    g.handle_global(glob(M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT, POS, alt=3.0))
    assert np.allclose(ap.guided.calls[-1][1], [30, -40, -3], atol=0.02)
    g.handle_global(glob(M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT, POSVEL, alt=3.0, vx=1))  # no terrain with pos+vel
    g.handle_global(glob(M.MAV_FRAME_GLOBAL_INT, POS, la=95.0))  # bad latitude
    g.handle_global(glob(M.MAV_FRAME_LOCAL_NED, POS))  # not a global frame
    assert ap.guided.calls[-3:] == [("stop_and_hold",)] * 3
    g.handle_global(glob(M.MAV_FRAME_LOCAL_NED, VEL, vx=2.0))  # velocity only: frame unused, NED
    assert ap.guided.calls[-1][0] == "set_velaccel" and np.allclose(ap.guided.calls[-1][1], [2, 0, 0])


def test_udp_link_reads_from_any_peer() -> None:
    from autopilot_bridge.mavlink.links import UdpLink

    a = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    a.bind(("127.0.0.1", 0))
    a.setblocking(False)
    peer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    peer.bind(("127.0.0.1", 0))
    link = UdpLink("u", 0, a, peer.getsockname())
    try:
        assert link.send(M.MAVLink_heartbeat_message(2, 3, 81, 0, 3, 3), 1, 1)
        data, _ = peer.recvfrom(1000)
        peer.sendto(data, a.getsockname())
        import time
        time.sleep(0.05)
        assert [m.get_type() for m in link.read_ready()] == ["HEARTBEAT"]
    finally:
        link.close()
        peer.close()


# --- SET_ATTITUDE_TARGET ------------------------------------------------------------------------
def _att(mask, q=(1.0, 0.0, 0.0, 0.0), rates=(0.0, 0.0, 0.0), thrust=0.5):
    return M.MAVLink_set_attitude_target_message(0, 1, 1, mask, list(q), *rates, thrust)


@pytest.mark.parametrize("thrust, climb", [(0.5, 0.0), (1.0, 2.5), (0.75, 1.25), (0.0, -1.5), (0.25, -0.75),
                                           (7.0, 2.5), (-3.0, -1.5), (float("nan"), 0.0)])
def test_attitude_target_thrust_is_a_climb_rate(thrust, climb) -> None:
    ap = _AP()
    GuidedInput(ap, CMAC).handle_attitude(_att(0x07, thrust=thrust))
    (name, target), = ap.guided.calls
    assert name == "set_angle" and not target.use_thrust
    assert target.climb == pytest.approx(climb) and target.attitude == pytest.approx((0.0, 0.0, 0.0))


def test_attitude_target_decoding_rates_thrust_option_and_ignores() -> None:
    ap = _AP()
    g = GuidedInput(ap, CMAC)
    c, s = math.cos(0.25), math.sin(0.25)  # yaw 0.5 rad
    g.handle_attitude(_att(0x07, q=(c, 0.0, 0.0, s)))
    assert ap.guided.calls[-1][1].attitude == pytest.approx((0.0, 0.0, 0.5))
    g.handle_attitude(_att(0x80, rates=(0.1, -0.2, 0.3)))  # attitude ignored: rates alone
    t = ap.guided.calls[-1][1]
    assert t.attitude is None and t.body_rates == pytest.approx((0.1, -0.2, 0.3))
    ap.params["GUID_OPTIONS"] = 8  # bit 3: the thrust is thrust
    g.handle_attitude(_att(0x07, thrust=0.3))
    t = ap.guided.calls[-1][1]
    assert t.use_thrust and t.thrust == pytest.approx(0.3) and t.climb == 0.0
    ap_out = _AP(guided=False)
    GuidedInput(ap_out, CMAC).handle_attitude(_att(0x07))
    assert ap_out.guided.calls == []


@pytest.mark.parametrize("msg", [
    _att(0x47),  # thrust ignored
    _att(0x07, q=(0.9, 0.0, 0.0, 0.0)),  # not unit length
    _att(0x07, q=(float("nan"), 0.0, 0.0, 0.0)),
    _att(0x01, rates=(0.0, 0.1, 0.1)),  # some rates but not all
    _att(0x80, rates=(0.0, float("inf"), 0.0)),
    _att(0x80, rates=(0.0, 0.0, 1e6)),
])
def test_bad_attitude_targets_stop_and_hold(msg) -> None:
    ap = _AP()
    GuidedInput(ap, CMAC).handle_attitude(msg)
    assert ap.guided.calls == [("stop_and_hold",)]

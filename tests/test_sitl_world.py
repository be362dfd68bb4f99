"""The SITL process around the autopilots: lockstep and world control, determinism, parameters
(read/set/persist), mission protocol, the TCP server, free-running pacing, two instances side by
side, and the telemetry log. Real Autopilot, real JSBSim, real sockets, pymavlink clients."""

from __future__ import annotations

import math
import os
import time
from pathlib import Path

import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

from autopilot_bridge import world_control as wc  # noqa: E402
from autopilot_bridge.mavlink.dialect import mavlink  # noqa: E402

M = mavlink
GUIDED = 4


def of(msgs, mtype, sysid=1):
    return [m for m in msgs if m.get_type() == mtype and m.get_srcSystem() == sysid]


def world(h, cmd, *params):
    return h.command(cmd, *params, sysid=1, compid=wc.WORLD_CONTROL_COMPID)


def pattern(h):
    """Reset airborne with seed 5, fly a velocity/yaw-rate pattern; return the chaser's trajectory."""
    assert world(h, wc.CMD_RESET, 5, 1).result == M.MAV_RESULT_ACCEPTED
    for mid in (M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, M.MAVLINK_MSG_ID_ATTITUDE):
        h.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, mid, 50000)
        h.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, mid, 50000, sysid=2)
    traj = []
    for k in range(24):
        vx, vy, rate = (2.0, 0.0, 0.3) if k < 12 else (0.0, -1.5, -0.5)
        h.mav.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_BODY_OFFSET_NED, 0x5C7, 0, 0, 0,
                                                     vx, vy, 0.5 if k % 5 == 0 else 0.0, 0, 0, 0, 0, rate)
        msgs = h.advance(250)
        traj += [(m.time_boot_ms, m.x, m.y, m.z, m.vx, m.vy, m.vz) for m in of(msgs, "LOCAL_POSITION_NED")]
        traj += [(m.time_boot_ms, m.roll, m.pitch, m.yaw) for m in of(msgs, "ATTITUDE")]
        traj += [(2, m.time_boot_ms, m.x, m.y, m.z) for m in of(msgs, "LOCAL_POSITION_NED", 2)]
    return traj


@pytest.mark.slow
def test_lockstep_same_seed_same_commands_same_trajectory(sitl_factory) -> None:
    a = sitl_factory()
    first = pattern(a)
    again = pattern(a)  # a second episode in the same process
    b = sitl_factory()
    other = pattern(b)  # another process-equivalent instance
    assert len(first) > 200
    assert first == again == other  # bit for bit
    moved = [p for p in first if len(p) == 7]
    assert math.hypot(moved[-1][1] - moved[0][1], moved[-1][2] - moved[0][2]) > 5.0  # it really flew


def test_world_control_reset_pose_and_denials(sitl) -> None:
    h = sitl
    # An advance outside 1..60000 ms, a bad seed or pose: DENIED. Other commands to compid 250: UNSUPPORTED.
    assert world(h, wc.CMD_ADVANCE, 0).result == M.MAV_RESULT_DENIED
    assert world(h, wc.CMD_ADVANCE, 60001).result == M.MAV_RESULT_DENIED
    assert world(h, wc.CMD_RESET, -1, 0).result == M.MAV_RESULT_DENIED
    assert world(h, wc.CMD_RESET, float("nan"), 0).result == M.MAV_RESULT_DENIED
    assert world(h, wc.CMD_SET_POSE, 7, 0, 0, -5, 0).result == M.MAV_RESULT_DENIED  # no vehicle 7
    assert world(h, M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_UNSUPPORTED
    # The autopilot (compid 1) does not know the world commands, as a real ArduCopter.
    assert h.command(wc.CMD_ADVANCE, 100).result == M.MAV_RESULT_UNSUPPORTED
    # ADVANCE acks after the span with the simulated time in result_param2.
    h.mav.mav.command_long_send(1, wc.WORLD_CONTROL_COMPID, wc.CMD_ADVANCE, 0, 1500, 0, 0, 0, 0, 0, 0)
    ack = h.wait(lambda m: m.get_type() == "COMMAND_ACK" and m.command == wc.CMD_ADVANCE, 10)
    assert ack.result == 0 and ack.result_param2 == 1500
    # Reset airborne: chaser GUIDED, armed, hovering; clock back to 0.
    assert world(h, wc.CMD_RESET, 3, 1).result == M.MAV_RESULT_ACCEPTED
    h.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 100000)
    msgs = h.advance(2000)
    hb = of(msgs, "HEARTBEAT")[-1]
    assert hb.custom_mode == GUIDED and hb.base_mode & 128
    lp = of(msgs, "LOCAL_POSITION_NED")[-1]
    assert lp.z == pytest.approx(-10.0, abs=0.3) and math.hypot(lp.vx, lp.vy) < 0.1
    # SET_POSE places a vehicle hovering at rest.
    assert world(h, wc.CMD_SET_POSE, 1, 20, -10, -15, 90).result == M.MAV_RESULT_ACCEPTED
    lp = of(h.advance(1000), "LOCAL_POSITION_NED")[-1]
    assert (lp.x, lp.y, lp.z) == pytest.approx((20, -10, -15), abs=0.3)
    # Reset on the ground: a fresh boot, disarmed, STABILIZE.
    assert world(h, wc.CMD_RESET, 3, 0).result == M.MAV_RESULT_ACCEPTED
    hb = of(h.advance(1100), "HEARTBEAT")[-1]
    assert hb.custom_mode == 0 and not hb.base_mode & 128


def test_advance_is_denied_when_free_running(sitl_factory) -> None:
    h = sitl_factory(lockstep=False, speedup=5.0)
    assert world(h, wc.CMD_ADVANCE, 100).result == M.MAV_RESULT_DENIED
    # Free-running, time moves without ADVANCE, paced at up to 5x real time: a loaded machine runs
    # slower than asked (the clock re-bases), never faster. Heartbeats come at 1 Hz of simulated time,
    # read from ATTITUDE's time_boot_ms so the check holds at any achieved speed.
    assert h.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 100000).result == M.MAV_RESULT_ACCEPTED
    t0 = time.monotonic()
    beats, boot_ms = 0, []
    while time.monotonic() - t0 < 3.0:
        m = h.recv(0.1)
        if m is None or m.get_srcSystem() != 1:
            continue
        if m.get_type() == "HEARTBEAT" and boot_ms:
            beats += 1
        elif m.get_type() == "ATTITUDE":
            boot_ms.append(m.time_boot_ms)
    wall_s = time.monotonic() - t0
    sim_s = (boot_ms[-1] - boot_ms[0]) / 1000.0
    assert sim_s > 0.5  # time moved on its own
    assert sim_s <= 5.0 * wall_s * 1.1 + 0.2  # never faster than the asked speed-up
    assert abs(beats - sim_s) <= 1.5  # one heartbeat per simulated second


def test_parameters_read_set_persist(sitl_factory, tmp_path) -> None:
    state = tmp_path / "state"
    h = sitl_factory(state_dir=state)
    mav = h.mav.mav
    mav.param_request_read_send(1, 1, b"GUID_TIMEOUT", -1)
    pv = h.wait(lambda m: m.get_type() == "PARAM_VALUE")
    assert (pv.param_id, pv.param_value, pv.param_type) == ("GUID_TIMEOUT", 3.0, M.MAV_PARAM_TYPE_REAL32)
    idx, count = pv.param_index, pv.param_count
    mav.param_request_read_send(1, 1, b"", idx)
    assert h.wait(lambda m: m.get_type() == "PARAM_VALUE").param_id == "GUID_TIMEOUT"
    # SET: echoed with index 65535; unknown names and NaN get no reply; read-only is denied.
    mav.param_set_send(1, 1, b"GUID_TIMEOUT", 1.5, M.MAV_PARAM_TYPE_REAL32)
    pv = h.wait(lambda m: m.get_type() == "PARAM_VALUE")
    assert (pv.param_value, pv.param_index) == (1.5, 65535)
    mav.param_set_send(1, 1, b"NO_SUCH_PARAM", 1.0, M.MAV_PARAM_TYPE_REAL32)
    mav.param_set_send(1, 1, b"WPNAV_SPEED", float("nan"), M.MAV_PARAM_TYPE_REAL32)
    mav.param_request_read_send(1, 1, b"NO_SUCH_PARAM", -1)
    assert not [m for m in h.drain(0.5) if m.get_type() == "PARAM_VALUE"]
    mav.param_set_send(1, 1, b"FORMAT_VERSION", 1.0, M.MAV_PARAM_TYPE_INT16)
    st = h.wait(lambda m: m.get_type() == "STATUSTEXT")
    assert st.text == "Param write denied (FORMAT_VERSION)"
    assert h.wait(lambda m: m.get_type() == "PARAM_VALUE").param_value == 120.0
    # The intruder has its own table: sysid 2.
    mav.param_request_read_send(2, 1, b"SYSID_THISMAV", -1)
    assert h.wait(lambda m: m.get_type() == "PARAM_VALUE" and m.get_srcSystem() == 2).param_value == 2.0
    # PARAM_REQUEST_LIST: banner, then every parameter once with the total count.
    mav.param_request_list_send(1, 1)
    got: dict[int, str] = {}
    banner = []
    end = time.monotonic() + 10
    while len(got) < count and time.monotonic() < end:
        m = h.recv(0.2)
        if m is None:
            continue
        if m.get_type() == "STATUSTEXT":
            banner.append(m.text)
        elif m.get_type() == "PARAM_VALUE" and m.get_srcSystem() == 1:
            assert m.param_count == count
            got[m.param_index] = m.param_id
    assert sorted(got) == list(range(count)) and banner[0].startswith("ArduCopter V4")
    # A new SITL on the same state dir boots with the saved value; --wipe forgets it.
    h.close()
    h2 = sitl_factory(state_dir=state, instance=h.instance)  # parameters are saved per instance
    h2.mav.mav.param_request_read_send(1, 1, b"GUID_TIMEOUT", -1)
    assert h2.wait(lambda m: m.get_type() == "PARAM_VALUE").param_value == 1.5
    h2.close()
    h3 = sitl_factory(state_dir=state, instance=h.instance, wipe=True)
    h3.mav.mav.param_request_read_send(1, 1, b"GUID_TIMEOUT", -1)
    assert h3.wait(lambda m: m.get_type() == "PARAM_VALUE").param_value == 3.0


def test_mission_protocol_empty_upload_download(sitl) -> None:
    mav = sitl.mav.mav
    for mtype in (0, 1, 2):
        mav.mission_request_list_send(1, 1, mtype)
        mc = sitl.wait(lambda m: m.get_type() == "MISSION_COUNT")
        assert (mc.count, mc.mission_type) == (0, mtype)
    mav.mission_count_send(1, 1, 0, 0)
    assert sitl.wait(lambda m: m.get_type() == "MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    mav.mission_count_send(1, 1, 2, 0)
    for seq in range(2):
        rq = sitl.wait(lambda m: m.get_type() == "MISSION_REQUEST_INT")
        assert rq.seq == seq
        mav.mission_item_int_send(1, 1, seq, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_NAV_WAYPOINT, 0, 1,
                                  0, 0, 0, 0, -353632610 + seq * 100, 1491652300, 20.0 + seq, 0)
    assert sitl.wait(lambda m: m.get_type() == "MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    mav.mission_request_list_send(1, 1, 0)
    assert sitl.wait(lambda m: m.get_type() == "MISSION_COUNT").count == 2
    mav.mission_request_int_send(1, 1, 1, 0)
    item = sitl.wait(lambda m: m.get_type() == "MISSION_ITEM_INT")
    assert (item.seq, item.x, item.z) == (1, -353632510, 21.0)
    mav.mission_clear_all_send(1, 1, 0)
    assert sitl.wait(lambda m: m.get_type() == "MISSION_ACK").type == M.MAV_MISSION_ACCEPTED


def test_tcp_clients_have_their_own_stream_rates(sitl) -> None:
    h = sitl
    port = 5760 + 10 * h.instance
    tcp = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=254, dialect="ardupilotmega")
    try:
        assert tcp.wait_heartbeat(timeout=5) is not None  # idle heartbeat while paused, 1 Hz wall
        tcp.mav.request_data_stream_send(1, 0, M.MAV_DATA_STREAM_EXTRA1, 10, 1)
        time.sleep(0.3)
        msgs = h.advance(1000)
        assert not of(msgs, "ATTITUDE")  # the UDP client did not ask
        got = []
        end = time.monotonic() + 3
        while time.monotonic() < end:
            m = tcp.recv_match(blocking=True, timeout=0.2)
            if m is not None and m.get_type() == "ATTITUDE":
                got.append(m)
            if len(got) >= 10:
                break
        assert len(got) >= 10
    finally:
        tcp.close()


def test_two_instances_side_by_side(sitl_factory) -> None:
    a, b = sitl_factory(), sitl_factory()
    assert a.instance != b.instance
    world(a, wc.CMD_RESET, 1, 1)
    a.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 100000)
    b.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 100000)
    ma, mb = a.advance(1000), b.advance(500)
    assert of(ma, "LOCAL_POSITION_NED")[-1].z == pytest.approx(-10, abs=0.5)
    assert not of(mb, "LOCAL_POSITION_NED") and len(of(mb, "GLOBAL_POSITION_INT")) in (5, 6)
    assert of(mb, "GLOBAL_POSITION_INT")[-1].relative_alt < 500


def test_tlog_reads_back(sitl_factory, tmp_path) -> None:
    path = tmp_path / "run.tlog"
    h = sitl_factory(tlog=path)
    h.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 100000)
    h.advance(2000)
    h.close()
    conn = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    types: dict[str, int] = {}
    stamps = []
    while (m := conn.recv_match()) is not None:
        types[m.get_type()] = types.get(m.get_type(), 0) + 1
        stamps.append(m._timestamp)
    assert types.get("HEARTBEAT", 0) >= 4 and types.get("ATTITUDE", 0) >= 19
    assert types.get("COMMAND_LONG", 0) >= 2 and types.get("COMMAND_ACK", 0) >= 2  # both directions
    assert abs(stamps[0] - time.time()) < 3600 and stamps == sorted(stamps)


def test_protocol_details(sitl) -> None:
    """TIMESYNC, own-id loop drop, PREARM health bit, HOME_POSITION on set and on arming,
    CONDITION_YAW / DO_CHANGE_SPEED / DO_REPOSITION, EXTENDED_SYS_STATE on request."""
    h = sitl
    h.mav.mav.timesync_send(0, 123456789)
    ts = h.wait(lambda m: m.get_type() == "TIMESYNC" and m.tc1 != 0, what="TIMESYNC reply")
    assert ts.ts1 == 123456789
    # A packet carrying the vehicle's own ids is a loop: dropped, not answered.
    loop = M.MAVLink(None, srcSystem=1, srcComponent=1)
    h.mav.write(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0).pack(loop))
    assert not [m for m in h.drain(0.5) if m.get_type() == "COMMAND_ACK"]
    h.mav.mav.request_data_stream_send(1, 0, M.MAV_DATA_STREAM_EXTENDED_STATUS, 2, 1)
    msgs = h.advance(1000)
    prearm = M.MAV_SYS_STATUS_PREARM_CHECK
    st = of(msgs, "SYS_STATUS")[-1]
    assert st.onboard_control_sensors_present & prearm and not st.onboard_control_sensors_health & prearm
    assert not of(msgs, "HOME_POSITION")
    msgs = h.advance(7000)  # the estimator settles: home is set and announced unsolicited
    assert of(msgs, "HOME_POSITION") and of(msgs, "GPS_GLOBAL_ORIGIN")
    assert of(msgs, "SYS_STATUS")[-1].onboard_control_sensors_health & prearm
    assert of(msgs, "GPS_RAW_INT")[-1].fix_type >= 3 and of(msgs, "GPS_RAW_INT")[-1].satellites_visible == 10
    assert h.command(M.MAV_CMD_DO_SET_MODE, 1, GUIDED).result == 0
    lat_e7 = of(msgs, "GPS_RAW_INT")[-1].lat
    h.mav.mav.command_int_send(1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_DO_REPOSITION, 0, 0,
                               -1, 0, 0, 0, lat_e7 + 90, of(msgs, "GPS_RAW_INT")[-1].lon, 10)
    ack = h.wait(lambda m: m.get_type() == "COMMAND_ACK" and m.command == M.MAV_CMD_DO_REPOSITION)
    assert ack.result == M.MAV_RESULT_ACCEPTED  # in GUIDED (landed: stored, the copter stays down)
    assert h.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
    msgs = h.advance(500)
    assert of(msgs, "HOME_POSITION"), "arming resets home and re-announces it"
    assert h.command(M.MAV_CMD_CONDITION_YAW, 90, 30, 1, 0).result == M.MAV_RESULT_ACCEPTED
    assert h.command(M.MAV_CMD_CONDITION_YAW, 400, 30, 1, 0).result == M.MAV_RESULT_FAILED
    assert h.command(M.MAV_CMD_DO_CHANGE_SPEED, 1, 5).result == M.MAV_RESULT_ACCEPTED
    assert h.command(M.MAV_CMD_DO_SET_MODE, 1, 0).result == 0
    assert h.command(M.MAV_CMD_DO_REPOSITION, -1, 0, 0, 0, -35.36, 149.16, 10).result == M.MAV_RESULT_DENIED


@pytest.mark.slow
def test_gcs_failsafe_from_sysid_mygcs_heartbeats(sitl) -> None:
    """FS_GCS_ENABLE=5 (Land): armed by the first HEARTBEAT from SYSID_MYGCS (255), trips after
    FS_GCS_TIMEOUT (5 s) of silence; the copter lands (ArduCopter events.cpp)."""
    h = sitl
    h.mav.mav.param_set_send(1, 1, b"FS_GCS_ENABLE", 5, M.MAV_PARAM_TYPE_INT8)
    h.wait(lambda m: m.get_type() == "PARAM_VALUE")
    assert world(h, wc.CMD_RESET, 2, 1).result == 0
    for _ in range(10):  # a GCS heartbeat per simulated second
        h.mav.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        msgs = h.advance(1000)
    assert of(msgs, "HEARTBEAT")[-1].custom_mode == GUIDED
    msgs = h.advance(7000)
    assert of(msgs, "HEARTBEAT")[-1].custom_mode == 9  # LAND
    assert any("ailsafe" in (m.text or "") for m in msgs if m.get_type() == "STATUSTEXT")


def test_wait_tcp_blocks_boot_until_a_client(sitl_factory) -> None:
    import socket
    import threading

    from conftest import free_sitl_instance

    from autopilot_bridge.sitl import Sitl, SitlConfig

    inst = free_sitl_instance()
    udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    udp.bind(("127.0.0.1", 14550 + 10 * inst))
    udp.settimeout(1.0)
    import tempfile
    s = Sitl(SitlConfig(instance=inst, wait_tcp=True, state_dir=Path(tempfile.mkdtemp())))
    stop = threading.Event()
    th = threading.Thread(target=s.run, args=(stop,), daemon=True)
    th.start()
    try:
        with pytest.raises(socket.timeout):
            udp.recvfrom(1000)  # nothing until someone connects on TCP
        c = socket.create_connection(("127.0.0.1", 5760 + 10 * inst), timeout=5)
        data, _ = udp.recvfrom(1000)
        assert data[0] == 0xFD
        c.close()
    finally:
        stop.set()
        th.join(5)
        s.close()
        udp.close()


@pytest.mark.slow
def test_mission_player_drives_the_intruder(sitl_factory) -> None:
    """--mission: start poses from the mission, the intruder flown by the player through its own
    GUIDED API (so within the same limits as the chaser), deterministic for a seed."""
    root = Path(__file__).resolve().parents[1]
    h = sitl_factory(mission=root / "missions" / "straight_line.yaml")

    def episode():
        assert world(h, wc.CMD_RESET, 11, 1).result == 0
        h.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 200000, sysid=2)
        h.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 200000, sysid=1)
        msgs = []
        for _ in range(10):
            msgs += h.advance(1000)
        return msgs
    msgs = episode()
    intr = of(msgs, "LOCAL_POSITION_NED", 2)
    chaser = of(msgs, "LOCAL_POSITION_NED", 1)
    moved = math.hypot(intr[-1].x - intr[0].x, intr[-1].y - intr[0].y)
    assert moved > 3.0, f"the intruder moved only {moved:.1f} m"
    assert math.hypot(chaser[-1].vx, chaser[-1].vy) < 0.2  # the chaser holds (nobody commands it)
    # the intruder says whether it is evading (straight_line never does), about once a second
    evading = [m for m in of(msgs, "NAMED_VALUE_INT", 2) if m.name.rstrip("\x00") == "EVADING"]
    assert 8 <= len(evading) <= 12 and {m.value for m in evading} == {0}
    again = of(episode(), "LOCAL_POSITION_NED", 2)
    assert [(m.x, m.y, m.z) for m in again] == [(m.x, m.y, m.z) for m in intr]


def test_component_hook_sends_within_the_span(sitl) -> None:
    """A component added to the endpoint (the camera's way in) runs after every physics step: what
    it sends during a lockstep span arrives before the span's ack."""
    from autopilot_bridge.mavlink.component import Component

    class Ticker(Component):
        accepts_broadcast = False

        def __init__(self) -> None:
            super().__init__(1, 100)
            self.next = 0.0

        def update(self, now_s: float) -> None:
            if now_s >= self.next:
                self.next = now_s + 0.1
                self.send(M.MAVLink_named_value_float_message(int(now_s * 1000), b"tick", now_s))

        def heartbeat(self):
            return M.MAVLink_heartbeat_message(M.MAV_TYPE_CAMERA, M.MAV_AUTOPILOT_INVALID, 0, 0, 4, 3)

    h = sitl
    h.sitl.endpoint.add(Ticker())  # while paused, between spans
    msgs = h.advance(1000)
    ticks = [m for m in msgs if m.get_type() == "NAMED_VALUE_FLOAT" and m.get_srcComponent() == 100]
    assert len(ticks) == 10 and ticks[-1].value == pytest.approx(0.9025, abs=1e-4)  # sim time, 10 Hz
    cams = [m for m in msgs if m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 100]
    assert cams and h.mav.target_system == 1  # a camera heartbeat does not steal pymavlink's lock

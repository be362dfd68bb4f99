"""The vehicle client against a scripted MAVLink peer over real UDP: timeouts, refusals, heartbeats."""

from __future__ import annotations

import socket
import time

import pytest

from fake_copter import FakeCopter

from agent.vehicle import MAV_FRAME_BODY_OFFSET_NED, TYPE_MASK_VEL_YAWRATE, MavlinkVehicle, VehicleError, VehicleTimeout


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture()
def pair(request):
    port = _free_port()
    vehicle = MavlinkVehicle(f"udpin:127.0.0.1:{port}", heartbeat_timeout_s=3, command_timeout_s=0.3,
                             command_retries=1, link_timeout_s=1.0, arm_timeout_s=1.5, arm_retry_s=0.2)
    kwargs = getattr(request, "param", {})
    copter = FakeCopter(port, **kwargs).start()
    yield vehicle, copter
    copter.close()
    vehicle.close()


def test_connects_to_the_autopilot_not_the_camera(pair) -> None:
    vehicle, copter = pair
    t = vehicle.wait_heartbeat()
    assert (vehicle.sysid, vehicle.compid, t.mode, t.armed) == (1, 1, 0, False)
    vehicle.request_streams(10)
    vehicle.pump(0.5)
    assert vehicle.has_position() and vehicle.telemetry.yaw == pytest.approx(0.1)
    vehicle.set_mode(4)
    vehicle.arm()
    assert vehicle.armed and vehicle.mode == 4
    assert 511 in copter.commands and 176 in copter.commands and 400 in copter.commands


def test_setpoint_uses_body_frame_velocity_and_yaw_rate(pair) -> None:
    vehicle, copter = pair
    vehicle.wait_heartbeat()
    sent = []
    vehicle.mav.set_send_callback(sent.append)
    vehicle.send_velocity_body(1.0, -0.5, 0.25, 0.3)
    sp = [m for m in sent if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"][0]
    assert (sp.coordinate_frame, sp.type_mask) == (MAV_FRAME_BODY_OFFSET_NED, TYPE_MASK_VEL_YAWRATE) == (9, 1479)
    assert (sp.vx, sp.vy, sp.vz, sp.yaw_rate) == pytest.approx((1.0, -0.5, 0.25, 0.3))
    with pytest.raises(ValueError):
        vehicle.send_velocity_body(float("nan"), 0, 0, 0)


def test_no_heartbeat_is_a_clear_timeout() -> None:
    port = _free_port()
    with MavlinkVehicle(f"udpin:127.0.0.1:{port}", heartbeat_timeout_s=0.5) as vehicle:
        t0 = time.monotonic()
        with pytest.raises(VehicleTimeout, match="no heartbeat from an ArduPilot copter"):
            vehicle.wait_heartbeat()
        assert time.monotonic() - t0 < 2


def test_vehicle_that_stops_answering_raises_not_hangs(pair) -> None:
    vehicle, copter = pair
    vehicle.wait_heartbeat()
    copter.freeze()
    time.sleep(0.1)
    vehicle.pump(0.1)
    t0 = time.monotonic()
    with pytest.raises(VehicleTimeout, match="no COMMAND_ACK"):
        vehicle.set_mode(4)
    with pytest.raises(VehicleTimeout, match="silent"):
        time.sleep(1.1)
        vehicle.check_link()
    with pytest.raises(VehicleTimeout, match="lockstep"):
        vehicle.config.advance_timeout_s = 0.3
        vehicle.advance(100)
    assert time.monotonic() - t0 < 5


@pytest.mark.parametrize("pair", [{"prearm_failure": "Need Position Estimate"}], indirect=True)
def test_arming_gives_up_with_the_prearm_reason(pair) -> None:
    vehicle, copter = pair
    vehicle.wait_heartbeat()
    with pytest.raises(VehicleError, match="would not arm.*PreArm: Need Position Estimate"):
        vehicle.arm()


def test_a_real_copter_is_not_a_lockstep_simulator(pair) -> None:
    vehicle, _ = pair
    vehicle.wait_heartbeat()
    assert vehicle.probe_lockstep(timeout_s=0.3) is False

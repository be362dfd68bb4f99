"""Serial links (a flight controller on USB, a SiK radio): the baud reaches the device, in either of
MAVProxy's URL forms, and `chase fly` takes it; a pseudo-terminal stands in for the port."""

from __future__ import annotations

import logging
import os
import termios

import pytest

from agent.mavconn import DEFAULT_BAUD, connect, ensure_mavlink2, serial_device
from chase.cli import main


def test_serial_urls_parse_as_mavproxy_writes_them() -> None:
    assert serial_device("/dev/ttyUSB0,57600") == ("/dev/ttyUSB0", 57600)
    assert serial_device("/dev/ttyUSB0:921600") == ("/dev/ttyUSB0", 921600)
    assert serial_device("/dev/ttyACM0") == ("/dev/ttyACM0", DEFAULT_BAUD)
    assert serial_device("/dev/ttyACM0", 57600) == ("/dev/ttyACM0", 57600)
    assert serial_device("COM3,57600") == ("COM3", 57600)
    with pytest.raises(ValueError, match="says baud 57600 but 115200"):
        serial_device("/dev/ttyUSB0,57600", 115200)


@pytest.mark.parametrize(("url_tail", "baud", "speed"), [(",57600", None, termios.B57600),
                                                         ("", 921600, termios.B921600)])
def test_the_baud_reaches_the_port_and_mavlink_2_goes_out(url_tail, baud, speed) -> None:
    master, slave = os.openpty()
    conn = connect(os.ttyname(slave) + url_tail, baud=baud)
    try:
        attrs = termios.tcgetattr(conn.port.fd)
        assert attrs[4] == speed and attrs[5] == speed  # input and output speed set by pyserial
        conn.mav.heartbeat_send(18, 8, 0, 0, 4)  # an onboard controller's heartbeat
        raw = os.read(master, 280)
        parsed = ensure_mavlink2().MAVLink(None).parse_buffer(raw)
        assert raw[0] == 0xFD and parsed and parsed[0].get_type() == "HEARTBEAT"  # MAVLink 2 on the wire
    finally:
        conn.close()
        os.close(master)
        os.close(slave)


def test_fly_over_a_silent_serial_port_refuses_and_a_missing_one_says_so(caplog) -> None:
    master, slave = os.openpty()
    try:
        assert main(["fly", "--connect", os.ttyname(slave), "--baud", "57600", "--heartbeat-timeout", "0.5"]) == 2
    finally:
        os.close(master)
        os.close(slave)
    errors = " ".join(r.getMessage() for r in caplog.records if r.levelno >= logging.ERROR)
    assert "no heartbeat from an ArduPilot copter" in errors
    caplog.clear()
    assert main(["fly", "--connect", "/dev/no-such-serial-port,57600"]) == 2
    errors = " ".join(r.getMessage() for r in caplog.records if r.levelno >= logging.ERROR)
    assert "cannot open MAVLink endpoint '/dev/no-such-serial-port,57600'" in errors

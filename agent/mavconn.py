"""Opening a MAVLink connection the way the agent needs it: MAVLink 2, ardupilotmega, big buffers.

MAVLink 2 is required, not optional: CAMERA_IMAGE_CAPTURED (263), CAMERA_TRACKING_IMAGE_STATUS
(275) and COMMAND_ACK's result_param2 exist only on the v2 wire. pymavlink picks the wire
version from the MAVLINK20 environment variable when it loads a dialect, so it is set here and the
dialect is reloaded if mavutil was already imported in MAVLink 1 mode.
"""

from __future__ import annotations

import logging
import os
import socket
from typing import Any

os.environ["MAVLINK20"] = "1"

from pymavlink import mavutil  # noqa: E402  (must follow MAVLINK20)

log = logging.getLogger(__name__)

# A lockstep span with camera frames can deliver a few hundred datagrams before the agent reads.
RCVBUF_BYTES = 4 * 1024 * 1024


def ensure_mavlink2() -> Any:
    """Return the MAVLink 2 ardupilotmega dialect module, loading it if mavutil holds another."""
    os.environ["MAVLINK20"] = "1"
    if mavutil.current_dialect != "ardupilotmega" or "v20" not in mavutil.mavlink.__name__:
        mavutil.set_dialect("ardupilotmega")
    return mavutil.mavlink


DEFAULT_BAUD = 115200  # pymavlink's; a SiK telemetry radio and ArduPilot's SERIALn_BAUD 57 want 57600
NETWORK_PREFIXES = ("udp", "udpin:", "udpout:", "udpbcast:", "tcp:", "tcpin:")


def serial_device(url: str, baud: int | None = None) -> tuple[str, int]:
    """(device, baud) of a serial URL: ``/dev/ttyUSB0,57600`` or ``/dev/ttyUSB0:57600`` (MAVProxy's
    ``--master`` forms) or a bare device with ``baud`` (default ``DEFAULT_BAUD``). A baud in the URL
    and a different ``baud`` given is an error."""
    device, sep, tail = url.rpartition(",") if "," in url else url.rpartition(":")
    if sep and tail.isdigit() and device:
        if baud is not None and baud != int(tail):
            raise ValueError(f"{url!r} says baud {tail} but {baud} was given")
        return device, int(tail)
    return url, DEFAULT_BAUD if baud is None else baud


def connect(url: str, *, source_system: int = 255, source_component: int = 191, baud: int | None = None) -> Any:
    """Open ``url`` (``udpin:0.0.0.0:14550``, ``udpout:...``, ``tcp:127.0.0.1:5760``, a serial device
    such as ``/dev/ttyACM0`` or ``/dev/ttyUSB0,57600``) as MAVLink 2; ``baud`` for a serial device
    (default 115200, or the one in the URL).

    Raises OSError with the URL in the message when the endpoint cannot be opened (port in use,
    TCP refused, no such device). Default ids: sysid 255 (a GCS, the id ArduCopter's SYSID_MYGCS
    expects), component 191 (MAV_COMP_ID_ONBOARD_COMPUTER).
    """
    ensure_mavlink2()
    device, rate = (url, DEFAULT_BAUD) if url.startswith(NETWORK_PREFIXES) else serial_device(url, baud)
    try:
        conn = mavutil.mavlink_connection(
            device, baud=rate, source_system=source_system, source_component=source_component,
            autoreconnect=False, dialect="ardupilotmega",
        )
    except (OSError, socket.error) as exc:  # pyserial's SerialException is an OSError too
        raise OSError(f"cannot open MAVLink endpoint {url!r}: {exc}") from exc
    sock = getattr(conn, "port", None)
    if isinstance(sock, socket.socket):
        raise_rcvbuf(sock, url)
    return conn


def raise_rcvbuf(sock: socket.socket, what: str = "socket", size: int = RCVBUF_BYTES) -> int:
    """Ask for a ``size`` receive buffer; returns what the kernel granted (it reports double).

    A UDP datagram that arrives while the buffer is full is dropped without a word, and in lockstep
    the span's COMMAND_ACK is the last datagram of a burst, so a small buffer loses exactly the
    message the client waits for. SO_RCVBUF is capped by net.core.rmem_max (212 992 bytes on many
    kernels); SO_RCVBUFFORCE passes the cap where the process may (root, CAP_NET_ADMIN).
    """
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, size)
    except OSError:
        pass
    granted = sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)
    force = getattr(socket, "SO_RCVBUFFORCE", None)
    if granted < size and force is not None:
        try:
            sock.setsockopt(socket.SOL_SOCKET, force, size)
            granted = sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)
        except OSError:
            pass
    if granted < size:
        log.warning("receive buffer on %s is %d bytes (asked %d; net.core.rmem_max caps it): a long "
                    "lockstep span may drop datagrams", what, granted, size)
    return granted

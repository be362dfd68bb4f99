"""The one pymavlink dialect every byte of the endpoint goes through (MAVLink2, ardupilotmega).

``pymavlink.mavutil.mavlink`` is chosen from environment variables at import time; the endpoint must
not depend on how a test or the CLI set those, so it imports the generated v2 ardupilotmega module
directly (the module ``mavutil.mavlink`` is when ``MAVLINK20=1``).
"""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink

MAVLink = mavlink.MAVLink
MAVLinkMessage = mavlink.MAVLink_message
MAVError = mavlink.MAVError

# ArduCopter 4.6 identity reported in AUTOPILOT_VERSION and the banner.
FW_MAJOR, FW_MINOR, FW_PATCH = 4, 6, 2
FW_TYPE_OFFICIAL = mavlink.FIRMWARE_VERSION_TYPE_OFFICIAL
FLIGHT_SW_VERSION = (FW_MAJOR << 24) | (FW_MINOR << 16) | (FW_PATCH << 8) | FW_TYPE_OFFICIAL
FW_GIT_HASH = b"c4a5e177"  # 8 bytes, flight_custom_version
BANNER = f"ArduCopter V{FW_MAJOR}.{FW_MINOR}.{FW_PATCH} (chase-sitl)"

# Message ids that carry no target but are still vehicle-specific are broadcast to every component.
NO_TARGET = None


def target_of(msg: MAVLinkMessage) -> tuple[int | None, int | None]:
    """(target_system, target_component) of a message; None where the message has no such field."""
    fields = msg.fieldnames
    ts = getattr(msg, "target_system", None) if "target_system" in fields else None
    tc = getattr(msg, "target_component", None) if "target_component" in fields else None
    return ts, tc

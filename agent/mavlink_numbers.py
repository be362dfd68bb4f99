"""The agent's own copy of the simulator-only world-control numbers, plus MAVLink constants it uses.

``agent`` imports nothing from ``autopilot_bridge`` (it only has MAVLink), so the numbers of
``autopilot_bridge/world_control.py`` are repeated here; ``tests/test_world_control_numbers.py``
keeps the two copies equal. A real ArduCopter has no component 250 handling these commands: it
answers UNSUPPORTED (or nothing), so these are used only when the peer is our simulator.

- CMD_ADVANCE: param1 = milliseconds to simulate (lockstep only); acked after the span, with
  result_param2 = simulated time in ms (mod 2^31).
- CMD_RESET: param1 = seed (>= 0), param2 = 1 airborne (chaser hovering in GUIDED, armed), 0 ground.
- CMD_SET_POSE: param1 = sysid, param2..4 = north, east, down (m from home), param5 = yaw (deg).
"""

from __future__ import annotations

WORLD_CONTROL_COMPID = 250  # MAV_COMP_ID_SYSTEM_CONTROL
CMD_ADVANCE = 31010  # MAV_CMD_USER_1
CMD_RESET = 31011  # MAV_CMD_USER_2
CMD_SET_POSE = 31012  # MAV_CMD_USER_3
MAX_ADVANCE_MS = 60_000

# COMMAND_LONG params are float32: integers above 2^24 lose precision, so seeds are kept below it.
MAX_SEED = 2**24 - 1

# ArduCopter mode numbers (AC/mode.h), the ones the agent needs by name.
MODE_STABILIZE = 0
MODE_GUIDED = 4
MODE_LOITER = 5
MODE_RTL = 6
MODE_LAND = 9
MODE_BRAKE = 17

# Components.
CAMERA_COMPID = 100  # MAV_COMP_ID_CAMERA
CHASER_SYSID = 1
INTRUDER_SYSID = 2

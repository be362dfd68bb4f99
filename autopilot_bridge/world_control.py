"""World-control commands: the simulator-only MAVLink commands for lockstep and episode resets.

They travel as ordinary COMMAND_LONG to a dedicated component of the chaser's system, so a real
autopilot simply answers UNSUPPORTED and nothing else changes. ``agent`` keeps its own copy of these
numbers (it imports nothing from here); ``tests/test_world_control_numbers.py`` keeps them equal.

- WORLD_CONTROL_COMPID (MAV_COMP_ID_SYSTEM_CONTROL, 250) on sysid 1.
- CMD_ADVANCE (MAV_CMD_USER_1, 31010): param1 = milliseconds to simulate. Only in lockstep. The
  COMMAND_ACK (ACCEPTED) is sent after that span has been simulated and its telemetry, frames and
  tracker messages have been sent; result_param2 carries the simulated time in ms after the span
  (modulo 2^31). DENIED when not in lockstep or for a span outside 1..60000 ms.
- CMD_RESET (MAV_CMD_USER_2, 31011): param1 = seed (integer, >= 0), param2 = 1 to start both
  vehicles airborne (chaser hovering in GUIDED and armed, intruder on its mission), 0 for a fresh
  boot on the ground. Start poses come from the loaded mission (random ranges drawn from the seed)
  unless a CMD_SET_POSE follows.
- CMD_SET_POSE (MAV_CMD_USER_3, 31012): param1 = vehicle sysid, param2..4 = north, east, down
  in metres from home, param5 = yaw in degrees; the vehicle is placed there hovering at rest.
"""

WORLD_CONTROL_COMPID = 250
CMD_ADVANCE = 31010
CMD_RESET = 31011
CMD_SET_POSE = 31012
MAX_ADVANCE_MS = 60_000

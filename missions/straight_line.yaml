name: straight_line
description: >-
  The intruder starts 8-12 m in front of the chaser's camera and flies straight away at a steady
  speed, then stops: the simplest chase.
duration_s: 80
seed: 1
intruder_speed_mps: 3.0
start:
  chaser: {north: 0, east: 0, alt: 10, yaw_deg: 0}
  intruder: {relative_to: chaser, forward: [8, 12], right: [-1, 1], up: [-1, 1], yaw_deg: 0}
legs:
  - {type: velocity, heading_deg: 0, duration_s: 70}
  - {type: hover, duration_s: 10}

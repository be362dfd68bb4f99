name: zigzag
description: >-
  Zigzag north: 25 m legs alternately 35 deg either side of the track, corners rounded at speed.
duration_s: 90
seed: 2
intruder_speed_mps: 3.5
start:
  chaser: {north: 0, east: 0, alt: 12, yaw_deg: 0}
  intruder: {relative_to: chaser, forward: 10, up: 0}
legs:
  - {type: zigzag, heading_deg: 0, leg_length_m: 25, angle_deg: 35, count: 12}
  - {type: hover, duration_s: 10}

name: circle
description: >-
  Clockwise circles of 20 m radius at 4 m/s, entered tangentially from the start heading.
duration_s: 120
seed: 3
intruder_speed_mps: 4.0
start:
  chaser: {north: 0, east: 0, alt: 12, yaw_deg: 0}
  intruder: {relative_to: chaser, forward: 10, up: 0}
legs:
  - type: repeat
    count: forever
    legs:
      - {type: circle, radius_m: 20, direction: cw, turns: 1}

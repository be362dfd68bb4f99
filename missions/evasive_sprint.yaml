name: evasive_sprint
description: >-
  Wide 30 m circles at 2.5 m/s; when the chaser closes within 8 m the intruder doubles its speed
  for 4 s, and within 4 m it also side-steps 4 m across the chaser's line of sight.
duration_s: 120
seed: 7
intruder_speed_mps: 2.5
start:
  chaser: {north: 0, east: 0, alt: 12, yaw_deg: 0}
  intruder: {relative_to: chaser, forward: 10, up: 0}
legs:
  - type: repeat
    count: forever
    legs:
      - {type: circle, radius_m: 30, direction: ccw}
evasion:
  - {action: jink, within_m: 4, offset_m: 4, side: alternate, duration_s: 4, cooldown_s: 4}
  - {action: sprint, within_m: 8, speed_factor: 2.0, duration_s: 4, cooldown_s: 6}

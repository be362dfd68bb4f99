name: figure_eight
description: >-
  Figure-eights of two tangent 15 m circles (right lobe first), crossing at the start point.
duration_s: 120
seed: 4
intruder_speed_mps: 3.5
start:
  chaser: {north: -5, east: 0, alt: 12, yaw_deg: 0}
  intruder: {relative_to: chaser, forward: 10, up: 0, yaw_deg: 0}
legs:
  - type: repeat
    count: forever
    legs:
      - {type: figure_eight, radius_m: 15, first_turn: cw}

name: climb_dive
description: >-
  A square loop that climbs 8 m on two sides and dives 8 m on the others, at 3 m/s over the ground.
duration_s: 120
seed: 5
intruder_speed_mps: 3.0
start:
  chaser: {north: 0, east: 0, alt: 10, yaw_deg: 0}
  intruder: {relative_to: chaser, forward: 10, up: 0}
legs:
  - type: repeat
    count: forever
    legs:
      - {type: climb, altitude_change_m: 8, climb_speed_mps: 1.5, speed_mps: 3, heading_deg: 0}
      - {type: climb, altitude_change_m: -8, climb_speed_mps: 1.0, speed_mps: 3, heading_deg: 90}
      - {type: climb, altitude_change_m: 8, climb_speed_mps: 1.5, speed_mps: 3, heading_deg: 180}
      - {type: climb, altitude_change_m: -8, climb_speed_mps: 1.0, speed_mps: 3, heading_deg: 270}

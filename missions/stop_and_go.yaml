name: stop_and_go
description: >-
  A 40 m x 30 m rectangle flown at 4 m/s, stopping and hovering 3 s at every corner.
duration_s: 120
seed: 6
intruder_speed_mps: 4.0
start:
  chaser: {north: -10, east: 0, alt: 12, yaw_deg: 0}
  intruder: {north: 0, east: 0, alt: 12, yaw_deg: 0}
legs:
  - type: repeat
    count: forever
    legs:
      - {type: goto, north: 40, east: 0, alt: 12, stop: true}
      - {type: hover, duration_s: 3}
      - {type: goto, north: 40, east: 30, alt: 14, stop: true}
      - {type: hover, duration_s: 3}
      - {type: goto, north: 0, east: 30, alt: 12, stop: true}
      - {type: hover, duration_s: 3}
      - {type: goto, north: 0, east: 0, alt: 12, stop: true}
      - {type: hover, duration_s: 3}

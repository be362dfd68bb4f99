name: waypoint_route
description: >-
  A QGC WPL 110 route (sample_route.waypoints, as saved by Mission Planner): take off to 12 m,
  waypoints at 3 then 4 m/s (DO_CHANGE_SPEED), a 5 s loiter, items in all three altitude frames,
  and RTL.
duration_s: 150
seed: 9
intruder_speed_mps: 3.0
trigger: {when: chaser_airborne, altitude_m: 5}
start:
  chaser: {north: -12, east: 0, alt: 10, yaw_deg: 0}
  intruder: {north: 0, east: 0, alt: 10, yaw_deg: 0}
legs:
  - {type: route, file: sample_route.waypoints}

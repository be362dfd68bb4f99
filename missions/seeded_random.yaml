name: seeded_random
description: >-
  A random walk fixed by its own seed (the same route in every episode): 10-30 m steps, turns up
  to 60 deg, heights 8-20 m, within 80 m of where it starts; a light westerly with gusts.
duration_s: 120
seed: 8
intruder_speed_mps: 3.0
start:
  chaser: {north: 0, east: 0, alt: 12, yaw_deg: 0}
  intruder: {relative_to: chaser, forward: 10, up: 0}
legs:
  - {type: random_walk, duration_s: 120, step_m: [10, 30], max_turn_deg: 60, alt_m: [8, 20],
     radius_m: 80, seed: 42}
wind: {speed_mps: 2, from_deg: 270, gust_mps: 0.5}

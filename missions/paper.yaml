name: paper
description: >-
  The paper's episodes (Kainth et al., AIR'23): both drones start at random in (-5, 5) m per axis
  (about 10 m above home); the intruder's speed is drawn in 1-5 m/s per episode, it wanders at
  random and speeds up when the chaser gets close. The chaser starts facing the intruder, and draws
  with the intruder more than 25 deg above or below its horizon, or closer than 3 m, are redrawn so
  the camera starts seeing it.
duration_s: 150
intruder_speed_mps: [1, 5]
start:
  chaser: {north: [-5, 5], east: [-5, 5], alt: [5, 15], yaw_deg: face_intruder}
  intruder: {north: [-5, 5], east: [-5, 5], alt: [5, 15], yaw_deg: away_from_chaser}
  min_separation_m: 3
  max_elevation_deg: 25
legs:
  - {type: random_walk, duration_s: 150, step_m: [15, 40], max_turn_deg: 45, alt_m: [6, 20],
     radius_m: 120}
evasion:
  - {action: sprint, within_m: 4, speed_factor: 1.5, duration_s: 3, cooldown_s: 3}

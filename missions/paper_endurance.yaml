name: paper_endurance
description: >-
  The paper mission for the endurance run (`chase eval --endurance 30000 --mission paper_endurance`):
  the same starts, speeds, random walk and sprint evasion as `paper`, but the intruder keeps
  wandering for 51 minutes (30 000 steps of 0.1 s plus margin) instead of 150 s, so the chaser
  follows a moving intruder for the whole run rather than one that holds position after 1500 steps.
duration_s: 3060
intruder_speed_mps: [1, 5]
start:
  chaser: {north: [-5, 5], east: [-5, 5], alt: [5, 15], yaw_deg: face_intruder}
  intruder: {north: [-5, 5], east: [-5, 5], alt: [5, 15], yaw_deg: away_from_chaser}
  min_separation_m: 3
  max_elevation_deg: 25
legs:
  - {type: random_walk, duration_s: 3060, step_m: [15, 40], max_turn_deg: 45, alt_m: [6, 20],
     radius_m: 120}
evasion:
  - {action: sprint, within_m: 4, speed_factor: 1.5, duration_s: 3, cooldown_s: 3}

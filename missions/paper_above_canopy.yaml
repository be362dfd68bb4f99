name: paper_above_canopy
description: >-
  The paper mission with a clear line of sight: the same speeds, random walk and sprint evasion as
  `paper`, but both drones start 18-24 m above home and the intruder wanders 20-30 m up, above the
  crowns of the scene's forest (its trees within 150 m of home reach 17.9 m at most for the
  default --scene-seed 0), closer to the paper's world, whose forests are in the background. `paper`
  flies them at the treetops (6-20 m among 6-18 m trees), where crowns hide the intruder for
  seconds at a time (README, "The forest, not the detector").
duration_s: 150
intruder_speed_mps: [1, 5]
start:
  chaser: {north: [-5, 5], east: [-5, 5], alt: [18, 24], yaw_deg: face_intruder}
  intruder: {north: [-5, 5], east: [-5, 5], alt: [18, 24], yaw_deg: away_from_chaser}
  min_separation_m: 3
  max_elevation_deg: 25
legs:
  - {type: random_walk, duration_s: 150, step_m: [15, 40], max_turn_deg: 45, alt_m: [20, 30],
     radius_m: 120}
evasion:
  - {action: sprint, within_m: 4, speed_factor: 1.5, duration_s: 3, cooldown_s: 3}

# Start curricula for `perch-gym train --curriculum` (train/curriculum.py), one block per env id.
# Each stage is handed to PerchEnv.configure_start of every training vehicle: the incline
# (a number, or [low, high] drawn per reset) and the start distance from the board, m.
# Training moves on when `promote_at` of the last `window` finished training episodes perched;
# the last stage is the id's own task, and evaluation always runs the id's own task.
# The incline stages overlap: a perch learned on one range still works, roughly, at the
# low end of the next, so the success signal never vanishes (the shipped ceiling policy
# perches 72% of the time at 1 deg, 22% at 3 deg and never at 8 deg).
perch_gym/PerchCeiling-v0:
  promote_at: 0.6
  window: 100
  stages:
    - {incline_deg: 0.0, start_distance: 0.6}
    - {incline_deg: 0.0, start_distance: 0.8}
    - {incline_deg: 0.0, start_distance: 1.0}

perch_gym/PerchWall-v0:
  promote_at: 0.5
  window: 50
  stages:
    - {incline_deg: [0.0, 10.0], start_distance: 1.0}
    - {incline_deg: [5.0, 15.0], start_distance: 1.0}
    - {incline_deg: [10.0, 20.0], start_distance: 1.0}
    - {incline_deg: [15.0, 25.0], start_distance: 1.0}
    - {incline_deg: [20.0, 30.0], start_distance: 1.0}
    - {incline_deg: [25.0, 35.0], start_distance: 1.0}
    - {incline_deg: [30.0, 40.0], start_distance: 1.0}
    - {incline_deg: [35.0, 45.0], start_distance: 1.0}
    - {incline_deg: [40.0, 50.0], start_distance: 1.0}
    - {incline_deg: [45.0, 55.0], start_distance: 1.0}
    - {incline_deg: [50.0, 60.0], start_distance: 1.0}
    - {incline_deg: [55.0, 65.0], start_distance: 1.0}
    - {incline_deg: [60.0, 70.0], start_distance: 1.0}
    - {incline_deg: [65.0, 75.0], start_distance: 1.0}
    - {incline_deg: [70.0, 80.0], start_distance: 1.0}
    - {incline_deg: [75.0, 85.0], start_distance: 1.0}
    - {incline_deg: [80.0, 90.0], start_distance: 1.0}
    - {incline_deg: 90.0, start_distance: 1.0}

perch_gym/PerchGround-v0:
  promote_at: 0.5
  window: 50
  stages:
    - {incline_deg: [0.0, 20.0], start_distance: 1.0}
    - {incline_deg: [10.0, 30.0], start_distance: 1.0}
    - {incline_deg: [20.0, 40.0], start_distance: 1.0}
    - {incline_deg: [30.0, 50.0], start_distance: 1.0}
    - {incline_deg: [40.0, 60.0], start_distance: 1.0}
    - {incline_deg: [50.0, 70.0], start_distance: 1.0}
    - {incline_deg: [60.0, 80.0], start_distance: 1.0}
    - {incline_deg: [70.0, 90.0], start_distance: 1.0}
    - {incline_deg: [80.0, 100.0], start_distance: 1.0}
    - {incline_deg: [90.0, 110.0], start_distance: 1.0}
    - {incline_deg: [100.0, 120.0], start_distance: 1.0}
    - {incline_deg: [110.0, 130.0], start_distance: 1.0}
    - {incline_deg: [120.0, 140.0], start_distance: 1.0}
    - {incline_deg: [130.0, 150.0], start_distance: 1.0}
    - {incline_deg: [140.0, 160.0], start_distance: 1.0}
    - {incline_deg: [150.0, 170.0], start_distance: 1.0}
    - {incline_deg: [160.0, 180.0], start_distance: 1.0}
    - {incline_deg: 180.0, start_distance: 1.0}

perch_gym/Perch-v0:
  promote_at: 0.5
  window: 50
  stages:
    - {incline_deg: [0.0, 30.0], start_distance: 1.0}
    - {incline_deg: [0.0, 60.0], start_distance: 1.0}
    - {incline_deg: [0.0, 90.0], start_distance: 1.0}
    - {incline_deg: [0.0, 120.0], start_distance: 1.0}
    - {incline_deg: [0.0, 150.0], start_distance: 1.0}
    - {incline_deg: [0.0, 180.0], start_distance: 1.0}

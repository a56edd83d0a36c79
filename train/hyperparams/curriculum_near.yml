# A start-distance curriculum at the id's own incline (`perch-gym train --curriculum
# train/hyperparams/curriculum_near.yml`): the vehicle starts 0.55 m from the board
# (the nearest start the placement check allows with randomize=True) and moves back to
# the id's 1 m as the training episodes perch. For training from scratch: nothing about
# the incline changes, so no perch learned at one stage is lost at the next.
perch_gym/PerchWall-v0:
  promote_at: 0.5
  window: 50
  stages:
    - {incline_deg: 90.0, start_distance: 0.55}
    - {incline_deg: 90.0, start_distance: 0.7}
    - {incline_deg: 90.0, start_distance: 0.85}
    - {incline_deg: 90.0, start_distance: 1.0}

perch_gym/PerchGround-v0:
  promote_at: 0.5
  window: 50
  stages:
    - {incline_deg: 180.0, start_distance: 0.55}
    - {incline_deg: 180.0, start_distance: 0.7}
    - {incline_deg: 180.0, start_distance: 0.85}
    - {incline_deg: 180.0, start_distance: 1.0}

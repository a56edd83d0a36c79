# The ground's flip taught at 2 m, with a quarter of the vehicles reviewing
# (`perch-gym train --curriculum train/hyperparams/curriculum_flip_2m.yml`).
# As curriculum_flip_high.yml, but the start first moves out upside down to 2.0 m, the attitude is
# turned back toward the level hover there (more air below a slow turn), and the start comes down
# through 1.5 and 1.25 m to the task's 1 m. `review: 0.25`: a quarter of the training vehicles
# keep flying the stages already passed, the latest first, so that a passed flip is not forgotten.
# It reached 0.25 of the perched attitude in 28.7 min where flip_high took 54.8 min, and stalled
# there as that one did (docs/experiments/2026-12-24-residual-scale-and-ground-2m.md).
perch_gym/PerchGround-v0:
  promote_at: 0.5
  review: 0.25
  promote_on: evaluation
  eval_episodes: 20
  eval_every: 100000
  stages:
    - {incline_deg: 180.0, start_distance: 0.2, start_attitude: 1.0, reset_noise_scale: 0.3, randomize: false}
    - {start_distance: 0.4, reset_noise_scale: 0.5}
    - {start_distance: 0.7, reset_noise_scale: 1.0}
    - {start_distance: 1.0, randomize: true}
    - {start_distance: 1.5}
    - {start_distance: 2.0}
    - {start_attitude: 0.8}
    - {start_attitude: 0.6}
    - {start_attitude: 0.4}
    - {start_attitude: 0.25}
    - {start_attitude: 0.1}
    - {start_attitude: 0.0}
    - {start_distance: 1.5}
    - {start_distance: 1.25}
    - {start_distance: 1.0}

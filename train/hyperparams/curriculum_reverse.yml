# A reverse curriculum (`perch-gym train --curriculum train/hyperparams/curriculum_reverse.yml`):
# the first stage starts 0.2 m from the board already turned to the perched attitude
# (`start_attitude: 1`), without domain randomisation and with a third of the start noise,
# so that holding a perch is what the first episodes find; each stage starts farther and
# less turned, and the last is the id's own task (level hover 1 m away, randomised).
# Every start is the env's own physics (rotors at hover speed): no scripted states.
# Promotion is judged on 20 deterministic episodes from the stage's start every 100,000
# steps: PPO's action noise breaks for an instant perches that the policy itself holds
# (on the wall: 6 of 6 deterministic episodes perched where 0 of 6 noisy ones counted).
# The ceiling: its perched attitude is the level hover, so only the start distance moves.
perch_gym/PerchCeiling-v0:
  promote_at: 0.5
  promote_on: evaluation
  eval_episodes: 20
  eval_every: 100000
  stages:
    - {incline_deg: 0.0, start_distance: 0.2, reset_noise_scale: 0.3, randomize: false}
    - {start_distance: 0.35, reset_noise_scale: 0.5}
    - {start_distance: 0.5, reset_noise_scale: 1.0}
    - {start_distance: 0.7, randomize: true}
    - {start_distance: 0.85}
    - {start_distance: 1.0}

perch_gym/PerchWall-v0:
  promote_at: 0.5
  promote_on: evaluation
  eval_episodes: 20
  eval_every: 100000
  stages:
    - {incline_deg: 90.0, start_distance: 0.2, start_attitude: 1.0, reset_noise_scale: 0.3, randomize: false}
    - {start_distance: 0.3, start_attitude: 0.85, reset_noise_scale: 0.5}
    - {start_distance: 0.45, start_attitude: 0.7, reset_noise_scale: 1.0}
    - {start_distance: 0.6, start_attitude: 0.5, randomize: true}
    - {start_distance: 0.75, start_attitude: 0.3}
    - {start_distance: 0.9, start_attitude: 0.15}
    - {start_distance: 1.0, start_attitude: 0.0}

perch_gym/PerchGround-v0:
  promote_at: 0.5
  promote_on: evaluation
  eval_episodes: 20
  eval_every: 100000
  stages:
    - {incline_deg: 180.0, start_distance: 0.2, start_attitude: 1.0, reset_noise_scale: 0.3, randomize: false}
    - {start_distance: 0.3, start_attitude: 0.85, reset_noise_scale: 0.5}
    - {start_distance: 0.45, start_attitude: 0.7, reset_noise_scale: 1.0}
    - {start_distance: 0.6, start_attitude: 0.5, randomize: true}
    - {start_distance: 0.75, start_attitude: 0.3}
    - {start_distance: 0.9, start_attitude: 0.15}
    - {start_distance: 1.0, start_attitude: 0.0}

# The ground's flip taught high (`perch-gym train --curriculum train/hyperparams/curriculum_flip_high.yml`).
# In the reverse curriculum the start distance and the start attitude move together, so the
# vehicle meets the flip and the low start at once, and every run stalled there
# (docs/experiments/2026-12-17-ground-entropy-and-tqc.md). Here the start first moves out in the
# perched attitude (upside down above the board: the rotors must reverse at once) to 1.5 m, then
# the attitude is brought back to the level hover with 1.5 m of air below, and only then does the
# start come down to the task's 1 m. Every start is the env's own physics; promotion as in
# curriculum_reverse.yml (20 deterministic episodes from the stage's start every 100,000 steps).
perch_gym/PerchGround-v0:
  promote_at: 0.5
  promote_on: evaluation
  eval_episodes: 20
  eval_every: 100000
  stages:
    - {incline_deg: 180.0, start_distance: 0.2, start_attitude: 1.0, reset_noise_scale: 0.3, randomize: false}
    - {start_distance: 0.4, reset_noise_scale: 0.5}
    - {start_distance: 0.7, reset_noise_scale: 1.0}
    - {start_distance: 1.0, randomize: true}
    - {start_distance: 1.5}
    - {start_attitude: 0.8}
    - {start_attitude: 0.6}
    - {start_attitude: 0.4}
    - {start_attitude: 0.25}
    - {start_attitude: 0.1}
    - {start_attitude: 0.0}
    - {start_distance: 1.25}
    - {start_distance: 1.0}

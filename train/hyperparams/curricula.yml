# The curriculum `perch-gym train` stages a run with when --curriculum is not given, per
# algorithm and id (a file in this folder). `--curriculum none` trains on the id's own task
# from the first step; `--curriculum FILE` uses another schedule.
# The wall and the ground from scratch: PPO found no perch there in 10 M steps without one
# (docs/experiments/2026-12-14-from-scratch.md); the reverse curriculum starts near the board
# in the perched attitude and moves the start out to the task (docs/experiments/
# 2026-12-16-reverse-curriculum.md).
ppo:
  perch_gym/PerchWall-v0: curriculum_reverse.yml
  perch_gym/PerchGround-v0: curriculum_reverse.yml

# PPO for a residual policy on the paper's pipeline (perch-gym train --residual), in rl-zoo3's
# format. The network reads the observation and the pipeline's action (36 values) and outputs a
# correction that --residual-scale bounds; its mean starts at zero, so the first rollouts fly the
# pipeline with a small noise: std e^-1.5 = 0.22 of a correction, 0.045 of an action at scale 0.2.
# The pipeline runs in Python for each vehicle beside the batched env (about 0.6 ms a step each).
perch_gym/PerchCeiling-v0: &residual
  n_envs: 16
  n_timesteps: !!float 4e6
  policy: 'MlpPolicy'
  normalize: true
  n_steps: 1024
  batch_size: 512
  n_epochs: 10
  gamma: 0.995
  gae_lambda: 0.95
  learning_rate: !!float 1e-4
  ent_coef: 0.0
  clip_range: 0.2
  policy_kwargs: "dict(log_std_init=-1.5, optimizer_kwargs=dict(fused=True))"

perch_gym/PerchWall-v0:
  <<: *residual

perch_gym/PerchGround-v0:
  <<: *residual

perch_gym/Perch-v0:
  <<: *residual

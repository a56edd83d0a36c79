# PPO for the perching envs, in rl-zoo3's hyperparameter format (one block per env id).
# Env arguments (action type, randomisation) are in env.yml: rl-zoo3 takes them from
# --env-kwargs, not from this file.
# 16 vehicles x 1024 steps per update (batch 512) learn the ceiling steadily where 8 x 1024
# (batch 256) swung between 20% and 78% success; learning rate 1e-4 with clip 0.1 did not
# learn at all in 6 M steps (README, Training).
perch_gym/PerchCeiling-v0: &perch
  n_envs: 16
  n_timesteps: !!float 1.2e7
  policy: 'MlpPolicy'
  normalize: true
  n_steps: 1024
  batch_size: 512
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  ent_coef: 0.0
  clip_range: 0.2
  # torch's fused Adam: the same update as the default one in 0.78x the time on one CPU thread.
  policy_kwargs: "dict(optimizer_kwargs=dict(fused=True))"

# The wall and the ground start with an action noise of std 0.135 (log_std_init -2): at
# SB3's std 1, or 0.37, a policy that holds a perch deterministically loses it to the noise.
# From scratch they learn with the reverse curriculum
# (--curriculum train/hyperparams/curriculum_reverse.yml; docs/training/index.md).
perch_gym/PerchWall-v0:
  <<: *perch
  policy_kwargs: "dict(log_std_init=-2.0, optimizer_kwargs=dict(fused=True))"

perch_gym/PerchGround-v0:
  <<: *perch
  policy_kwargs: "dict(log_std_init=-2.0, optimizer_kwargs=dict(fused=True))"

perch_gym/Perch-v0:
  <<: *perch

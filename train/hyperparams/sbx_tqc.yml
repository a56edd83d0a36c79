# TQC in SBX (Stable-Baselines in JAX) for the perching envs, in rl-zoo3's hyperparameter format:
# the settings of tqc.yml (2 critics of 25 quantiles, the top 2 of each dropped) with 2 gradient
# steps after each vector step of 16 vehicles, one update per 8 env steps.
perch_gym/PerchCeiling-v0: &perch
  n_envs: 16
  n_timesteps: !!float 3e6
  policy: 'MlpPolicy'
  normalize: true
  learning_rate: !!float 3e-4
  buffer_size: 1000000
  batch_size: 256
  learning_starts: 10000
  train_freq: 1
  gradient_steps: 2
  gamma: 0.99
  tau: 0.005
  top_quantiles_to_drop_per_net: 2
  policy_kwargs: "dict(net_arch=[256, 256], n_quantiles=25)"

perch_gym/PerchWall-v0:
  <<: *perch

perch_gym/PerchGround-v0:
  <<: *perch

perch_gym/Perch-v0:
  <<: *perch

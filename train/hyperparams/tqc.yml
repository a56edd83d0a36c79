# TQC (sb3-contrib: SAC with a distributional critic whose top quantiles are dropped,
# Kuznetsov et al. 2020) for the perching envs, in rl-zoo3's hyperparameter format.
# 16 batched vehicles; every 4 steps (64 transitions) 8 gradient steps of 256. Networks of
# 128 x 128: on one CPU core a gradient step takes about 19 ms, against 84 ms at 256 x 256.
perch_gym/PerchCeiling-v0: &perch
  n_envs: 16
  n_timesteps: !!float 3e6
  policy: 'MlpPolicy'
  normalize: true
  learning_rate: !!float 3e-4
  buffer_size: 1000000
  batch_size: 256
  learning_starts: 20000
  train_freq: 4
  gradient_steps: 8
  gamma: 0.99
  tau: 0.005
  top_quantiles_to_drop_per_net: 2
  policy_kwargs: "dict(net_arch=[128, 128], n_critics=2, n_quantiles=25)"

perch_gym/PerchWall-v0:
  <<: *perch

perch_gym/PerchGround-v0:
  <<: *perch

perch_gym/Perch-v0:
  <<: *perch

# CrossQ (Bhatt et al., ICLR 2024: batch-renormalised critics, no target networks), SBX's
# implementation in JAX, for the perching envs in rl-zoo3's hyperparameter format.
# 16 batched vehicles; 2 gradient steps of 256 after each vector step (16 transitions):
# one update per 8 env steps, which keeps the run near 800 env steps/s on one core.
perch_gym/PerchCeiling-v0: &perch
  n_envs: 16
  n_timesteps: !!float 3e6
  policy: 'MlpPolicy'
  normalize: true
  learning_rate: !!float 1e-3
  buffer_size: 1000000
  batch_size: 256
  learning_starts: 10000
  train_freq: 1
  gradient_steps: 2
  gamma: 0.99
  policy_delay: 3
  policy_kwargs: "dict(net_arch=[256, 256])"

perch_gym/PerchWall-v0:
  <<: *perch

perch_gym/PerchGround-v0:
  <<: *perch

perch_gym/Perch-v0:
  <<: *perch

# SAC in SBX (Stable-Baselines in JAX) for the perching envs, in rl-zoo3's hyperparameter format:
# the settings of sac.yml with 16 batched vehicles and 2 gradient steps after each vector step
# (16 transitions), one update per 8 env steps. The entropy coefficient starts at 0.01 and the
# entropy aims at -8 nats for the 4 actions (SB3's "auto" starts at 1.0 and aims at -4): with the
# "auto" settings the policy stays too random to hold the pads at the ceiling (docs: Training).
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
  ent_coef: 'auto_0.01'
  target_entropy: -8.0
  policy_kwargs: "dict(net_arch=[256, 256])"

perch_gym/PerchWall-v0:
  <<: *perch

perch_gym/PerchGround-v0:
  <<: *perch

perch_gym/Perch-v0:
  <<: *perch

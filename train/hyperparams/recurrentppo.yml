# sb3-contrib's RecurrentPPO (an LSTM before the actor's and the critic's MLPs), rl-zoo3 format.
# The memory is what a plain network lacks on a randomised vehicle: the pipeline's actions depend
# on its phase, its plan and its throttle search, and a vehicle's mass and thrust show only in how
# it has responded (docs/experiments/2026-12-18-generalist-memory.md). The rollout is cut into
# sequences of n_steps per vehicle; the LSTM is trained through each minibatch's sequences.
# fused Adam as in ppo.yml. Env arguments are in env.yml.
perch_gym/PerchCeiling-v0: &recurrent
  n_envs: 16
  n_timesteps: !!float 1.2e7
  policy: 'MlpLstmPolicy'
  normalize: true
  n_steps: 512
  batch_size: 2048
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  ent_coef: 0.0
  clip_range: 0.2
  policy_kwargs: "dict(lstm_hidden_size=64, net_arch=[64, 64], optimizer_kwargs=dict(fused=True))"

perch_gym/PerchWall-v0:
  <<: *recurrent
  policy_kwargs: "dict(lstm_hidden_size=64, net_arch=[64, 64], log_std_init=-2.0, optimizer_kwargs=dict(fused=True))"

perch_gym/PerchGround-v0:
  <<: *recurrent
  policy_kwargs: "dict(lstm_hidden_size=64, net_arch=[64, 64], log_std_init=-2.0, optimizer_kwargs=dict(fused=True))"

perch_gym/Perch-v0:
  <<: *recurrent

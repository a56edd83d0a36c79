# RecurrentPPO policies that start from DAgger imitation of the scripted pipeline
# (`perch-gym imitate --student lstm`), in rl-zoo3's format. The network is built from
# policy_kwargs: the observation goes through a 256-unit LSTM, then a 256 x 256 MLP to the
# action (the actor; the critic has an LSTM of its own). Fine-tuning with
# `perch-gym train --algo recurrentppo --init-from RUN/model.zip --hyperparams
# train/hyperparams/recurrentppo_imitation.yml --env-kwargs '{"action_type": "rates"}'` must use
# this file too, so the networks match. The small action noise and the learning rate are
# ppo_imitation.yml's, for the same reasons.
perch_gym/Perch-v0: &imitation
  n_envs: 16
  n_timesteps: !!float 4e6
  policy: 'MlpLstmPolicy'
  normalize: true
  n_steps: 512
  batch_size: 2048
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 1e-5
  ent_coef: 0.0
  clip_range: 0.1
  policy_kwargs: "dict(lstm_hidden_size=256, net_arch=dict(pi=[256, 256], vf=[256, 256]), log_std_init=-3.5)"

perch_gym/PerchWall-v0:
  <<: *imitation

perch_gym/PerchGround-v0:
  <<: *imitation

perch_gym/PerchCeiling-v0:
  <<: *imitation

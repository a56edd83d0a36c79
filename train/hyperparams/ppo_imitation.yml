# PPO policies that start from DAgger imitation of the scripted pipeline (perch-gym imitate),
# in rl-zoo3's format. `perch-gym imitate` builds the network from policy_kwargs; fine-tuning
# with `perch-gym train --init-from RUN/model.zip --hyperparams train/hyperparams/ppo_imitation.yml
# --env-kwargs '{"action_type": "rates"}'` must use this file too, so the networks match.
# Wider than ppo.yml's 64 x 64 (a choice, not compared): the network must reproduce the
# pipeline's switches between phases (trajectory, MPC, throttle). The initial action noise
# of fine-tuning is small (std e^-3.5 = 0.030; `--init-from` sets it, whatever the source's):
# at std 0.135 the wall and ground DAgger networks crash within 0.7 s in every episode, at
# 0.03 they perch as often as without noise, and PPO learns only from rollouts that perch.
perch_gym/PerchWall-v0: &imitation
  n_envs: 16
  n_timesteps: !!float 4e6
  policy: 'MlpPolicy'
  normalize: true
  n_steps: 1024
  batch_size: 512
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 1e-5
  ent_coef: 0.0
  clip_range: 0.1
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), log_std_init=-3.5)"

perch_gym/PerchGround-v0:
  <<: *imitation

perch_gym/PerchCeiling-v0:
  <<: *imitation

perch_gym/Perch-v0:
  <<: *imitation

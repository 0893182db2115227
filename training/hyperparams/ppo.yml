# rl-zoo3 hyperparameters for the spherical-actuator environments (docs/training.md, "rl-zoo3"):
#
#   python -m rl_zoo3.train --algo ppo --env SphericalActuator-disturbed-v0 \
#       --gym-packages spherical_gym -conf training/hyperparams/ppo.yml
#
# rl-zoo3 builds its VecEnv from single environments (DummyVecEnv); the native batch recipes of
# `spherical-gym train` are faster. Torque mode with decisions every 10 control steps (100 Hz, the
# hold of the shipped `ppo` recipe), reward weights of that recipe; residual over the tuned
# AFLSMC preset on the noisy and stress scenarios. The leaderboard applies the action repeat and
# the residual options from a policy file's metadata: docs/training.md ("rl-zoo3") says how to
# export an rl-zoo3 run (its VecNormalize statistics and a sidecar with these options).
torque_100hz: &torque_100hz
  policy: 'MlpPolicy'
  n_envs: 16
  n_timesteps: !!float 2e6
  normalize: "{'norm_obs': True, 'norm_reward': False}"
  vec_env_wrapper:
    - spherical_gym.wrappers.VecActionRepeat:
        repeat: 10
  env_kwargs:
    horizon: 1000
    reward_weights:
      tracking: 0.1
      rate: 0.001
      effort: 0.001
      smoothness: 0.01
      termination_penalty: 1000.0
  n_steps: 256
  batch_size: 1024
  n_epochs: 10
  learning_rate: !!float 3e-4
  gamma: 0.98
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=[128, 128], log_std_init=-1.0)"

residual_tuned: &residual_tuned
  policy: 'MlpPolicy'
  n_envs: 16
  n_timesteps: !!float 1e6
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  n_steps: 256
  batch_size: 1024
  n_epochs: 5
  learning_rate: !!float 3e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-2.0)"

SphericalActuator-v0: *torque_100hz
SphericalActuator-nominal-v0: *torque_100hz
SphericalActuator-uncertain-v0: *torque_100hz
SphericalActuator-disturbed-v0: *torque_100hz

SphericalActuator-noisy-v0:
  <<: *residual_tuned
  env_kwargs:
    horizon: 1000
    action_mode: residual
    residual_controller: aflsmc@noisy
    residual_scale: 0.05
    reward_weights: {tracking: 100.0, rate: 0.01, effort: 0.001, smoothness: 0.1, termination_penalty: 1000.0}

SphericalActuator-stress-v0:
  <<: *residual_tuned
  env_kwargs:
    horizon: 1000
    action_mode: residual
    residual_controller: aflsmc@stress
    residual_scale: 0.05
    reward_weights: {tracking: 100.0, rate: 0.01, effort: 0.001, smoothness: 0.1, termination_penalty: 1000.0}

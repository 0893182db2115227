# rl-zoo3 hyperparameters for the spherical-actuator environments (docs/training.md, "rl-zoo3"):
#
#   python -m rl_zoo3.train --algo sac --env SphericalActuator-disturbed-v0 \
#       --gym-packages spherical_gym -conf training/hyperparams/sac.yml
#
# Torque mode deciding every 10 control steps (100 Hz) with the reward weights of the shipped
# `sac` recipe; residual over the tuned AFLSMC presets on the noisy and stress scenarios (the
# settings of `residual_sac_aflsmc`, correction of at most 5% of τ_max).
torque_100hz: &torque_100hz
  policy: 'MlpPolicy'
  n_envs: 8
  n_timesteps: !!float 2e5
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
  learning_rate: !!float 3e-4
  buffer_size: 200000
  batch_size: 256
  learning_starts: 2000
  train_freq: 1
  gradient_steps: 2
  gamma: 0.98
  tau: 0.005
  policy_kwargs: "dict(net_arch=[128, 128])"

residual_tuned: &residual_tuned
  policy: 'MlpPolicy'
  n_envs: 8
  n_timesteps: !!float 3e5
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  learning_rate: !!float 3e-4
  buffer_size: 300000
  batch_size: 256
  learning_starts: 5000
  train_freq: 8
  gradient_steps: 2
  gamma: 0.995
  tau: 0.005
  use_sde: True
  sde_sample_freq: 8
  policy_kwargs: "dict(net_arch=[128, 128], log_std_init=-3.0)"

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

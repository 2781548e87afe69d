# Exploratory variant (docs/agents.md, "What we tried"); rl-zoo3 layout.
UWManip-Track-v0:
  n_timesteps: !!float 2e5
  policy: 'MlpPolicy'
  n_envs: 8
  normalize: "dict(norm_obs=True, norm_reward=True)"
  learning_rate: !!float 1e-3
  buffer_size: 200000
  learning_starts: 5000
  batch_size: 256
  tau: 0.01
  gamma: 0.98
  train_freq: 1
  gradient_steps: 2
  policy_kwargs: "dict(net_arch=[128, 128])"
  env_wrapper: agents.features.ErrorFeaturesWrapper
UWManip-Position-v0:
  n_timesteps: !!float 2e5
  policy: 'MlpPolicy'
  n_envs: 8
  normalize: "dict(norm_obs=True, norm_reward=True)"
  learning_rate: !!float 1e-3
  buffer_size: 200000
  learning_starts: 5000
  batch_size: 256
  tau: 0.01
  gamma: 0.98
  train_freq: 1
  gradient_steps: 2
  policy_kwargs: "dict(net_arch=[128, 128])"
  env_wrapper: agents.features.ErrorFeaturesWrapper

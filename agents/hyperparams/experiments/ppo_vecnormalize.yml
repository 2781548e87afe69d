# The plain PPO recipe before issue 12 (VecNormalize running statistics, the env's quadratic reward): the shipped
# ("UWManip-Track-v0", "ppo") agent until then, 68 mrad on the compare seeds (docs/agents.md); rl-zoo3 layout.
UWManip-Track-v0:
  n_timesteps: !!float 5e6
  policy: 'MlpPolicy'
  n_envs: 16
  normalize: "dict(norm_obs=True, norm_reward=True)"
  learning_rate: !!float 3e-4
  n_steps: 256
  batch_size: 512
  n_epochs: 10
  gamma: 0.98
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=[128, 128], log_std_init=-1.0)"
  env_wrapper: agents.features.ErrorFeaturesWrapper
UWManip-Position-v0:
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  n_envs: 16
  normalize: "dict(norm_obs=True, norm_reward=True)"
  learning_rate: !!float 3e-4
  n_steps: 256
  batch_size: 512
  n_epochs: 10
  gamma: 0.98
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=[128, 128], log_std_init=-1.0)"
  env_wrapper: agents.features.ErrorFeaturesWrapper

# PPO residual agents (the agent's action, times scale, is added to the controller's), rl-zoo3 layout.
UWManip-Track-v0:
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  n_envs: 16
  normalize: "dict(norm_obs=True, norm_reward=True)"
  learning_rate: !!float 1e-4
  n_steps: 256
  batch_size: 512
  n_epochs: 10
  gamma: 0.98
  gae_lambda: 0.95
  clip_range: 0.1
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-2.0)"
  env_wrapper:
    - agents.residual.ResidualWrapper:
        controller: "TSMC+DOB"
        scale: 0.1
    - agents.features.ErrorFeaturesWrapper

UWManip-Position-v0:
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  n_envs: 16
  normalize: "dict(norm_obs=True, norm_reward=True)"
  learning_rate: !!float 1e-4
  n_steps: 256
  batch_size: 512
  n_epochs: 10
  gamma: 0.98
  gae_lambda: 0.95
  clip_range: 0.1
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-2.0)"
  env_wrapper:
    - agents.residual.ResidualWrapper:
        controller: "TSMC+DOB"
        scale: 0.1
    - agents.features.ErrorFeaturesWrapper

# PPO, the smooth plain agents: ppo.yml's recipe with an action-rate penalty in the training reward,
# action_rate * sum|a_k - a_(k-1)| (agents/rewards.py). The weight 16 is the point of the accuracy-smoothness
# front (sweeps/rl_track.yml, docs/agents.md) that the shipped ("UWManip-Track-v0", "ppo-smooth") comes from:
#   uwmanip train --algo ppo --hyperparams agents/hyperparams/ppo_smooth.yml --randomize --name ppo-smooth
UWManip-Track-v0:
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  n_envs: 16
  normalize: "dict(norm_obs=False, norm_reward=True)"
  learning_rate: !!float 3e-4
  n_steps: 256
  batch_size: 512
  n_epochs: 10
  gamma: 0.98
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=[128, 128], log_std_init=-1.0)"
  env_wrapper:
    - agents.features.TaskScaledFeaturesWrapper
    - agents.rewards.TrainingRewardWrapper: {kind: abs, action_rate: 16.0}
UWManip-Position-v0:
  n_timesteps: !!float 5e5
  policy: 'MlpPolicy'
  n_envs: 16
  normalize: "dict(norm_obs=False, norm_reward=True)"
  learning_rate: !!float 3e-4
  n_steps: 256
  batch_size: 512
  n_epochs: 10
  gamma: 0.98
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=[128, 128], log_std_init=-1.0)"
  env_wrapper:
    - agents.features.TaskScaledFeaturesWrapper
    - agents.rewards.TrainingRewardWrapper: {kind: abs, action_rate: 16.0}

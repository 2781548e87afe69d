# SAC hyperparameters, rl-zoo3 layout (python -m rl_zoo3.train --algo sac --env ... --conf-file this file).
# The recipe of ppo.yml: task-scaled features, the "abs" training reward, rewards normalised, observations not.
UWManip-Track-v0:
  n_timesteps: !!float 2e5
  policy: 'MlpPolicy'
  n_envs: 4
  normalize: "dict(norm_obs=False, norm_reward=True)"
  learning_rate: !!float 1e-3
  buffer_size: 200000
  learning_starts: 2000
  batch_size: 256
  tau: 0.01
  gamma: 0.98
  train_freq: 1
  gradient_steps: 1
  policy_kwargs: "dict(net_arch=[128, 128])"
  env_wrapper:
    - agents.features.TaskScaledFeaturesWrapper
    - agents.rewards.TrainingRewardWrapper: {kind: abs}
UWManip-Position-v0:
  n_timesteps: !!float 2e5
  policy: 'MlpPolicy'
  n_envs: 4
  normalize: "dict(norm_obs=False, norm_reward=True)"
  learning_rate: !!float 1e-3
  buffer_size: 200000
  learning_starts: 2000
  batch_size: 256
  tau: 0.01
  gamma: 0.98
  train_freq: 1
  gradient_steps: 1
  policy_kwargs: "dict(net_arch=[128, 128])"
  env_wrapper:
    - agents.features.TaskScaledFeaturesWrapper
    - agents.rewards.TrainingRewardWrapper: {kind: abs}

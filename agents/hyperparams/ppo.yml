# PPO hyperparameters, rl-zoo3 layout (python -m rl_zoo3.train --algo ppo --env ... --conf-file this file).
# The plain agents: task-scaled features (fixed scales, no running observation statistics; agents/features.py)
# and the "abs" training reward, whose slope does not vanish at zero error (agents/rewards.py); the rewards are
# normalised, the observations not. The earlier recipe is experiments/ppo_vecnormalize.yml (docs/agents.md).
# Positioning weighs sum|edot| 20 times more than tracking (sweeps/rl_position*.yml: weight 1 overshoots by 8%).
# The shipped agents come from the sweeps of docs/agents.md (the median of three seeds); the tracking one is
#   uwmanip train --algo ppo --env UWManip-Track-v0 --randomize --seed 2    # (the sweep trains on one thread)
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
    - agents.rewards.TrainingRewardWrapper: {kind: abs}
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
    - agents.rewards.TrainingRewardWrapper: {kind: abs, velocity: 20.0}   # damping: overshoot below 5%

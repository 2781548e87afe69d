# The positioning study's damping weights between 10 and 30 (sweeps/rl_position.yml has the controllers and the
# weights 1, 10 and 30 of sum|edot| in the "abs" training reward): 15 and 20, three training seeds each.
#   uwmanip sweep sweeps/rl_position_velocity.yml  # 6 trials, about 4 minutes on 2 cores
name: rl_position_velocity
env_ids: [UWManip-Position-v0]
disturbances: [paper]
policies:
  - algo: ppo
    name: ppo-velocity-15
    hyperparams:
      env_wrapper:
        - agents.features.TaskScaledFeaturesWrapper
        - agents.rewards.TrainingRewardWrapper: {kind: abs, velocity: 15.0}
  - algo: ppo
    name: ppo-velocity-20
    hyperparams:
      env_wrapper:
        - agents.features.TaskScaledFeaturesWrapper
        - agents.rewards.TrainingRewardWrapper: {kind: abs, velocity: 20.0}
train_seeds: [0, 1, 2]
eval_seeds: {start: 0, count: 30}
cpus_per_trial: 1

# The tracking study's smoothest end: plain PPO with action-rate weight 64, trained and validated on random paths
# like sweeps/rl_track.yml (which has the controllers and the weights 0-16) and evaluated on the same seeds.
# scripts/rl_study.py reads the tracking sweeps together.
#   uwmanip sweep sweeps/rl_track_smoother.yml     # 3 trials, about 6 minutes on 2 cores
name: rl_track_smoother
env_ids: [UWManip-Track-v0]
disturbances: [paper]
policies:
  - algo: ppo
    name: ppo-smooth-64
    train_env_kwargs: {randomize: true}
    hyperparams:
      env_wrapper:
        - agents.features.TaskScaledFeaturesWrapper
        - agents.rewards.TrainingRewardWrapper: {kind: abs, action_rate: 64.0}
train_seeds: [0, 1, 2]
eval_seeds: {start: 0, count: 30}
cpus_per_trial: 1

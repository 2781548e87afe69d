# The tracking study's low-pass action agents (agents/action_filter.py): PPO whose executed action is a
# first-order filter of the network's output (alpha 0.3: about 3 control periods of lag), without and with the
# action-rate penalty, trained and validated on random paths like sweeps/rl_track.yml and evaluated on the same
# seeds. scripts/rl_study.py reads both sweeps.
#   uwmanip sweep sweeps/rl_track_lowpass.yml      # 6 trials, about 12 minutes on 2 cores
name: rl_track_lowpass
env_ids: [UWManip-Track-v0]
disturbances: [paper]
policies:
  - algo: ppo
    name: ppo-lowpass
    train_env_kwargs: {randomize: true}
    hyperparams:
      env_wrapper:
        - agents.features.TaskScaledFeaturesWrapper
        - agents.rewards.TrainingRewardWrapper: {kind: abs}
        - agents.action_filter.LowPassActionWrapper: {alpha: 0.3}
  - algo: ppo
    name: ppo-lowpass-smooth-1
    train_env_kwargs: {randomize: true}
    hyperparams:
      env_wrapper:
        - agents.features.TaskScaledFeaturesWrapper
        - agents.rewards.TrainingRewardWrapper: {kind: abs, action_rate: 1.0}
        - agents.action_filter.LowPassActionWrapper: {alpha: 0.3}
train_seeds: [0, 1, 2]
eval_seeds: {start: 0, count: 30}
cpus_per_trial: 1

# The RL study of the tracking task (docs/agents.md, README): plain PPO over the action-rate weight of its
# training reward (the accuracy-smoothness front), SAC with the same recipe, and the controllers, all on the
# seeds of `uwmanip compare` ("paper" disturbances, the paper's path). The agents train and are validated on
# random paths (randomize: true), so none has memorised the path it is tested on; scripts/rl_study.py adds
# their evaluation on unseen random paths and draws the figures.
#   uwmanip sweep sweeps/rl_track.yml              # results/sweeps/rl_track/
#   python scripts/rl_study.py                     # docs/results/rl/: per-seed results, tables, figures
# 15 trials, two at a time: about 25 minutes on this 2-core machine (measured, docs/agents.md).
name: rl_track
env_ids: [UWManip-Track-v0]
disturbances: [paper]
policies:
  - controller: PID
  - controller: SMC
  - controller: TSMC+DOB
  - controller: CTC+DOB
  - algo: ppo                         # agents/hyperparams/ppo.yml: task-scaled features, "abs" reward
    name: ppo
    train_env_kwargs: {randomize: true}
  - algo: ppo
    name: ppo-smooth-1
    train_env_kwargs: {randomize: true}
    hyperparams:
      env_wrapper:
        - agents.features.TaskScaledFeaturesWrapper
        - agents.rewards.TrainingRewardWrapper: {kind: abs, action_rate: 1.0}
  - algo: ppo
    name: ppo-smooth-4
    train_env_kwargs: {randomize: true}
    hyperparams:
      env_wrapper:
        - agents.features.TaskScaledFeaturesWrapper
        - agents.rewards.TrainingRewardWrapper: {kind: abs, action_rate: 4.0}
  - algo: ppo
    name: ppo-smooth-16
    train_env_kwargs: {randomize: true}
    hyperparams:
      env_wrapper:
        - agents.features.TaskScaledFeaturesWrapper
        - agents.rewards.TrainingRewardWrapper: {kind: abs, action_rate: 16.0}
  - algo: sac                         # agents/hyperparams/sac.yml: the same features and reward
    name: sac
    timesteps: 300000
    train_env_kwargs: {randomize: true}
train_seeds: [0, 1, 2]
eval_seeds: {start: 0, count: 30}     # the seeds of `uwmanip compare`
cpus_per_trial: 1

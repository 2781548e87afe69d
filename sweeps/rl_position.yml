# The RL study of the positioning task: plain PPO (agents/hyperparams/ppo.yml's recipe) with more damping in its
# training reward (the weight of sum|edot|: 1, 10, 30) and with the action-rate penalty, over three training
# seeds, and the controllers, on the seeds of `uwmanip compare` ("paper" disturbances).
#   uwmanip sweep sweeps/rl_position.yml           # results/sweeps/rl_position/
#   python scripts/rl_study.py                     # docs/results/rl/
# 16 trials, about 6 minutes on 2 cores.
name: rl_position
env_ids: [UWManip-Position-v0]
disturbances: [paper]
policies:
  - controller: PID
  - controller: SMC
  - controller: TSMC+DOB
  - controller: CTC+DOB
  - algo: ppo
    name: ppo-velocity-1
    hyperparams:
      env_wrapper:
        - agents.features.TaskScaledFeaturesWrapper
        - agents.rewards.TrainingRewardWrapper: {kind: abs, velocity: 1.0}
  - algo: ppo
    name: ppo-velocity-10
    hyperparams:
      env_wrapper:
        - agents.features.TaskScaledFeaturesWrapper
        - agents.rewards.TrainingRewardWrapper: {kind: abs, velocity: 10.0}
  - algo: ppo
    name: ppo-velocity-30
    hyperparams:
      env_wrapper:
        - agents.features.TaskScaledFeaturesWrapper
        - agents.rewards.TrainingRewardWrapper: {kind: abs, velocity: 30.0}
  - algo: ppo
    name: ppo-smooth-4
    hyperparams:
      env_wrapper:
        - agents.features.TaskScaledFeaturesWrapper
        - agents.rewards.TrainingRewardWrapper: {kind: abs, velocity: 10.0, action_rate: 4.0}
train_seeds: [0, 1, 2]
eval_seeds: {start: 0, count: 30}
cpus_per_trial: 1

# The tracking study with the disturbance observer's estimate as an input: plain PPO whose network sees, after
# its task-scaled features, TSMC+DOB's estimate d_hat of the lumped disturbance (the same observer on the nominal
# model, fed the torque the arm executed; agents/observer_input.py), at the action-rate weights 0 and 16,
# trained and validated on random paths like sweeps/rl_track.yml and evaluated on the same seeds. The question:
# does the memory TSMC+DOB has (its observer) move the accuracy-smoothness front (docs/agents.md)?
#   uwmanip sweep sweeps/rl_track_observer.yml     # 7 trials
name: rl_track_observer
env_ids: [UWManip-Track-v0]
disturbances: [paper]
policies:
  - controller: TSMC+DOB
  - algo: ppo
    name: ppo-observer
    train_env_kwargs: {randomize: true}
    hyperparams:
      env_wrapper:
        - agents.observer_input.TaskScaledObserverWrapper
        - agents.rewards.TrainingRewardWrapper: {kind: abs}
  - algo: ppo
    name: ppo-observer-smooth-16
    train_env_kwargs: {randomize: true}
    hyperparams:
      env_wrapper:
        - agents.observer_input.TaskScaledObserverWrapper
        - agents.rewards.TrainingRewardWrapper: {kind: abs, action_rate: 16.0}
train_seeds: [0, 1, 2]
eval_seeds: {start: 0, count: 30}
cpus_per_trial: 1

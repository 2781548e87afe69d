# The tracking study with memory: plain PPO whose network sees its last 4 inputs (frame_stack: 4, SB3's
# VecFrameStack; agents/frame_stack.py), at the action-rate weights 0 and 16, trained and validated on random
# paths like sweeps/rl_track.yml and evaluated on the same seeds. The question: does a window of past
# measurements, through which the network can average the encoders' noise, move the accuracy-smoothness front
# (docs/agents.md, "what limits it")?
#   uwmanip sweep sweeps/rl_track_stack.yml        # 6 trials
name: rl_track_stack
env_ids: [UWManip-Track-v0]
disturbances: [paper]
policies:
  - controller: TSMC+DOB
  - algo: ppo
    name: ppo-stack4
    train_env_kwargs: {randomize: true}
    hyperparams:
      frame_stack: 4
  - algo: ppo
    name: ppo-stack4-smooth-16
    train_env_kwargs: {randomize: true}
    hyperparams:
      frame_stack: 4
      env_wrapper:
        - agents.features.TaskScaledFeaturesWrapper
        - agents.rewards.TrainingRewardWrapper: {kind: abs, action_rate: 16.0}
train_seeds: [0, 1, 2]
eval_seeds: {start: 0, count: 30}
cpus_per_trial: 1

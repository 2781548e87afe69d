# The PPO learner configurations of docs/agents.md ("Training speed"): arms x rollout length, mini-batch size and
# epochs, on the paper's path, two seeds each. Each configuration gets about the same training wall time (about
# a minute here: the step budgets follow the measured steps per second), since what counts is the wall time until
# the validation RMSE beats the controllers' (scripts/rl_study.py: time_to_result.csv, fig_learner_speed.png).
# Every rollout is 4096 steps.
#   uwmanip sweep sweeps/rl_speed.yml              # 12 trials, about 8 minutes on 2 cores
name: rl_speed
env_ids: [UWManip-Track-v0]
disturbances: [paper]
policies:
  - {algo: ppo, name: "16x256 b512 e10", timesteps: 401408,
     hyperparams: {n_envs: 16, n_steps: 256, batch_size: 512, n_epochs: 10}}
  - {algo: ppo, name: "16x256 b256 e10", timesteps: 245760,
     hyperparams: {n_envs: 16, n_steps: 256, batch_size: 256, n_epochs: 10}}
  - {algo: ppo, name: "32x128 b512 e10", timesteps: 393216,
     hyperparams: {n_envs: 32, n_steps: 128, batch_size: 512, n_epochs: 10}}
  - {algo: ppo, name: "32x128 b2048 e10", timesteps: 786432,
     hyperparams: {n_envs: 32, n_steps: 128, batch_size: 2048, n_epochs: 10}}
  - {algo: ppo, name: "64x64 b1024 e5", timesteps: 1064960,
     hyperparams: {n_envs: 64, n_steps: 64, batch_size: 1024, n_epochs: 5}}
  - {algo: ppo, name: "64x64 b4096 e10 lr1e-3", timesteps: 917504,
     hyperparams: {n_envs: 64, n_steps: 64, batch_size: 4096, n_epochs: 10, learning_rate: 0.001}}
train_seeds: [0, 1]
eval_seeds: {start: 0, count: 30}
cpus_per_trial: 1

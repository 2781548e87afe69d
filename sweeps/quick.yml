# A quick sweep: a controller and a small PPO agent over two training seeds, on the tracking task.
#   uwmanip sweep sweeps/quick.yml                 # Ray starts in this process; results/sweeps/quick/
# Three trials (TSMC+DOB; PPO with seeds 0 and 1), a minute or two on two cores.
name: quick
env_ids: [UWManip-Track-v0]
disturbances: [paper]
policies:
  - controller: TSMC+DOB              # evaluated as it is
  - algo: ppo                         # trained, then its best model (on the validation seeds) evaluated
    timesteps: 4096
    residual: null
    eval_every: 1024
    hyperparams: {n_envs: 4, n_steps: 256, batch_size: 256, n_epochs: 2}   # overrides of agents/hyperparams/ppo.yml
train_seeds: [0, 1]
eval_seeds: [7000, 7001, 7002]
validation_seeds: [900, 901]
cpus_per_trial: 1

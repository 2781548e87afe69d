# Issue 21 item 7: PPO with the shipped tracking recipe (agents/hyperparams/ppo.yml's UWManip-Track-v0 section, which
# the Alpha 5's ids borrow: task-scaled features, the "abs" reward) on the Reach Alpha 5's tracking task, trained on
# random paths, three training seeds; beside the controllers tuned for the Alpha 5, on the seeds of
# scripts/alpha5_compare.py ("paper" disturbances, scaled to the arm).
#   nice -n 19 uwmanip sweep sweeps/rl_alpha5.yml --max-concurrent 1     # results/sweeps/rl_alpha5/
name: rl_alpha5
env_ids: [UWManip-Alpha5-Track-v0]
disturbances: [paper]
policies:
  - controller: PID
  - controller: SMC
  - controller: TSMC+DOB
  - controller: CTC
  - controller: CTC+DOB
  - algo: ppo
    name: ppo
    train_env_kwargs: {randomize: true}
train_seeds: [0, 1, 2]
eval_seeds: {start: 0, count: 30}
cpus_per_trial: 1

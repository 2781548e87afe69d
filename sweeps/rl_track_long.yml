# Issue 22, longer budgets: the smooth tracking recipe (ppo-smooth-16 of rl_track.yml: task-scaled features, the
# "abs" reward, action-rate weight 16, trained on random paths under "paper") for 3M steps instead of 1M, five
# training seeds; evaluated on the paper's path under "paper" and "rough" beside TSMC+DOB and CTC+DOB. Does a
# three times longer run make the recipe consistent across seeds (rl_track.yml: median 2.26 mrad, mean 2.80)?
#   nice -n 19 uwmanip sweep sweeps/rl_track_long.yml --max-concurrent 1     # results/sweeps/rl_track_long/
name: rl_track_long
env_ids: [UWManip-Track-v0]
disturbances: [paper, rough]
policies:
  - controller: TSMC+DOB
  - controller: CTC+DOB
  - algo: ppo
    name: ppo-smooth-16-3M
    timesteps: 3000000
    train_disturbance: paper
    train_env_kwargs: {randomize: true}
    hyperparams:
      env_wrapper:
        - agents.features.TaskScaledFeaturesWrapper
        - agents.rewards.TrainingRewardWrapper: {kind: abs, action_rate: 16.0}
train_seeds: [0, 1, 2, 3, 4]
eval_seeds: {start: 0, count: 30}     # the seeds of `uwmanip compare`
cpus_per_trial: 1

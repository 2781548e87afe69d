# Issue 22, domain randomisation, first step: the smooth tracking recipe (ppo-smooth-16 of rl_track.yml) trained
# under the "rough" profile (every episode draws its current, plant error, payload and noise from the rough
# magnitudes, docs/disturbances.md) instead of "paper", on random paths; evaluated on the paper's path under
# "paper" and "rough" beside the controllers, over five training seeds.
#   nice -n 19 uwmanip sweep sweeps/rl_track_dr.yml --max-concurrent 1     # results/sweeps/rl_track_dr/
name: rl_track_dr
env_ids: [UWManip-Track-v0]
disturbances: [paper, rough]
policies:
  - controller: TSMC+DOB
  - controller: CTC+DOB
  - algo: ppo
    name: ppo-smooth-16-rough
    train_disturbance: rough
    train_env_kwargs: {randomize: true}
    hyperparams:
      env_wrapper:
        - agents.features.TaskScaledFeaturesWrapper
        - agents.rewards.TrainingRewardWrapper: {kind: abs, action_rate: 16.0}
train_seeds: [0, 1, 2, 3, 4]
eval_seeds: {start: 0, count: 30}     # the seeds of `uwmanip compare`
cpus_per_trial: 1

# The README's RL table: every algorithm over five training seeds on both tasks, with the paper's controllers
# as the reference, all evaluated on the compare seeds 0-29 under the "paper" disturbances.
#   uwmanip sweep sweeps/rl_table.yml              # results/sweeps/rl_table/: report.md, summary.csv, figures
#
# 46 trials: 4 agents x 5 seeds x 2 tasks, and 3 controllers x 2 tasks. Each agent trains with the step budget of
# its hyperparameter file (agents/hyperparams/: PPO 1M steps on tracking and 0.5M on positioning, the residual
# PPO 1M, SAC and TD3 200k), one CPU per trial. Estimated from the trial times of the RL study (docs/agents.md:
# PPO 1-4 min, SAC about 2 min per 100k steps), not measured: about 1.5-2 hours on a 2-core machine, two trials
# at a time; on a cluster, as fast as it has CPUs.
name: rl_table
env_ids: [UWManip-Position-v0, UWManip-Track-v0]
disturbances: [paper]
policies:
  - controller: PID
  - controller: SMC
  - controller: TSMC+DOB
  - algo: ppo
  - algo: ppo
    residual: TSMC+DOB                # agents/hyperparams/ppo_residual.yml
  - algo: sac
  - algo: td3
train_seeds: [0, 1, 2, 3, 4]
eval_seeds: {start: 0, count: 30}     # the seeds of `uwmanip compare` (training and validation use others)
cpus_per_trial: 1

# Robustness grids (what notebooks/03_robustness.ipynb runs): each group of the "paper" disturbances scaled
# from 0 to 6 times, the other groups as in the paper, for the controllers and the shipped tracking agents.
#   uwmanip sweep sweeps/robustness.yml            # 220 trials of 30 episodes; fig_grid_track_*.png
name: robustness
env_ids: [UWManip-Track-v0]
disturbances:
  - grid: ocean current
    base: paper
    scale: [0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 5.0, 6.0]
    fields: [current_speed, current_std, current_vertical_std]
  - grid: parameter uncertainty
    base: paper
    scale: [0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 5.0, 6.0]
    fields: [mass_uncertainty, hydro_uncertainty, payload_range, payload_change_mass]
  - grid: sensor noise
    base: paper
    scale: [0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 5.0, 6.0]
    fields: [q_noise_std, qd_noise_std]
  - grid: all                         # no fields: the whole profile scaled
    base: paper
    scale: [0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 5.0, 6.0]
policies:
  - controller: PID
  - controller: SMC
  - controller: TSMC+DOB
  - pretrained: ppo                   # shipped agents (agents.PRETRAINED), trained on "paper" only
  - pretrained: ppo-residual-tsmc+dob
eval_seeds: {start: 0, count: 30}
cpus_per_trial: 1

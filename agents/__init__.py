"""RL agents (Stable-Baselines3) for uwmanip-gym, and the ``uwmanip`` command line."""

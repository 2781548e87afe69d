"""Compiled reference of an arm's task (uwmanip_gym.arms.tasks): q_d(t), qd_d(t), qdd_d(t) of an ARM_TASK record."""

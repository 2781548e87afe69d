"""Checks several agent tests share: a tiny PPO trained by `uwmanip train`'s function, an agent acting batched
as per episode, and a training VecEnv wrapper against its single-env version."""

from __future__ import annotations

from pathlib import Path

import numpy as np

TRACK = "UWManip-Track-v0"
SHORT = {"dt": 0.05}                                # Track at dt 0.05: 140-step episodes


def train_tiny_ppo(folder: Path, extra: str = "", wrappers: str = "    - agents.features.TaskScaledFeaturesWrapper\n"
                   ) -> Path:
    """A 512-step PPO on short tracking episodes (``extra``: more YAML keys, each "  key: value\\n"); the run."""
    from agents.train import train

    cfg = folder / "ppo_tiny.yml"
    cfg.write_text(f"{TRACK}:\n  n_timesteps: 512\n  n_envs: 4\n  n_steps: 64\n  batch_size: 64\n  n_epochs: 1\n"
                   "  normalize: \"dict(norm_obs=False, norm_reward=True)\"\n"
                   f"  policy_kwargs: \"dict(net_arch=[16, 16])\"\n{extra}  env_wrapper:\n{wrappers}")
    return train("ppo", TRACK, hyperparams=cfg, runs_dir=folder / "runs", progress=False, eval_seeds=[900],
                 env_kwargs=SHORT)


def stage_of(meta: dict, key: str) -> dict | None:
    """The entry of stage ``key`` in a policy.json's ``pipeline``, or None."""
    return next((s for s in meta["pipeline"] if s["stage"] == key), None)


def assert_batched_equals_per_episode(folder: Path, seeds=(1, 2, 3)) -> None:
    """The agent in folder commands bitwise the same torques batched and one episode at a time."""
    from agents.policy import AgentPolicy
    from uwmanip_gym.evaluation import evaluate

    policies = {"agent": lambda env: AgentPolicy.load(folder, env=env)}
    batched = evaluate(policies, TRACK, list(seeds), env_kwargs=SHORT, progress=False, keep_traces=True)
    single = evaluate(policies, TRACK, list(seeds), env_kwargs=SHORT, progress=False, keep_traces=True,
                      batched=False)
    for a, b in zip(batched.episodes, single.episodes):
        np.testing.assert_array_equal(a.trace["tau"], b.trace["tau"])


def assert_vec_equals_singles(venv, singles, actions: np.ndarray, seed: int) -> int:
    """A wrapped SB3 VecEnv (reset with seeds seed, seed + 1, ...) against the single-env wrappers, one per row:
    the same observations at reset, every step and as terminal_observation; returns the episodes that ended."""
    obs = venv.reset()
    np.testing.assert_array_equal(obs, np.stack([s.reset(seed=seed + i)[0] for i, s in enumerate(singles)]))
    ended = 0
    for k in range(len(actions)):
        obs, _, dones, infos = venv.step(actions[k])
        for i, s in enumerate(singles):
            o, _, term, trunc, _ = s.step(actions[k, i])
            assert dones[i] == (term or trunc), (k, i)
            if dones[i]:
                ended += 1
                np.testing.assert_array_equal(infos[i]["terminal_observation"], o, err_msg=f"terminal {k} {i}")
                o, _ = s.reset()
            np.testing.assert_array_equal(obs[i], o, err_msg=f"step {k} env {i}")
    return ended

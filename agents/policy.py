"""A trained agent as a self-contained policy: observation normalisation and the residual controller inside.

``AgentPolicy.predict`` has SB3's signature and handles single and batched observations, so the evaluation and
``uwmanip compare`` treat an agent exactly like a controller.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3 import PPO, SAC, TD3

from agents.features import error_features
from agents.residual import combine, make_controller

__all__ = ["ALGORITHMS", "AgentPolicy"]

ALGORITHMS = {"sac": SAC, "td3": TD3, "ppo": PPO}
META_FILE = "policy.json"


class AgentPolicy:
    """An SB3 model plus what it needs to act on raw observations.

    Args:
        model: the trained SB3 algorithm.
        obs_rms: (mean, var) of VecNormalize's observation statistics, or None.
        clip_obs, epsilon: VecNormalize's clipping and epsilon.
        residual: (controller name, scale) for a residual agent, or None.
        design: the env (or ``env.unwrapped``) whose design data (nominal model, observation layout) the
            residual controller and the error features use.
        features: the agent sees :func:`agents.features.error_features` of the observation.
    """

    def __init__(self, model, obs_rms: tuple[np.ndarray, np.ndarray] | None = None, clip_obs: float = 10.0,
                 epsilon: float = 1e-8, residual: tuple[str, float] | None = None, design=None,
                 features: bool = False):
        self.model = model
        self.features = features
        self.layout = getattr(getattr(design, "unwrapped", design), "obs_layout", None)
        if features and self.layout is None:
            raise ValueError("error features need the env's observation layout (design=env)")
        self.obs_rms = obs_rms
        self.clip_obs = clip_obs
        self.epsilon = epsilon
        self.residual = residual
        self.controller = None
        if residual is not None:
            if design is None:
                raise ValueError("a residual agent needs the env's design data (design=env)")
            self.controller = make_controller(residual[0], getattr(design, "unwrapped", design))

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        if self.obs_rms is None:
            return obs
        mean, var = self.obs_rms
        return np.clip((obs - mean) / np.sqrt(var + self.epsilon), -self.clip_obs, self.clip_obs).astype(np.float32)

    def reset(self) -> None:
        if self.controller is not None:
            self.controller.reset()

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        obs = np.asarray(observation, dtype=np.float32)
        x = error_features(obs, self.layout) if self.features else obs
        action, _ = self.model.predict(self.normalize(x), deterministic=deterministic)
        if self.controller is not None:
            a_ctrl, _ = self.controller.predict(obs, episode_start=episode_start)
            action = combine(a_ctrl, action, self.residual[1])
        return np.asarray(action, dtype=np.float32), state

    # ---- persistence ------------------------------------------------------------------------------------------
    def save(self, folder: str | Path, algo: str, extra: dict[str, Any] | None = None) -> None:
        """Write model.zip, the normalisation statistics and policy.json into folder."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        self.model.save(folder / "model.zip", exclude=["replay_buffer", "rollout_buffer"])
        meta = {"algo": algo, "residual": list(self.residual) if self.residual else None,
                "features": self.features, "clip_obs": self.clip_obs, "epsilon": self.epsilon, **(extra or {})}
        if self.obs_rms is not None:
            np.savez(folder / "obs_rms.npz", mean=self.obs_rms[0], var=self.obs_rms[1])
        (folder / META_FILE).write_text(json.dumps(meta, indent=1))

    @classmethod
    def load(cls, folder: str | Path, design=None) -> "AgentPolicy":
        folder = Path(folder)
        meta = json.loads((folder / META_FILE).read_text())
        model = ALGORITHMS[meta["algo"]].load(folder / "model.zip", device="cpu")
        obs_rms = None
        if (folder / "obs_rms.npz").exists():
            with np.load(folder / "obs_rms.npz") as z:
                obs_rms = (z["mean"], z["var"])
        residual = tuple(meta["residual"]) if meta["residual"] else None
        policy = cls(model, obs_rms, meta["clip_obs"], meta["epsilon"], residual, design,
                     meta.get("features", False))
        policy.meta = meta
        return policy

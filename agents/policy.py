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
from baselines.controller import require_finite
from uwmanip_gym import ObsLayout

__all__ = ["ALGORITHMS", "AgentPolicy", "double_precision"]

ALGORITHMS = {"sac": SAC, "td3": TD3, "ppo": PPO}
META_FILE = "policy.json"


def _to_double(module, inputs):
    return tuple(x.double() for x in inputs)


def double_precision(policy):
    """A float64 copy of an SB3 policy, in evaluation mode. SB3 casts observations to float32 before the
    features extractor; a hook on every extractor casts them back (exactly: they are float32 values)."""
    from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

    # rebuilt from its constructor and weights, as SB3's own BasePolicy.load does (a deepcopy fails right after
    # training: the policy then holds non-leaf tensors of its last action distribution)
    policy64 = type(policy)(**policy._get_constructor_parameters())
    policy64.load_state_dict(policy.state_dict())
    policy64 = policy64.double()
    for module in policy64.modules():
        if isinstance(module, BaseFeaturesExtractor):
            module.register_forward_pre_hook(_to_double)
    policy64.set_training_mode(False)
    return policy64


def _trained_layout(model, features: bool) -> ObsLayout | None:
    """The observation layout whose size matches the model's input (less the 6 error features), if any."""
    space = getattr(model, "observation_space", None)
    if space is None or space.shape is None or len(space.shape) != 1:
        return None
    size = space.shape[0] - (6 if features else 0)
    return next((layout for layout in (ObsLayout(False), ObsLayout(True)) if layout.size == size), None)


def _describe(layout: ObsLayout) -> str:
    return (f"observations of shape ({layout.size},) with fields {layout.fields} "
            f"(encoder_only={layout.encoder_only})")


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

    batched = True          # predict takes (N, obs) batches; the residual controller keeps per-row state
    # A network this small runs fastest on one thread: torch's thread pool otherwise competes with numba's for
    # the cores (measured: 0.2 ms against 7-20 ms a batch of 30 on 2 busy cores).
    inference_threads = 1

    def __init__(self, model, obs_rms: tuple[np.ndarray, np.ndarray] | None = None, clip_obs: float = 10.0,
                 epsilon: float = 1e-8, residual: tuple[str, float] | None = None, design=None,
                 features: bool = False):
        self.model = model
        self.features = features
        self.layout = getattr(getattr(design, "unwrapped", design), "obs_layout", None)
        if features and self.layout is None:
            raise ValueError("error features need the env's observation layout (design=env)")
        self.expected_layout = _trained_layout(model, features)
        if self.layout is not None and self.expected_layout is not None and self.layout != self.expected_layout:
            raise ValueError(f"this agent was trained on {_describe(self.expected_layout)}, but the env gives "
                             f"{_describe(self.layout)}: make the env with "
                             f"encoder_only={self.expected_layout.encoder_only}")
        self.obs_rms = obs_rms
        self.clip_obs = clip_obs
        self.epsilon = epsilon
        self.residual = residual
        self.controller = None
        if residual is not None:
            if design is None:
                raise ValueError("a residual agent needs the env's design data (design=env)")
            self.controller = make_controller(residual[0], getattr(design, "unwrapped", design))

    def _network(self):
        """The SB3 policy network in float64 (built once): each row's action then does not depend on the batch
        it is computed in (float32 matrix products round differently for different batch sizes), so a batched
        evaluation equals the per-episode one; the actions differ from float32 inference by about 1e-7."""
        if getattr(self, "_policy64", None) is None:
            self._policy64 = double_precision(self.model.policy)
        return self._policy64

    def _act(self, x: np.ndarray, deterministic: bool) -> np.ndarray:
        """The network's action(s) for network input(s) x, as SB3's ``predict`` gives them (clipped to the action
        space, or unscaled for squashed policies), computed on ``inference_threads`` torch threads."""
        import torch as th

        net = self._network()
        threads = th.get_num_threads()
        th.set_num_threads(self.inference_threads)
        try:
            with th.no_grad():
                a = net._predict(th.as_tensor(np.atleast_2d(x)), deterministic=deterministic).numpy()
        finally:
            th.set_num_threads(threads)
        a = net.unscale_action(a) if net.squash_output else np.clip(a, net.action_space.low, net.action_space.high)
        return a[0] if np.ndim(x) == 1 else a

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
        expected = self.expected_layout
        if expected is not None and (obs.ndim not in (1, 2) or obs.shape[-1] != expected.size):
            raise ValueError(f"observation must have shape ({expected.size},) or (N, {expected.size}): this agent "
                             f"was trained on {_describe(expected)}; got shape {obs.shape}")
        if expected is not None:
            require_finite(expected.unpack(obs))
        elif not np.all(np.isfinite(obs)):
            raise ValueError(f"observation must be finite; got NaN or inf in {obs.tolist()}")
        x = error_features(obs, self.layout) if self.features else obs
        action = self._act(self.normalize(x), deterministic)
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
                "features": self.features, "clip_obs": self.clip_obs, "epsilon": self.epsilon,
                "normalized_obs": self.obs_rms is not None, **(extra or {})}
        if self.obs_rms is not None:
            np.savez(folder / "obs_rms.npz", mean=self.obs_rms[0], var=self.obs_rms[1])
        (folder / META_FILE).write_text(json.dumps(meta, indent=1))

    @classmethod
    def load(cls, folder: str | Path, design=None) -> "AgentPolicy":
        folder = Path(folder)
        meta = json.loads((folder / META_FILE).read_text())
        model = ALGORITHMS[meta["algo"]].load(folder / "model.zip", device="cpu")
        obs_rms = None
        if meta.get("normalized_obs") and not (folder / "obs_rms.npz").exists():   # never act unnormalised
            raise FileNotFoundError(f"{folder / 'obs_rms.npz'} is missing: the agent was trained on normalised "
                                    f"observations ({folder / META_FILE} says normalized_obs: true)")
        if (folder / "obs_rms.npz").exists():
            with np.load(folder / "obs_rms.npz") as z:
                obs_rms = (z["mean"], z["var"])
        residual = tuple(meta["residual"]) if meta["residual"] else None
        policy = cls(model, obs_rms, meta["clip_obs"], meta["epsilon"], residual, design,
                     meta.get("features", False))
        policy.meta = meta
        return policy

"""A trained agent as a self-contained policy: observation normalisation and the residual controller inside.

``AgentPolicy.predict`` has SB3's signature and handles single and batched observations, so the evaluation and
``uwmanip compare`` treat an agent exactly like a controller.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np

from agents.action_filter import LowPass
from agents.frame_stack import FrameStack, check_frames
from agents.actor import ACTOR_FILE, MLPActor, file_sha256
from agents.features import FeatureMap
from agents.residual import combine, make_controller
from baselines.controller import require_finite
from uwmanip_gym import ObsLayout

__all__ = ["ALGORITHMS", "ActorModel", "AgentPolicy", "InferenceModel", "algorithm", "double_precision"]

ALGORITHMS = ("ppo", "sac", "td3")
META_FILE = "policy.json"


def algorithm(name: str):
    """The SB3 algorithm class of ``name`` (one of ALGORITHMS); imports SB3 (and torch) on first use."""
    from stable_baselines3 import PPO, SAC, TD3

    classes = {"ppo": PPO, "sac": SAC, "td3": TD3}
    if name not in classes:
        raise ValueError(f"algo must be one of {list(ALGORITHMS)}, got {name!r}")
    return classes[name]


def _to_double(module, inputs):
    return tuple(x.double() for x in inputs)


def double_precision(policy):
    """A float64 copy of an SB3 policy, in evaluation mode. SB3 casts observations to float32 before the
    features extractor; a hook on every extractor casts them back (exactly: they are float32 values)."""
    from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

    # rebuilt from its constructor and weights, as SB3's own BasePolicy.load does (a deepcopy fails right after
    # training: the policy then holds non-leaf tensors of its last action distribution)
    import torch as th

    with th.random.fork_rng(devices=[]):          # the constructor draws initial weights: leave the user's
        policy64 = type(policy)(**policy._get_constructor_parameters())   # torch generator where it was
    policy64.load_state_dict(policy.state_dict())
    policy64 = policy64.double()
    for module in policy64.modules():
        if isinstance(module, BaseFeaturesExtractor):
            module.register_forward_pre_hook(_to_double)
    policy64.set_training_mode(False)
    return policy64


class _NoOptimizer:
    """Stands in for the optimiser an SB3 policy builds: an inference-only policy is never trained (and building
    torch's Adam imports torch._dynamo, about a second per process)."""

    def __init__(self, params, **kwargs):
        self.param_groups: list = []

    def state_dict(self) -> dict:
        return {}

    def load_state_dict(self, state) -> None:
        pass

    def zero_grad(self, set_to_none: bool = True) -> None:
        pass

    def step(self, closure=None):
        raise RuntimeError("this policy was loaded for inference only (AgentPolicy.load(..., trainable=True) "
                           "loads the whole SB3 model)")


class _ModelFile:
    """A model loaded from a model.zip for acting; ``save`` copies that file (nothing is retrained)."""

    batched = True
    path: Path

    def save(self, path: str | Path, exclude=None) -> None:
        import shutil

        shutil.copyfile(self.path, path)


class InferenceModel(_ModelFile):
    """An SB3 ``model.zip`` loaded for acting: the policy network with its weights, the spaces, and ``save``
    (a copy of the file it came from); no optimiser, replay buffer or environment.

    Attributes:
        policy: the SB3 policy (weights loaded, evaluation mode).
        observation_space, action_space: the model's spaces.
        path: the model file.
    """

    def __init__(self, path: str | Path):
        import inspect

        from stable_baselines3.common.save_util import load_from_zip_file

        self.path = Path(path)
        data, params, _ = load_from_zip_file(self.path, device="cpu")
        if data is None or "policy" not in (params or {}):
            raise ValueError(f"{self.path} is not an SB3 model (no data or policy weights)")
        cls = data["policy_class"]
        kwargs = dict(data.get("policy_kwargs") or {})
        if "use_sde" in data and "use_sde" not in kwargs and "use_sde" in inspect.signature(cls).parameters:
            kwargs["use_sde"] = data["use_sde"]                   # what on-policy algorithms add themselves
        kwargs["optimizer_class"] = _NoOptimizer
        kwargs.pop("optimizer_kwargs", None)
        self.observation_space, self.action_space = data["observation_space"], data["action_space"]
        self.policy = cls(self.observation_space, self.action_space, lambda _: 0.0, **kwargs)
        self.policy.load_state_dict(params["policy"])
        self.policy.set_training_mode(False)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = False):
        return self.policy.predict(observation, state, episode_start, deterministic)


class ActorModel(_ModelFile):
    """An agent's ``model.zip`` for acting without torch: the network's weights from the ``actor.npz`` next to
    it (agents/actor.py), its spaces, and ``save`` (a copy of the model file). ``policy`` (the SB3 network, for
    stochastic actions or inspection) loads the model file through torch when first asked for.

    Attributes:
        actor: the :class:`agents.actor.MLPActor`.
        observation_space, action_space: the model's spaces (Boxes).
        path: the model file.
    """

    def __init__(self, path: str | Path, actor: MLPActor):
        from gymnasium import spaces

        self.path = Path(path)
        self.actor = actor
        self.observation_space = spaces.Box(actor.obs_low, actor.obs_high, dtype=np.float32)
        self.action_space = spaces.Box(actor.action_low, actor.action_high, dtype=np.float32)
        self._inference: InferenceModel | None = None

    @property
    def policy(self):
        if self._inference is None:
            import torch as th

            with th.random.fork_rng(devices=[]):      # building the network draws initial weights: leave the
                self._inference = InferenceModel(self.path)   # user's torch generator where it was
        return self._inference.policy

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = False):
        """SB3's ``predict`` on network inputs (the deterministic action from the arrays, in float64 then
        float32; a stochastic one through torch)."""
        if not deterministic:
            return self.policy.predict(observation, state, episode_start, deterministic)
        return self.actor(observation).astype(np.float32), state



def _actor_next_to(model_file: Path) -> MLPActor | None:
    """The actor.npz beside model_file if it was taken from that very file, else None (a stale or unreadable
    one warns: the network is then loaded through torch)."""
    import warnings

    path = model_file.parent / ACTOR_FILE
    if not path.is_file():
        return None
    try:
        actor = MLPActor.load(path)
    except ValueError as err:
        warnings.warn(f"{err}; loading the network through torch instead", RuntimeWarning, stacklevel=3)
        return None
    if actor.source_sha256 != file_sha256(model_file):
        warnings.warn(f"{path} was not taken from {model_file} (the model file changed); loading the network "
                      f"through torch instead (AgentPolicy.save writes a fresh actor.npz)", RuntimeWarning,
                      stacklevel=3)
        return None
    return actor


def _trained_layout(model, features: FeatureMap | None, filtered: bool = False, frames: int = 1,
                    observed: int = 0) -> ObsLayout | None:
    """The observation layout whose size matches the model's input (one of its ``frames`` stacked inputs, less
    what the feature map and the low-pass action add), if any."""
    space = getattr(model, "observation_space", None)
    if space is None or space.shape is None or len(space.shape) != 1 or space.shape[0] % frames:
        return None
    size = space.shape[0] // frames - (features.extra() if features is not None else 0) - (3 if filtered else 0) \
        - observed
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
        features: the :class:`agents.features.FeatureMap` the agent sees (True: the error features), or
            None/False for the raw observation.
        action_filter: the low-pass action's alpha (agents/action_filter.py; its state is kept per row), or None.
        frame_stack: the network sees its last this many inputs side by side (agents/frame_stack.py; per row).
        observer: {alpha, scale} of the disturbance observer's estimate after the features
            (agents/observer_input.py; its state is kept per row), or None.

    The deterministic action comes from the network's weights as arrays (:class:`agents.actor.MLPActor`: no
    torch, each row's action independent of its batch) whenever the network is a plain MLP; other networks, and
    stochastic actions, go through torch in float64.
    """

    batched = True          # predict takes (N, obs) batches; the residual controller keeps per-row state
    # A network this small runs fastest on one thread: torch's thread pool otherwise competes with numba's for
    # the cores (measured: 0.2 ms against 7-20 ms a batch of 30 on 2 busy cores).
    inference_threads = 1

    def __init__(self, model, obs_rms: tuple[np.ndarray, np.ndarray] | None = None, clip_obs: float = 10.0,
                 epsilon: float = 1e-8, residual: tuple[str, float] | None = None, design=None,
                 features: FeatureMap | bool | None = False, action_filter: float | None = None,
                 frame_stack: int = 1, observer: dict | None = None):
        self.model = model
        if isinstance(model, ActorModel):
            self.actor: MLPActor | None = model.actor
        else:
            self.actor = MLPActor.from_sb3(model.policy) if hasattr(model, "policy") else None
        if action_filter is not None and residual is not None:
            raise ValueError("the low-pass action filters a plain agent's action, not a residual agent's")
        self.low_pass = LowPass(action_filter) if action_filter is not None else None
        self.frames = FrameStack(frame_stack) if check_frames(frame_stack) > 1 else None
        if observer is not None and residual is not None:
            raise ValueError("the observer input needs the executed action, which a residual agent does not choose "
                             "alone")
        self.features = FeatureMap.from_json(features) if not isinstance(features, FeatureMap) else features
        self.layout = getattr(getattr(design, "unwrapped", design), "obs_layout", None)
        if self.features is not None and self.layout is None:
            raise ValueError("the agent's features need the env's observation layout (design=env)")
        self.observer = None
        if observer is not None:
            from agents.observer_input import ObserverInput

            if self.layout is None:
                raise ValueError("the observer input needs the env's design data (design=env)")
            self.observer = ObserverInput(getattr(design, "unwrapped", design), **observer)
        self.expected_layout = _trained_layout(model, self.features, self.low_pass is not None, frame_stack,
                                               3 if self.observer is not None else 0)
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
        """The SB3 policy network in float64 (built once), for the networks the arrays cannot reproduce and for
        stochastic actions; the actions differ from float32 inference by about 1e-7."""
        if getattr(self, "_policy64", None) is None:
            self._policy64 = double_precision(self.model.policy)
        return self._policy64

    def _act(self, x: np.ndarray, deterministic: bool) -> np.ndarray:
        """The network's action(s) for network input(s) x, as SB3's ``predict`` gives them (clipped to the action
        space, or unscaled for squashed policies): from the arrays when deterministic, else computed on
        ``inference_threads`` torch threads."""
        if deterministic and self.actor is not None:
            return self.actor(x)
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

    def _stacked(self, x: np.ndarray, episode_start) -> np.ndarray:
        """The network's input: x, or with ``frame_stack`` the last inputs of each row side by side."""
        if self.frames is None:
            return x
        stacked = self.frames.push(np.asarray(x, dtype=np.float32), episode_start)
        return stacked[0] if np.ndim(x) == 1 else stacked

    def reset(self) -> None:
        if self.controller is not None:
            self.controller.reset()
        if self.low_pass is not None:
            self.low_pass.reset()
        if self.frames is not None:
            self.frames.reset()
        if self.observer is not None:
            self.observer.reset()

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
        x = self.features(obs, self.layout) if self.features is not None else obs
        if self.observer is not None:               # the training wrapper's order: features, then the estimate
            d = self.observer.observe(obs, episode_start).astype(np.float32)
            x = np.concatenate([np.atleast_2d(x), d], axis=-1)
            x = x[0] if obs.ndim == 1 else x
        if self.low_pass is not None:
            rows = np.atleast_2d(x)
            previous = self.low_pass.start(rows.shape[0], episode_start)
            u = self._act(self._stacked(self.normalize(np.concatenate([rows, previous.astype(np.float32)], axis=-1)),
                                        episode_start), deterministic)
            action = self.low_pass.apply(u)
            action = action[0] if np.ndim(x) == 1 else action
        else:
            action = self._act(self._stacked(self.normalize(x), episode_start), deterministic)
        if self.controller is not None:
            a_ctrl, _ = self.controller.predict(obs, episode_start=episode_start)
            action = combine(a_ctrl, action, self.residual[1])
        action = np.asarray(action, dtype=np.float32)
        if self.observer is not None:
            self.observer.applied(action)
        return action, state

    # ---- persistence ------------------------------------------------------------------------------------------
    def save(self, folder: str | Path, algo: str, extra: dict[str, Any] | None = None) -> None:
        """Write model.zip, the normalisation statistics and policy.json into folder."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        self.model.save(folder / "model.zip", exclude=["replay_buffer", "rollout_buffer"])
        if self.actor is not None:                    # the arrays of the file just written, for torch-free acting
            dataclasses.replace(self.actor, source_sha256=file_sha256(folder / "model.zip")).save(folder / ACTOR_FILE)
        meta = {"algo": algo, "residual": list(self.residual) if self.residual else None,
                "features": self.features.to_json() if self.features is not None else False,
                "clip_obs": self.clip_obs, "epsilon": self.epsilon,
                "action_filter": self.low_pass.alpha if self.low_pass is not None else None,
                "frame_stack": self.frames.k if self.frames is not None else 1,
                "observer": {"alpha": self.observer.alpha, "scale": self.observer.scale}
                if self.observer is not None else None,
                "normalized_obs": self.obs_rms is not None, **(extra or {})}
        if self.obs_rms is not None:
            np.savez(folder / "obs_rms.npz", mean=self.obs_rms[0], var=self.obs_rms[1])
        (folder / META_FILE).write_text(json.dumps(meta, indent=1))

    @classmethod
    def load(cls, folder: str | Path, design=None, trainable: bool = False) -> "AgentPolicy":
        """The agent in ``folder``; its ``model`` is the whole SB3 algorithm with ``trainable=True``, else an
        :class:`ActorModel` (the network's arrays from actor.npz: no torch) or, for a folder without a current
        actor.npz, an :class:`InferenceModel` (the policy network alone, which is all acting needs)."""
        folder = Path(folder)
        meta = json.loads((folder / META_FILE).read_text())
        if trainable:
            model = algorithm(meta["algo"]).load(folder / "model.zip", device="cpu")
        else:
            actor = _actor_next_to(folder / "model.zip")
            model = ActorModel(folder / "model.zip", actor) if actor is not None \
                else InferenceModel(folder / "model.zip")
        obs_rms = None
        if meta.get("normalized_obs") and not (folder / "obs_rms.npz").exists():   # never act unnormalised
            raise FileNotFoundError(f"{folder / 'obs_rms.npz'} is missing: the agent was trained on normalised "
                                    f"observations ({folder / META_FILE} says normalized_obs: true)")
        if (folder / "obs_rms.npz").exists():
            with np.load(folder / "obs_rms.npz") as z:
                obs_rms = (z["mean"], z["var"])
        residual = tuple(meta["residual"]) if meta["residual"] else None
        policy = cls(model, obs_rms, meta["clip_obs"], meta["epsilon"], residual, design,
                     meta.get("features", False), meta.get("action_filter"), meta.get("frame_stack", 1),
                     meta.get("observer"))
        policy.meta = meta
        return policy

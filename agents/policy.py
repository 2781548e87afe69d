"""A trained agent as a self-contained policy: observation normalisation and the residual controller inside.

``AgentPolicy.predict`` has SB3's signature and handles single and batched observations, so the evaluation and
``uwmanip compare`` treat an agent exactly like a controller.
"""

from __future__ import annotations

import dataclasses
import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from agents.action_filter import LowPass
from agents.frame_stack import FrameStack, check_frames
from agents.actor import ACTOR_FILE, MLPActor, file_sha256
from agents.features import FeatureMap, check_positive
from agents.residual import combine, make_controller
from baselines import CONTROLLERS
from baselines.controller import require_finite
from uwmanip_gym import ObsLayout

__all__ = ["ALGORITHMS", "ActorModel", "AgentPolicy", "InferenceModel", "algorithm", "double_precision",
           "read_meta"]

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

    The network is rebuilt from the file's JSON record and its weights (agents/model_file.py): none of the
    pickles SB3 puts in a model.zip is read.

    Attributes:
        policy: the SB3 policy (weights loaded, evaluation mode).
        observation_space, action_space: the model's spaces.
        path: the model file.
    """

    def __init__(self, path: str | Path, algo: str | None = None):
        from agents.model_file import load_policy

        self.path = Path(path)
        self.policy, self.observation_space, self.action_space = load_policy(self.path, algo,
                                                                             optimizer_class=_NoOptimizer)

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

    def __init__(self, path: str | Path, actor: MLPActor, algo: str | None = None):
        from gymnasium import spaces

        self.path = Path(path)
        self.actor = actor
        self.algo = algo
        self.observation_space = spaces.Box(actor.obs_low, actor.obs_high, dtype=np.float32)
        self.action_space = spaces.Box(actor.action_low, actor.action_high, dtype=np.float32)
        self._inference: InferenceModel | None = None

    @property
    def policy(self):
        if self._inference is None:
            import torch as th

            with th.random.fork_rng(devices=[]):      # building the network draws initial weights: leave the
                self._inference = InferenceModel(self.path, self.algo)   # user's torch generator where it was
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


def _input_size(model) -> int | None:
    """The size of the network's (flat) input: the actor's, or the model's observation space's."""
    actor = getattr(model, "actor", None)
    if isinstance(actor, MLPActor):
        return actor.obs_size
    space = getattr(model, "observation_space", None)
    if space is None or space.shape is None:
        return None
    if len(space.shape) != 1:
        raise ValueError(f"the agent's network takes inputs of shape {space.shape}; uwmanip's agents take flat "
                         "vectors")
    return int(space.shape[0])


def _check_residual(residual: Any) -> tuple[str, float] | None:
    """(controller name, scale) of a residual agent, checked; None for a plain agent."""
    if residual is None:
        return None
    if isinstance(residual, (str, bytes)) or not isinstance(residual, (list, tuple)) or len(residual) != 2:
        raise ValueError(f"residual must be null or [controller name, scale], got {residual!r}")
    name, scale = residual
    if not isinstance(name, str) or name not in CONTROLLERS:
        raise ValueError(f"residual controller must be one of {list(CONTROLLERS)}, got {name!r}")
    return name, check_positive("residual scale", scale)


def _check_observer(observer: Any) -> dict | None:
    """The observer input's {alpha, scale} (their values are checked by ObserverInput), or None."""
    if observer is None:
        return None
    if not isinstance(observer, dict) or not set(observer) <= {"alpha", "scale"}:
        raise ValueError(f"observer must be null or {{alpha, scale}}, got {observer!r}")
    return dict(observer)


def _check_obs_rms(obs_rms: Any) -> tuple[np.ndarray, np.ndarray] | None:
    """VecNormalize's (mean, var): 1-D float arrays of one shape, finite, var >= 0 (a negative variance would
    turn every normalised input into NaN)."""
    if obs_rms is None:
        return None
    if not isinstance(obs_rms, (tuple, list)) or len(obs_rms) != 2:
        raise ValueError("obs_rms must be (mean, var)")
    mean, var = (np.asarray(a) for a in obs_rms)
    for name, a in (("mean", mean), ("var", var)):
        if a.ndim != 1 or not np.issubdtype(a.dtype, np.floating) or not np.all(np.isfinite(a)):
            raise ValueError(f"the observation statistics' {name} must be a 1-D array of finite floats, got "
                             f"{a.dtype} of shape {a.shape}")
    if mean.shape != var.shape:
        raise ValueError(f"the observation statistics' mean {mean.shape} and var {var.shape} differ in shape")
    if np.any(var < 0):
        raise ValueError("the observation statistics' var must be >= 0 (a variance)")
    return mean, var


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
                 frame_stack: int = 1, observer: dict | None = None, trained_layout: ObsLayout | None = None):
        self.model = model
        if isinstance(model, ActorModel):
            self.actor: MLPActor | None = model.actor
        else:
            self.actor = MLPActor.from_sb3(model.policy) if hasattr(model, "policy") else None
        residual = _check_residual(residual)
        if action_filter is not None and residual is not None:
            raise ValueError("the low-pass action filters a plain agent's action, not a residual agent's")
        self.low_pass = LowPass(action_filter) if action_filter is not None else None
        self.frames = FrameStack(frame_stack) if check_frames(frame_stack) > 1 else None
        observer = _check_observer(observer)
        if observer is not None and residual is not None:
            raise ValueError("the observer input needs the executed action, which a residual agent does not choose "
                             "alone")
        self.features = FeatureMap.from_json(features) if not isinstance(features, FeatureMap) else features
        self.layout = getattr(getattr(design, "unwrapped", design), "obs_layout", None)
        if self.features is not None and self.layout is None:
            raise ValueError("the agent's features need the env's observation layout (design=env)")
        if observer is not None and self.layout is None:
            raise ValueError("the observer input needs the env's design data (design=env)")
        # the layout the network was trained on: the one its policy.json records (load), else the design's;
        # checked against the network's input size, never guessed from it
        self.expected_layout = trained_layout if trained_layout is not None else self.layout
        obs_rms = _check_obs_rms(obs_rms)
        self._check_inputs(_input_size(model), frame_stack, observer is not None, obs_rms)
        if self.layout is not None and self.layout != self.expected_layout:
            raise ValueError(f"this agent was trained on {_describe(self.expected_layout)}, but the env gives "
                             f"{_describe(self.layout)}: make the env with "
                             f"encoder_only={self.expected_layout.encoder_only}")
        self.observer = None
        if observer is not None:
            from agents.observer_input import ObserverInput

            self.observer = ObserverInput(getattr(design, "unwrapped", design), **observer)
        self.obs_rms = obs_rms
        self.clip_obs = check_positive("clip_obs", clip_obs)
        self.epsilon = check_positive("epsilon", epsilon)
        self.residual = residual
        self.controller = None
        if residual is not None:
            if design is None:
                raise ValueError("a residual agent needs the env's design data (design=env)")
            self.controller = make_controller(residual[0], getattr(design, "unwrapped", design))

    def _check_inputs(self, size: int | None, frames: int, observed: bool, obs_rms) -> None:
        """The network's input size against what the agent's settings make of the trained layout (and the
        normalisation statistics against one input): a network of another agent is refused here, not misread."""
        if size is None:
            return
        layout = self.expected_layout
        parts = []
        if layout is not None:
            parts.append((layout.size, f"{_describe(layout)}"))
            if self.features is not None:
                parts.append((self.features.extra(), f"{self.features.kind} features"))
            if observed:
                from agents.observer_input import OBSERVER_EXTRA

                parts.append((OBSERVER_EXTRA, "the observer's estimate"))
            if self.low_pass is not None:
                parts.append((3, "the previous low-pass action"))
            per_frame = sum(n for n, _ in parts)
            if per_frame * frames != size:
                breakdown = " + ".join(f"{n} ({what})" for n, what in parts) + (f", times {frames} stacked frames"
                                                                                 if frames > 1 else "")
                raise ValueError(f"the agent's network takes inputs of size {size}, but its settings give "
                                 f"{per_frame * frames}: {breakdown}; the network is not this agent's (a model.zip "
                                 "copied from another agent's folder?): restore the folder's own model.zip and "
                                 "actor.npz, or save the agent again")
        else:
            per_frame = size // frames if size % frames == 0 else None
        if obs_rms is not None:
            n = np.shape(obs_rms[0])
            if per_frame is None or n != (per_frame,):
                raise ValueError(f"the observation statistics (obs_rms) are of shape {n}, but the network's input "
                                 f"is {f'({per_frame},)' if per_frame else size}"
                                 f"{f' per frame ({frames} frames)' if frames > 1 else ''}: they are another "
                                 "agent's")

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
        if self.expected_layout is not None:          # what load checks the network and the env against
            meta["encoder_only"] = self.expected_layout.encoder_only
        train_freq = getattr(self.model, "train_freq", None)
        if hasattr(train_freq, "frequency"):          # off-policy: model.zip holds it only as a pickle
            meta["train_freq"] = [int(train_freq.frequency), str(train_freq.unit.value)]
        if self.obs_rms is not None:
            np.savez(folder / "obs_rms.npz", mean=self.obs_rms[0], var=self.obs_rms[1])
        (folder / META_FILE).write_text(json.dumps(meta, indent=1))

    @classmethod
    def load(cls, folder: str | Path, design=None, trainable: bool = False) -> "AgentPolicy":
        """The agent in ``folder``; its ``model`` is an :class:`ActorModel` (the network's arrays from actor.npz:
        no torch) or, for a folder without a current actor.npz, an :class:`InferenceModel` (the policy network
        alone, which is all acting needs), or with ``trainable=True`` the whole SB3 algorithm.

        Nothing is unpickled: actor.npz and obs_rms.npz are read with ``allow_pickle=False``, policy.json as
        JSON, and model.zip (when needed) through agents/model_file.py, which rebuilds the network from the
        file's JSON record and its weights and never runs the pickles SB3 stores there. Every field is checked
        here, so that a broken file fails now with a message naming it, not at the first action.

        Raises:
            FileNotFoundError: policy.json, model.zip or (for an agent trained on normalised observations)
                obs_rms.npz is missing.
            ValueError: a file is unreadable or a field wrong (the message names the file), or the agent does not
                fit ``design``.
        """
        folder = Path(folder)
        meta = read_meta(folder)
        model_file = folder / "model.zip"
        if not model_file.is_file():
            raise FileNotFoundError(f"{model_file} is missing: {folder} is not a complete agent folder")
        if trainable:
            from agents.model_file import load_algorithm

            model = load_algorithm(model_file, meta["algo"], meta.get("train_freq"))
        else:
            actor = _actor_next_to(model_file)
            model = ActorModel(model_file, actor, meta["algo"]) if actor is not None \
                else InferenceModel(model_file, meta["algo"])
        obs_rms = _read_obs_rms(folder, meta)
        try:
            policy = cls(model, obs_rms, meta["clip_obs"], meta["epsilon"], meta["residual"], design,
                         meta["features"], meta["action_filter"], meta["frame_stack"], meta["observer"],
                         trained_layout=ObsLayout(meta["encoder_only"]))
        except ValueError as err:
            raise ValueError(f"{folder}: {err}") from None
        policy.meta = meta
        return policy


# ---- policy.json and obs_rms.npz ---------------------------------------------------------------------------------
_REQUIRED = ("algo", "residual", "clip_obs", "epsilon")


def read_meta(folder: str | Path) -> dict[str, Any]:
    """An agent folder's policy.json, every field the agent acts on checked (and the optional ones defaulted as
    for the agents saved before they existed); ValueError naming the file and the field otherwise."""
    path = Path(folder) / META_FILE
    if not path.is_file():
        raise FileNotFoundError(f"{path} is missing: {Path(folder)} is not an agent folder (AgentPolicy.save "
                                "writes policy.json, model.zip and actor.npz)")
    try:
        meta = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError, RecursionError) as err:
        raise ValueError(f"{path} is not readable JSON ({err})") from None
    if not isinstance(meta, dict):
        raise ValueError(f"{path} must hold a JSON object, got {type(meta).__name__}")
    missing = [k for k in _REQUIRED if k not in meta]
    if missing:
        raise ValueError(f"{path} lacks {missing}: an agent's policy.json has {list(_REQUIRED)} (AgentPolicy.save "
                         "writes them)")
    try:
        return {**meta, **_checked_fields(meta)}
    except (TypeError, ValueError) as err:
        raise ValueError(f"{path}: {err}; fix the field or save the agent again (AgentPolicy.save)") from None


def _checked_fields(meta: dict[str, Any]) -> dict[str, Any]:
    from agents.action_filter import check_alpha

    if meta["algo"] not in ALGORITHMS:
        raise ValueError(f"algo must be one of {list(ALGORITHMS)}, got {meta['algo']!r}")
    features = meta.get("features", False)
    FeatureMap.from_json(features)
    action_filter = meta.get("action_filter")
    normalized = meta.get("normalized_obs", False)
    if not isinstance(normalized, bool):
        raise ValueError(f"normalized_obs must be true or false, got {normalized!r}")
    env_kwargs = meta.get("env_kwargs") if isinstance(meta.get("env_kwargs"), dict) else {}
    # agents saved before policy.json recorded the layout were trained on the env_kwargs an export records,
    # else on the env's default (every shipped agent: encoder_only=False)
    encoder_only = meta.get("encoder_only", env_kwargs.get("encoder_only", False))
    if not isinstance(encoder_only, bool):
        raise ValueError(f"encoder_only must be true or false, got {encoder_only!r}")
    train_freq = meta.get("train_freq")
    if train_freq is not None and not (isinstance(train_freq, list) and len(train_freq) == 2
                                       and isinstance(train_freq[0], int) and not isinstance(train_freq[0], bool)
                                       and train_freq[0] >= 1 and train_freq[1] in ("step", "episode")):
        raise ValueError(f"train_freq must be [n >= 1, \"step\" or \"episode\"], got {train_freq!r}")
    return {"residual": _check_residual(meta["residual"]), "features": features,
            "clip_obs": check_positive("clip_obs", meta["clip_obs"]),
            "epsilon": check_positive("epsilon", meta["epsilon"]),
            "action_filter": check_alpha(action_filter) if action_filter is not None else None,
            "frame_stack": check_frames(meta.get("frame_stack", 1)), "observer": _check_observer(meta.get("observer")),
            "normalized_obs": normalized, "encoder_only": encoder_only}


def _read_obs_rms(folder: Path, meta: dict[str, Any]) -> tuple[np.ndarray, np.ndarray] | None:
    """obs_rms.npz's (mean, var), read without pickles and checked, or None for an agent without statistics."""
    path = folder / "obs_rms.npz"
    if meta["normalized_obs"] and not path.exists():                      # never act unnormalised
        raise FileNotFoundError(f"{path} is missing: the agent was trained on normalised observations "
                                f"({folder / META_FILE} says normalized_obs: true)")
    if not path.exists():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            rms = (z["mean"], z["var"])
    except (OSError, EOFError, KeyError, ValueError, zipfile.BadZipFile) as err:
        raise ValueError(f"{path} is not a readable statistics file with arrays mean and var ({err})") from None
    try:
        return _check_obs_rms(rms)
    except ValueError as err:
        raise ValueError(f"{path}: {err}") from None

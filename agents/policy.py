"""A trained agent as a self-contained policy: its network and its input pipeline (agents/stage.py: features,
observer, low-pass action, normalisation, frame stack, residual controller), the same stages it trained with.

``AgentPolicy.predict`` has SB3's signature and handles single and batched observations, so the evaluation and
``uwmanip compare`` treat an agent exactly like a controller. ``policy.json`` stores the stages under
``pipeline`` (agents/pipeline.py); folders of the format before it still load, to the same stages.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np

from agents import pipeline as stages
from agents.actor import ACTOR_FILE, MLPActor, double_precision, file_sha256
from agents.features import FeatureMap
from agents.model_file import ALGORITHMS, algorithm
from agents.stage import Pipeline, Stage
from uwmanip_gym import ObsLayout
from uwmanip_gym.policy import episode_starts, require_finite

__all__ = ["ALGORITHMS", "ActorModel", "AgentPolicy", "InferenceModel", "algorithm", "double_precision",
           "read_meta", "upgrade_meta"]

META_FILE = "policy.json"

_UNSET: Any = object()      # design= not given (its deprecated alias of env=)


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


def _describe(layout: ObsLayout) -> str:
    return (f"observations of shape ({layout.size},) with fields {layout.fields} "
            f"(encoder_only={layout.encoder_only})")


class AgentPolicy:
    """An SB3 model plus what it needs to act on raw observations: the agent's input pipeline (agents/stage.py,
    agents/pipeline.py), the same list of stages it was trained with.

    Args:
        model: the trained SB3 algorithm (or an :class:`ActorModel` / :class:`InferenceModel`).
        pipeline: the stages (a :class:`agents.stage.Pipeline` or a list of stages), in the order the observation
            passes them; or, for the agents of the format before the pipeline, the keyword arguments below.
        env: the env (or ``env.unwrapped``) the agent acts in, whose design data (nominal model, observation
            layout, torque limits, dt) the stages use.
        trained_layout: the observation layout the network was trained on (what policy.json records; default
            the env's).
        obs_rms, clip_obs, epsilon: VecNormalize's (mean, var), clipping and epsilon (a normalisation stage).
        residual: (controller name, scale) for a residual agent, or None.
        features: the :class:`agents.features.FeatureMap` the agent sees (True: the error features), or
            None/False for the raw observation.
        action_filter: the low-pass action's alpha (agents/action_filter.py), or None.
        frame_stack: the network sees its last this many inputs side by side (agents/frame_stack.py).
        observer: {alpha, scale} of the disturbance observer's estimate after the features
            (agents/observer_input.py), or None.
        design: the deprecated name of ``env`` (a DeprecationWarning; kept for one release).

    The deterministic action comes from the network's weights as arrays (:class:`agents.actor.MLPActor`: no
    torch, each row's action independent of its batch) whenever the network is a plain MLP; other networks, and
    stochastic actions, go through torch in float64.
    """

    batched = True          # predict takes (N, obs) batches; the stages keep their state per row
    # A network this small runs fastest on one thread: torch's thread pool otherwise competes with numba's for
    # the cores (measured: 0.2 ms against 7-20 ms a batch of 30 on 2 busy cores).
    inference_threads = 1

    def __init__(self, model, obs_rms: tuple[np.ndarray, np.ndarray] | None = None, clip_obs: float = 10.0,
                 epsilon: float = 1e-8, residual: tuple[str, float] | None = None, env=None,
                 features: FeatureMap | bool | None = False, action_filter: float | None = None,
                 frame_stack: int = 1, observer: dict | None = None, trained_layout: ObsLayout | None = None,
                 *, pipeline: Pipeline | list[Stage] | None = None, design: Any = _UNSET):
        env = _env_argument(env, design)
        self.model = model
        if isinstance(model, ActorModel):
            self.actor: MLPActor | None = model.actor
        else:
            self.actor = MLPActor.from_sb3(model.policy) if hasattr(model, "policy") else None
        unwrapped = getattr(env, "unwrapped", env)
        if pipeline is None:
            pipeline = _legacy_pipeline(obs_rms, clip_obs, epsilon, residual, unwrapped, features, action_filter,
                                        frame_stack, observer)
        elif obs_rms is not None or residual is not None or features not in (False, None) or observer is not None \
                or action_filter is not None or frame_stack != 1 or clip_obs != 10.0 or epsilon != 1e-8:
            raise ValueError("give the agent's stages either as pipeline= or as the keyword arguments of the "
                             "format before it, not both")
        self.pipeline = pipeline if isinstance(pipeline, Pipeline) else Pipeline(pipeline)
        self.layout = getattr(unwrapped, "obs_layout", None)
        # the layout the network was trained on: the one its policy.json records (load), else the env's;
        # checked against the network's input size, never guessed from it
        self.expected_layout = trained_layout if trained_layout is not None else self.layout
        size = _input_size(model)
        self._check_size(size)
        if self.layout is not None and self.layout != self.expected_layout:
            raise ValueError(f"this agent was trained on {_describe(self.expected_layout)}, but the env gives "
                             f"{_describe(self.layout)}: make the env with "
                             f"encoder_only={self.expected_layout.encoder_only}")
        start = self.layout.size if self.layout is not None else \
            (self.pipeline.input_width(size) if size is not None else None)
        if start is None and size is not None:
            raise ValueError(f"the agent's network takes inputs of size {size}, which its stages "
                             f"{[s.key for s in self.pipeline]} cannot give")
        if start is not None:
            self.pipeline.bind(start)

    def _check_size(self, size: int | None) -> None:
        """The network's input size against what the stages give from the trained layout (a network of another
        agent is refused here, not misread)."""
        layout = self.expected_layout
        if size is None or layout is None:
            return
        width = self.pipeline.width(layout.size)
        if width != size:
            breakdown = f"{layout.size} ({_describe(layout)})" + "".join(s.describe() for s in self.pipeline)
            raise ValueError(f"the agent's network takes inputs of size {size}, but its settings give {width}: "
                             f"{breakdown}; the network is not this agent's (a model.zip copied from another "
                             "agent's folder?): restore the folder's own model.zip and actor.npz, or save the "
                             "agent again")

    # ---- the stages, by the names of the format before the pipeline -------------------------------------------
    def _stage(self, key: str):
        return self.pipeline.get(key)

    @property
    def features(self) -> FeatureMap | None:
        stage = self._stage("features")
        return stage.features if stage is not None else None

    @property
    def observer(self):
        return self._stage("observer")

    @property
    def low_pass(self):
        return self._stage("low_pass")

    @property
    def frames(self):
        return self._stage("frame_stack")

    @property
    def controller(self):
        stage = self._stage("residual")
        return stage.controller if stage is not None else None

    @property
    def residual(self) -> tuple[str, float] | None:
        stage = self._stage("residual")
        return (stage.name, stage.scale) if stage is not None else None

    @property
    def obs_rms(self) -> tuple[np.ndarray, np.ndarray] | None:
        stage = self._stage("normalize")
        return (stage.obs_rms.mean, stage.obs_rms.var) if stage is not None else None

    @property
    def clip_obs(self) -> float:
        stage = self._stage("normalize")
        return stage.clip_obs if stage is not None else 10.0

    @property
    def epsilon(self) -> float:
        stage = self._stage("normalize")
        return stage.epsilon if stage is not None else 1e-8

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        """The normalisation stage's map (the identity without one)."""
        stage = self._stage("normalize")
        return stage.normalize(obs) if stage is not None else obs

    # ---- acting -----------------------------------------------------------------------------------------------
    def _network(self):
        """The SB3 policy network in float64 (built once), for the networks the arrays cannot reproduce and for
        stochastic actions; the actions differ from float32 inference by about 1e-7."""
        if getattr(self, "_policy64", None) is None:
            self._policy64 = double_precision(self.model.policy)
        return self._policy64

    def _act(self, x: np.ndarray, deterministic: bool) -> np.ndarray:
        """The network's actions for network inputs x (n, size), as SB3's ``predict`` gives them (clipped to the
        action space, or unscaled for squashed policies): from the arrays when deterministic, else computed on
        ``inference_threads`` torch threads."""
        if deterministic and self.actor is not None:
            return self.actor(x)
        import torch as th

        net = self._network()
        threads = th.get_num_threads()
        th.set_num_threads(self.inference_threads)
        try:
            with th.no_grad():
                a = net._predict(th.as_tensor(x), deterministic=deterministic).numpy()
        finally:
            th.set_num_threads(threads)
        return net.unscale_action(a) if net.squash_output else np.clip(a, net.action_space.low, net.action_space.high)

    def reset(self, n: int | None = None) -> None:
        """Forget every row's state (the stages start again with the next observations)."""
        self.pipeline.reset()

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
        rows = np.atleast_2d(obs)
        x = self.pipeline.observation(rows, episode_starts(episode_start, rows.shape[0]))
        action = np.asarray(self.pipeline.action(self._act(x, deterministic)), dtype=np.float32)
        return (action[0] if obs.ndim == 1 else action), state

    # ---- persistence ------------------------------------------------------------------------------------------
    def save(self, folder: str | Path, algo: str, extra: dict[str, Any] | None = None) -> None:
        """Write model.zip, actor.npz, the stages' files (obs_rms.npz) and policy.json into folder."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        self.model.save(folder / "model.zip", exclude=["replay_buffer", "rollout_buffer"])
        if self.actor is not None:                    # the arrays of the file just written, for torch-free acting
            dataclasses.replace(self.actor, source_sha256=file_sha256(folder / "model.zip")).save(folder / ACTOR_FILE)
        specs = stages.save(self.pipeline, folder)
        # normalized_obs: whether the folder's obs_rms.npz belongs to the agent (a summary of the pipeline)
        meta = {"algo": algo, "pipeline": specs, "normalized_obs": any(s["stage"] == "normalize" for s in specs),
                **(extra or {})}
        if self.expected_layout is not None:          # what load checks the network and the env against
            meta["encoder_only"] = self.expected_layout.encoder_only
            if self.expected_layout.n_joints != 3:    # (the paper arm's 3 is what a folder without it means)
                meta["n_joints"] = self.expected_layout.n_joints
        train_freq = getattr(self.model, "train_freq", None)
        if hasattr(train_freq, "frequency"):          # off-policy: model.zip holds it only as a pickle
            meta["train_freq"] = [int(train_freq.frequency), str(train_freq.unit.value)]
        (folder / META_FILE).write_text(json.dumps(meta, indent=1))

    @classmethod
    def load(cls, folder: str | Path, env=None, trainable: bool = False, *, design: Any = _UNSET) -> "AgentPolicy":
        """The agent in ``folder``; its ``model`` is an :class:`ActorModel` (the network's arrays from actor.npz:
        no torch) or, for a folder without a current actor.npz, an :class:`InferenceModel` (the policy network
        alone, which is all acting needs), or with ``trainable=True`` the whole SB3 algorithm. ``env`` is the env
        (or ``env.unwrapped``) the agent acts in, whose design data its stages use (``design=``: its deprecated
        name, a DeprecationWarning).

        policy.json's ``pipeline`` (or, for an agent saved before it, the keys of that format) gives the stages.
        Nothing is unpickled: actor.npz and the stages' files (obs_rms.npz) are read with ``allow_pickle=False``,
        policy.json as JSON, and model.zip (when needed) through agents/model_file.py, which rebuilds the network
        from the file's JSON record and its weights and never runs the pickles SB3 stores there. Every field is
        checked here, so that a broken file fails now with a message naming it, not at the first action.

        Raises:
            TypeError: both ``env`` and ``design`` given.
            FileNotFoundError: policy.json, model.zip or a stage's file (obs_rms.npz of an agent trained on
                normalised observations) is missing.
            ValueError: a file is unreadable or a field wrong (the message names the file), or the agent does not
                fit ``env``.
        """
        env = _env_argument(env, design)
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
        try:
            pipeline = stages.load(meta["pipeline"], folder, getattr(env, "unwrapped", env))
            policy = cls(model, env=env, pipeline=pipeline,
                         trained_layout=ObsLayout(meta["encoder_only"], meta["n_joints"]))
        except ValueError as err:
            raise ValueError(f"{folder}: {err}") from None
        policy.meta = meta
        return policy


def _env_argument(env, design):
    """``env``, or the value of its deprecated alias ``design`` (a DeprecationWarning at the caller of
    AgentPolicy or AgentPolicy.load); TypeError for both."""
    if design is _UNSET:
        return env
    if env is not None:
        raise TypeError("give env= only: design= is its deprecated name, not a second argument")
    import warnings

    warnings.warn("design= is now env=", DeprecationWarning, stacklevel=3)
    return design


def _legacy_pipeline(obs_rms, clip_obs, epsilon, residual, env, features, action_filter, frame_stack,
                     observer) -> Pipeline:
    """The stages of AgentPolicy's keyword arguments (the format before the pipeline)."""
    if obs_rms is not None and (not isinstance(obs_rms, (tuple, list)) or len(obs_rms) != 2):
        raise ValueError("obs_rms must be (mean, var)")
    specs = stages.legacy_specs(residual, features, observer, action_filter, obs_rms is not None, clip_obs, epsilon,
                                frame_stack)
    arrays = {"obs_rms.npz": {"mean": obs_rms[0], "var": obs_rms[1]}} if obs_rms is not None else None
    return stages.build(specs, env, arrays)


# ---- policy.json ----------------------------------------------------------------------------------------------
def upgrade_meta(folder: str | Path) -> dict[str, Any]:
    """The policy.json of an agent folder in the pipeline's format: the stages of the format before it (checked,
    as it acts) under ``pipeline`` in place of its keys, every other key as it was."""
    raw = json.loads((Path(folder) / META_FILE).read_text())
    meta = read_meta(folder)
    rest = {k: v for k, v in raw.items() if k not in (*stages.LEGACY_KEYS, "algo", "pipeline")}
    return {"algo": meta["algo"], "pipeline": meta["pipeline"], "normalized_obs": meta["normalized_obs"], **rest}


_REQUIRED = ("algo", "pipeline")
_REQUIRED_BEFORE = ("algo", "residual", "clip_obs", "epsilon")        # the format before the pipeline


def read_meta(folder: str | Path) -> dict[str, Any]:
    """An agent folder's policy.json, every field the agent acts on checked; ``pipeline`` holds the checked
    stages (for the format before it: the stages its keys give, as they acted). ValueError naming the file and
    the field otherwise."""
    folder = Path(folder)
    path = folder / META_FILE
    if not path.is_file():
        raise FileNotFoundError(f"{path} is missing: {folder} is not an agent folder (AgentPolicy.save "
                                "writes policy.json, model.zip and actor.npz)")
    try:
        meta = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError, RecursionError) as err:
        raise ValueError(f"{path} is not readable JSON ({err})") from None
    if not isinstance(meta, dict):
        raise ValueError(f"{path} must hold a JSON object, got {type(meta).__name__}")
    required = _REQUIRED if "pipeline" in meta or "residual" not in meta else _REQUIRED_BEFORE
    missing = [k for k in required if k not in meta]
    if missing:
        raise ValueError(f"{path} lacks {missing}: an agent's policy.json has {list(required)} (AgentPolicy.save "
                         "writes them)")
    try:
        return {**meta, **_checked_fields(meta, folder)}
    except (TypeError, ValueError) as err:
        raise ValueError(f"{path}: {err}; fix the field or save the agent again (AgentPolicy.save)") from None


def _checked_fields(meta: dict[str, Any], folder: Path) -> dict[str, Any]:
    if meta["algo"] not in ALGORITHMS:
        raise ValueError(f"algo must be one of {list(ALGORITHMS)}, got {meta['algo']!r}")
    normalized = meta.get("normalized_obs", False)
    if not isinstance(normalized, bool):
        raise ValueError(f"normalized_obs must be true or false, got {normalized!r}")
    if "pipeline" in meta:
        before = sorted((set(stages.LEGACY_KEYS) - {"normalized_obs"}) & set(meta))
        if before:
            raise ValueError(f"it has both pipeline and the keys {before} of the format before it; remove them")
        specs = stages.check_specs(meta["pipeline"])
        if "normalized_obs" in meta and normalized != any(s["stage"] == "normalize" for s in specs):
            raise ValueError(f"normalized_obs is {str(normalized).lower()}, but the pipeline "
                             f"{'lacks' if normalized else 'has'} the normalize stage")
    else:
        # the format before the pipeline: an agent normalised if it says so, or if obs_rms.npz is there (the
        # oldest folders do not say)
        specs = stages.legacy_specs(meta["residual"], meta.get("features", False), meta.get("observer"),
                                    meta.get("action_filter"), normalized or (folder / "obs_rms.npz").exists(),
                                    meta["clip_obs"], meta["epsilon"], meta.get("frame_stack", 1))
    env_kwargs = meta.get("env_kwargs") if isinstance(meta.get("env_kwargs"), dict) else {}
    # agents saved before policy.json recorded the layout were trained on the env_kwargs an export records,
    # else on the env's default (every shipped agent: encoder_only=False)
    encoder_only = meta.get("encoder_only", env_kwargs.get("encoder_only", False))
    if not isinstance(encoder_only, bool):
        raise ValueError(f"encoder_only must be true or false, got {encoder_only!r}")
    n_joints = meta.get("n_joints", 3)
    if isinstance(n_joints, bool) or not isinstance(n_joints, int) or not 1 <= n_joints <= 8:
        raise ValueError(f"n_joints must be an integer from 1 to 8, got {n_joints!r}")
    train_freq = meta.get("train_freq")
    if train_freq is not None and not (isinstance(train_freq, list) and len(train_freq) == 2
                                       and isinstance(train_freq[0], int) and not isinstance(train_freq[0], bool)
                                       and train_freq[0] >= 1 and train_freq[1] in ("step", "episode")):
        raise ValueError(f"train_freq must be [n >= 1, \"step\" or \"episode\"], got {train_freq!r}")
    return {"pipeline": specs, "normalized_obs": any(s["stage"] == "normalize" for s in specs),
            "encoder_only": encoder_only, "n_joints": n_joints}

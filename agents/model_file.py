"""SB3 model files read without unpickling: a model.zip's weights and its JSON record, never its pickles.

SB3 saves a model as a zip of ``data`` (the algorithm's attributes as JSON; every value JSON cannot hold, such as
the policy class, the spaces and the schedules, as a cloudpickle under ``":serialized:"``, next to a readable
record of that value's first-level attributes) and ``.pth`` state dicts. SB3's own loaders
(``BaseAlgorithm.load``, ``load_from_zip_file``) unpickle every such field, so a pickle planted there runs any
code the moment the file is loaded. Here ``data`` is read as JSON and its pickles are dropped unread:

* the policy class is the MlpPolicy of one of the algorithms uwmanip trains (:data:`POLICY_CLASSES`), which the
  file's record must name; any other class is refused;
* the spaces are rebuilt from their records (a Box's shape, dtype and bounds);
* policy_kwargs and the hyperparameters are taken where they are plain JSON, or rebuilt from a record that
  determines them (a constant schedule, Gaussian action noise, a class of a short allow-list such as an
  activation of torch.nn); anything else stored only as a pickle is refused;
* the weights are the ``.pth`` state dicts, read with ``torch.load(..., weights_only=True)`` (torch's reader of
  tensors and plain containers, which builds no other object).

Every error names the file and says why (ValueError).
"""

from __future__ import annotations

import importlib
import inspect
import json
import math
import re
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["ALGORITHMS", "POLICY_CLASSES", "ModelRecord", "algorithm", "load_algorithm", "load_policy", "read_model",
           "restore_training"]

ALGORITHMS = ("ppo", "sac", "td3")
SERIALIZED = ":serialized:"
# algo -> (module, class): the MlpPolicy of each algorithm uwmanip trains (ALGORITHMS)
POLICY_CLASSES: dict[str, tuple[str, str]] = {
    "ppo": ("stable_baselines3.common.policies", "ActorCriticPolicy"),
    "sac": ("stable_baselines3.sac.policies", "SACPolicy"),
    "td3": ("stable_baselines3.td3.policies", "TD3Policy"),
}
# the classes a pickled policy_kwargs may name (by their str(), as SB3's record of the pickle gives them)
_KWARG_CLASSES: dict[str, tuple[str, str]] = {
    **{f"<class 'torch.nn.modules.activation.{n}'>": ("torch.nn", n)
       for n in ("ReLU", "Tanh", "ELU", "LeakyReLU", "SiLU", "GELU", "Sigmoid", "Softplus", "SELU", "CELU", "Mish")},
    "<class 'torch.nn.modules.linear.Identity'>": ("torch.nn", "Identity"),
    "<class 'stable_baselines3.common.torch_layers.FlattenExtractor'>":
        ("stable_baselines3.common.torch_layers", "FlattenExtractor"),
    "<class 'torch.optim.adam.Adam'>": ("torch.optim", "Adam"),
    "<class 'torch.optim.adamw.AdamW'>": ("torch.optim", "AdamW"),
    "<class 'torch.optim.rmsprop.RMSprop'>": ("torch.optim", "RMSprop"),
}
_BOX = "<class 'gymnasium.spaces.box.Box'>"
_MAX_DATA = 64 * 2 ** 20                       # a model's data record is a few kB; refuse to parse a huge one
_CONSTANT = re.compile(r"ConstantSchedule\(val=([-+0-9.eEinfa]+)\)")
_INIT = re.compile(r"<function (\w+)\.__init__ at 0x[0-9a-fA-F]+>")
# the buffers SB3 picks itself when none is given (the only ones uwmanip trains with)
_DEFAULT_BUFFERS = {"rollout_buffer_class": "RolloutBuffer", "replay_buffer_class": "ReplayBuffer"}
# what an algorithm's constructor takes that is not a hyperparameter stored in data
_NOT_HYPERPARAMETERS = ("self", "policy", "env", "device", "_init_setup_model", "tensorboard_log")


@dataclass(frozen=True)
class ModelRecord:
    """A model.zip's ``data`` as JSON: plain values, and for each pickled value its readable record (the pickle
    itself dropped, never read).

    Attributes:
        path: the file.
        data: key -> value (the records of pickled values without their ``":serialized:"`` entry).
        pickled: the keys whose values SB3 stored as pickles.
    """

    path: Path
    data: dict[str, Any]
    pickled: frozenset[str]

    def fail(self, what: str) -> ValueError:
        return ValueError(f"{self.path}: {what}")

    def plain(self, key: str, default: Any = None) -> Any:
        """data[key] if it is plain JSON (default when absent); a value stored only as a pickle is refused."""
        if key in self.pickled:
            raise self.fail(f"{key} is stored only as a pickle, which uwmanip never loads (a pickle can run any "
                            "code)")
        return self.data.get(key, default)

    def count(self, key: str) -> int:
        """A counter of the model (num_timesteps, _n_updates, ...): an integer >= 0 (0 when absent)."""
        value = self.plain(key, 0)
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise self.fail(f"{key} must be an integer >= 0, got {value!r}")
        return value

    # ---- the policy class ---------------------------------------------------------------------------------------
    def algo(self) -> str:
        """The algorithm whose MlpPolicy the file's record of its policy class names (ValueError for another)."""
        record = self.data.get("policy_class")
        if "policy_class" not in self.pickled or not isinstance(record, dict):
            raise self.fail("no record of its policy class: not a model file SB3 wrote")
        match = _INIT.fullmatch(str(record.get("__init__", "")))
        found = (record.get("__module__"), match.group(1) if match else None)
        for algo, known in POLICY_CLASSES.items():
            if found == known:
                return algo
        raise self.fail(f"its policy class {found[0]}.{found[1]} is not one uwmanip loads (the MlpPolicy of "
                        f"{', '.join(a.upper() for a in POLICY_CLASSES)}: "
                        f"{', '.join(f'{m}.{c}' for m, c in POLICY_CLASSES.values())})")

    def check_algo(self, algo: str | None) -> str:
        """The file's algorithm, which must be ``algo`` when given."""
        found = self.algo()
        if algo is not None and found != algo:
            raise self.fail(f"it holds a {found.upper()} model, not the {str(algo).upper()} model expected here "
                            f"(a model.zip of another agent or run?)")
        return found

    # ---- spaces and kwargs --------------------------------------------------------------------------------------
    def space(self, key: str):
        """The Box of observation_space or action_space, rebuilt from its record (1-D float Boxes only)."""
        from gymnasium import spaces

        record = self.data.get(key)
        if not isinstance(record, dict) or record.get(":type:") != _BOX:
            raise self.fail(f"{key} is not a recorded gymnasium Box (uwmanip's agents see and act in flat Boxes)")
        shape, dtype = record.get("_shape"), record.get("dtype")
        if not (isinstance(shape, list) and len(shape) == 1 and isinstance(shape[0], int) and shape[0] > 0
                and not isinstance(shape[0], bool)):
            raise self.fail(f"{key} must be a 1-D Box, got shape {shape!r}")
        if dtype not in ("float32", "float64"):
            raise self.fail(f"{key} must be a float32 or float64 Box, got dtype {dtype!r}")
        low, high = (self._bounds(record.get(b), shape[0], f"{key}.{b}") for b in ("low", "high"))
        if np.any(low > high):
            raise self.fail(f"{key} has a low bound above its high bound")
        return spaces.Box(low.astype(dtype), high.astype(dtype), dtype=dtype)

    def _bounds(self, text: Any, n: int, what: str) -> np.ndarray:
        """A numpy array printed by str() (as SB3's record holds a Box's bounds), n numbers, none NaN."""
        if not isinstance(text, str) or "..." in text:
            raise self.fail(f"{what} is not a readable list of {n} numbers")
        try:
            values = np.array([float(t) for t in text.replace("[", " ").replace("]", " ").split()])
        except ValueError:
            raise self.fail(f"{what} is not a readable list of {n} numbers: {text[:80]!r}") from None
        if values.shape != (n,) or np.any(np.isnan(values)):
            raise self.fail(f"{what} must hold {n} numbers (no NaN), got {text[:80]!r}")
        return values

    def policy_kwargs(self) -> dict[str, Any]:
        """policy_kwargs: plain JSON, or the record of a pickled dict whose values are plain JSON or classes of
        a short allow-list (activations of torch.nn, SB3's FlattenExtractor, torch's Adam/AdamW/RMSprop)."""
        value = self.data.get("policy_kwargs")
        if value is None:
            return {}
        if "policy_kwargs" not in self.pickled:
            if not isinstance(value, dict):
                raise self.fail(f"policy_kwargs must be a mapping, got {value!r}")
            return dict(value)
        if value.get(":type:") != "<class 'dict'>":
            raise self.fail(f"policy_kwargs is a pickled {value.get(':type:')}, not a dict")
        kwargs = {}
        for key, item in value.items():
            if key == ":type:":
                continue
            if isinstance(item, str):          # str() of a value JSON cannot hold: only known classes are rebuilt
                if item not in _KWARG_CLASSES:
                    raise self.fail(f"policy_kwargs[{key!r}] is {item[:80]!r}, stored only as a pickle; uwmanip "
                                    f"rebuilds only {sorted(n for _, n in _KWARG_CLASSES.values())}")
                module, name = _KWARG_CLASSES[item]
                item = getattr(importlib.import_module(module), name)
            kwargs[key] = item
        return kwargs

    def number(self, key: str) -> float | None:
        """A float hyperparameter: plain, or a pickled constant schedule (its record names the constant)."""
        if key not in self.pickled:
            value = self.data.get(key)
            if value is not None and (isinstance(value, bool) or not isinstance(value, (int, float))):
                raise self.fail(f"{key} must be a number, got {value!r}")
            return value
        match = _CONSTANT.fullmatch(str(self.data[key].get("value_schedule", "")))
        if match is None:
            raise self.fail(f"{key} is a schedule stored only as a pickle; uwmanip rebuilds constant ones only")
        try:
            return float(match.group(1))
        except ValueError:
            raise self.fail(f"{key}: unreadable constant {match.group(1)!r}") from None

    def action_noise(self):
        """The exploration noise of TD3/SAC: None, or Gaussian noise rebuilt from its record (mean and std)."""
        if "action_noise" not in self.pickled:
            if self.data.get("action_noise") is not None:
                raise self.fail(f"action_noise must be null or recorded noise, got {self.data['action_noise']!r}")
            return None
        from stable_baselines3.common.noise import NormalActionNoise

        record = self.data["action_noise"]
        if record.get(":type:") != "<class 'stable_baselines3.common.noise.NormalActionNoise'>":
            raise self.fail(f"action_noise is a pickled {record.get(':type:')}; uwmanip rebuilds NormalActionNoise "
                            "only")
        n = self.space("action_space").shape[0]
        return NormalActionNoise(self._bounds(record.get("_mu"), n, "action_noise._mu"),
                                 self._bounds(record.get("_sigma"), n, "action_noise._sigma"))

    def default_buffer(self, key: str) -> None:
        """None (SB3's default buffer) if the file's buffer class is that default; else refused."""
        if key not in self.data or self.data[key] is None:
            return None
        record = self.data[key]
        match = _INIT.fullmatch(str(record.get("__init__", ""))) if isinstance(record, dict) else None
        if key not in self.pickled or record.get("__module__") != "stable_baselines3.common.buffers" \
                or match is None or match.group(1) != _DEFAULT_BUFFERS[key]:
            raise self.fail(f"{key} is not SB3's {_DEFAULT_BUFFERS[key]}, the only buffer uwmanip trains with")
        return None

    # ---- weights ------------------------------------------------------------------------------------------------
    def weights(self) -> tuple[dict[str, Any], dict[str, Any]]:
        """(state dicts by name, the other torch variables), read with ``torch.load(weights_only=True)``."""
        from stable_baselines3.common.save_util import load_from_zip_file

        try:                                   # load_data=False: the data record (and its pickles) is not read
            _, params, variables = load_from_zip_file(self.path, load_data=False, device="cpu")
        except Exception as err:               # whatever a damaged file raises, said with the file's name
            raise self.fail(f"its weights are not readable ({type(err).__name__}: {err}); the file is damaged "
                            "or not an SB3 model") from None
        if "policy" not in (params or {}):
            raise self.fail("it has no policy weights (policy.pth): not an SB3 model file")
        if variables is not None and not isinstance(variables, dict):
            raise self.fail("its pytorch_variables.pth is not a mapping of tensors")
        return params, dict(variables or {})


def read_model(path: str | Path) -> ModelRecord:
    """The ``data`` record of an SB3 model.zip as JSON (its pickles dropped unread); ValueError if the file is
    not a readable SB3 model."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path} is missing")
    try:
        with zipfile.ZipFile(path) as archive:
            if "data" not in archive.namelist():
                raise ValueError("no data record")
            if archive.getinfo("data").file_size > _MAX_DATA:
                raise ValueError("its data record is implausibly large")
            raw = json.loads(archive.read("data").decode("utf-8"))
    except (OSError, EOFError, ValueError, RecursionError, RuntimeError, zipfile.BadZipFile) as err:
        raise ValueError(f"{path} is not a readable SB3 model file ({type(err).__name__}: {err}); the file is "
                         "damaged (an interrupted copy?) or not a model.zip") from None
    if not isinstance(raw, dict):
        raise ValueError(f"{path} is not an SB3 model file: its data record is not a mapping")
    pickled = frozenset(k for k, v in raw.items() if isinstance(v, dict) and SERIALIZED in v)
    data = {k: ({kk: vv for kk, vv in v.items() if kk != SERIALIZED} if k in pickled else v) for k, v in raw.items()}
    return ModelRecord(path, data, pickled)


def algorithm(name: str):
    """The SB3 algorithm class of ``name`` (one of ALGORITHMS); imports SB3 (and torch) on first use."""
    from stable_baselines3 import PPO, SAC, TD3

    classes = {"ppo": PPO, "sac": SAC, "td3": TD3}
    if name not in classes:
        raise ValueError(f"algo must be one of {list(ALGORITHMS)}, got {name!r}")
    return classes[name]


def _policy_class(algo: str):
    module, name = POLICY_CLASSES[algo]
    return getattr(importlib.import_module(module), name)


def load_policy(path: str | Path, algo: str | None = None, optimizer_class=None):
    """The SB3 policy network of a model.zip, rebuilt from its JSON record and weights (no pickle is read).

    Args:
        path: the model file.
        algo: the algorithm the file must hold (default: whichever of POLICY_CLASSES it names).
        optimizer_class: replaces the optimiser the policy builds (an inference-only stand-in).

    Returns:
        (policy in evaluation mode, observation space, action space).
    """
    record = read_model(path)
    cls = _policy_class(record.check_algo(algo))
    kwargs = record.policy_kwargs()
    use_sde = record.plain("use_sde")
    if use_sde is not None and "use_sde" not in kwargs and "use_sde" in inspect.signature(cls).parameters:
        kwargs["use_sde"] = bool(use_sde)                  # what on-policy algorithms add themselves
    if optimizer_class is not None:
        kwargs["optimizer_class"] = optimizer_class
        kwargs.pop("optimizer_kwargs", None)
    obs_space, act_space = record.space("observation_space"), record.space("action_space")
    try:
        policy = cls(obs_space, act_space, lambda _: 0.0, **kwargs)
    except (TypeError, ValueError, KeyError, AssertionError, RuntimeError) as err:
        raise record.fail(f"cannot rebuild its network from policy_kwargs {kwargs}: {err}") from None
    params, _ = record.weights()
    try:
        policy.load_state_dict(params["policy"])
    except (RuntimeError, KeyError, TypeError, ValueError) as err:
        raise record.fail(f"its weights do not fit the network its record describes: {err}") from None
    policy.set_training_mode(False)
    return policy, obs_space, act_space


def _hyperparameters(record: ModelRecord, cls, train_freq) -> dict[str, Any]:
    """The constructor arguments of ``cls`` that the record holds, plain or rebuilt (see the module docstring)."""
    kwargs: dict[str, Any] = {}
    for name in inspect.signature(cls.__init__).parameters:
        key = "_stats_window_size" if name == "stats_window_size" else name
        if name in _NOT_HYPERPARAMETERS or key not in record.data:
            continue
        if name == "policy_kwargs":
            kwargs[name] = record.policy_kwargs()
        elif name in ("learning_rate", "clip_range", "clip_range_vf"):
            kwargs[name] = record.number(key)
        elif name == "action_noise":
            kwargs[name] = record.action_noise()
        elif name in _DEFAULT_BUFFERS:
            kwargs[name] = record.default_buffer(key)
        elif name == "train_freq":
            if train_freq is None:
                raise record.fail("its train_freq is stored only as a pickle, and the agent's policy.json does "
                                  "not record it (saved by an older version); load the agent for acting "
                                  "(trainable=False), or save it again with AgentPolicy.save")
            kwargs[name] = tuple(train_freq)
        else:
            kwargs[name] = record.plain(key)
    if kwargs.get("learning_rate") is None and "learning_rate" in record.data:
        raise record.fail("learning_rate is not recorded as a number")
    return kwargs


def load_algorithm(path: str | Path, algo: str, train_freq=None):
    """The whole SB3 algorithm of a model.zip (weights, optimiser states, counters, hyperparameters), rebuilt
    without reading any pickle. ``train_freq`` ([n, "step"]) is what an off-policy model stores only as a pickle
    (AgentPolicy.save records it in policy.json)."""
    record = read_model(path)
    record.check_algo(algo)
    cls = algorithm(algo)
    kwargs = _hyperparameters(record, cls, train_freq)
    try:
        model = cls("MlpPolicy", env=None, device="cpu", _init_setup_model=False, **kwargs)
        model.observation_space = record.space("observation_space")
        model.action_space = record.space("action_space")
        model.n_envs = max(1, record.count("n_envs"))
        model._setup_model()
    except (TypeError, ValueError, KeyError, AssertionError, RuntimeError) as err:
        raise record.fail(f"cannot rebuild its {algo.upper()} model from the hyperparameters it records: "
                          f"{err}") from None
    restore_training(model, record)
    return model


def restore_training(model, record: ModelRecord | str | Path) -> None:
    """Put a model file's training state into ``model`` (an algorithm of the same kind and network, built by the
    caller): the network and optimiser weights, the torch variables (SAC's entropy coefficient) and the counters
    (steps, updates, episodes). ValueError, naming the file, when they do not fit."""
    from stable_baselines3.common.save_util import recursive_setattr

    record = record if isinstance(record, ModelRecord) else read_model(record)
    ours = (type(model.policy).__module__, type(model.policy).__name__)
    algo = next((a for a, known in POLICY_CLASSES.items() if known == ours), None)
    if algo is None:
        raise ValueError(f"restore_training needs a model with the MlpPolicy of {list(POLICY_CLASSES)}, got {ours}")
    record.check_algo(algo)
    for key in ("observation_space", "action_space"):
        space, ours = record.space(key), getattr(model, key)
        if space.shape != ours.shape or not (np.allclose(space.low, ours.low) and np.allclose(space.high, ours.high)):
            raise record.fail(f"its {key} {space} is not the one here, {ours}: the file is another agent's or "
                              "run's")
    params, variables = record.weights()
    try:
        model.set_parameters(params, exact_match=True, device="cpu")
    except (ValueError, RuntimeError, KeyError, TypeError) as err:
        raise record.fail(f"its weights do not fit this {algo.upper()} model (another network or "
                          f"algorithm?): {err}") from None
    _, names = model._get_torch_save_params()
    unknown = sorted(set(variables) - set(names))
    if unknown:
        raise record.fail(f"it holds torch variables {unknown} that this {algo.upper()} model does not have "
                          f"(it has {names}): another configuration (e.g. a fixed against a learned ent_coef)")
    import torch as th

    for name in names:
        value = variables.get(name)
        if value is None:
            continue
        ours = _get(model, name)
        if not isinstance(value, th.Tensor) or value.shape != ours.shape or not bool(th.isfinite(value).all()):
            raise record.fail(f"its torch variable {name} is not a finite tensor of shape {tuple(ours.shape)}")
        recursive_setattr(model, f"{name}.data", value.data)      # in place: the optimiser keeps its tensor
    model.num_timesteps = record.count("num_timesteps")
    model._n_updates = record.count("_n_updates")
    model._episode_num = record.count("_episode_num")
    progress = record.plain("_current_progress_remaining", 1.0)
    if isinstance(progress, (int, float)) and not isinstance(progress, bool) and math.isfinite(progress):
        model._current_progress_remaining = float(progress)
    if getattr(model, "use_sde", False):
        model.policy.reset_noise()


def _get(model, name: str):
    obj = model
    for part in name.split("."):
        obj = getattr(obj, part)
    return obj

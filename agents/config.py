"""Hyperparameters: versioned YAML files in rl-zoo3's layout, loaded into typed dataclasses.

``agents/hyperparams/<algo>.yml`` maps env ids to hyperparameters, exactly as rl-zoo3 reads them (so the same
file drives ``python -m rl_zoo3.train --algo sac --env UWManip-Track-v0 --conf-file agents/hyperparams/sac.yml``).
Keys that are not fields of the algorithm's dataclass are an error, never silently ignored.
"""

from __future__ import annotations

import dataclasses
import typing
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import yaml

__all__ = ["CONFIG_TYPES", "HYPERPARAMS_DIR", "PPOConfig", "SACConfig", "TD3Config", "TrainConfig", "load_config"]

HYPERPARAMS_DIR = Path(__file__).parent / "hyperparams"
RESIDUAL_WRAPPER = "agents.residual.ResidualWrapper"
FEATURES_WRAPPER = "agents.features.ErrorFeaturesWrapper"
TASK_FEATURES_WRAPPER = "agents.features.TaskScaledFeaturesWrapper"
REWARD_WRAPPER = "agents.rewards.TrainingRewardWrapper"
LOWPASS_WRAPPER = "agents.action_filter.LowPassActionWrapper"
OBSERVER_WRAPPER = "agents.observer_input.TaskScaledObserverWrapper"
KNOWN_WRAPPERS = (RESIDUAL_WRAPPER, FEATURES_WRAPPER, TASK_FEATURES_WRAPPER, REWARD_WRAPPER, LOWPASS_WRAPPER,
                  OBSERVER_WRAPPER)
OBSERVER_KWARGS = ("alpha", "scale")


@dataclass(frozen=True)
class TrainConfig:
    """Keys rl-zoo3 handles itself (not algorithm arguments).

    Attributes:
        n_timesteps: total environment steps of training.
        policy: SB3 policy name.
        n_envs: number of parallel arms (one native batched env).
        normalize: VecNormalize: False, True, or an rl-zoo3 string such as "dict(norm_obs=True, norm_reward=False)".
        policy_kwargs: an rl-zoo3 string such as "dict(net_arch=[64, 64])".
        env_wrapper: rl-zoo3 wrapper spec (a name, a {name: kwargs} dict, or a list of them); known here:
            ``agents.residual.ResidualWrapper`` (kwargs controller, scale),
            ``agents.features.ErrorFeaturesWrapper`` (no kwargs) or
            ``agents.features.TaskScaledFeaturesWrapper`` (kwargs: the scales of agents.features.FeatureMap),
            ``agents.rewards.TrainingRewardWrapper`` (kwargs: agents.rewards.TrainingReward's) and
            ``agents.action_filter.LowPassActionWrapper`` (kwarg alpha) and
            ``agents.observer_input.TaskScaledObserverWrapper`` (the task-scaled features and the disturbance
            observer's estimate; kwargs alpha, scale and the FeatureMap's scales).
        frame_stack: the network sees the last this many inputs (SB3's VecFrameStack after VecNormalize, as
            rl-zoo3 stacks; agents/frame_stack.py); None or 1 for the current one only.
    """

    n_timesteps: int
    policy: str = "MlpPolicy"
    n_envs: int = 1
    normalize: bool | str = False
    policy_kwargs: str | None = None
    env_wrapper: Any = None
    frame_stack: int | None = None

    def algo_kwargs(self) -> dict[str, Any]:
        """The fields that are arguments of the SB3 algorithm's constructor."""
        base = {f.name for f in fields(TrainConfig)}
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name not in base
                and getattr(self, f.name) is not None}

    def parsed_policy_kwargs(self) -> dict[str, Any]:
        return _eval_dict(self.policy_kwargs, "policy_kwargs") if self.policy_kwargs else {}

    def normalize_kwargs(self) -> dict[str, Any] | None:
        """Keyword arguments of VecNormalize, or None when not normalising."""
        if self.normalize is False or self.normalize is None:
            return None
        if self.normalize is True:
            return {}
        return _eval_dict(self.normalize, "normalize")

    def wrappers(self) -> dict[str, dict[str, Any]]:
        """The env_wrapper specs as {name: kwargs} (ValueError for a wrapper this trainer does not know)."""
        if self.env_wrapper is None:
            return {}
        specs = self.env_wrapper if isinstance(self.env_wrapper, list) else [self.env_wrapper]
        out = {}
        for spec in specs:
            if not isinstance(spec, (str, dict)) or (isinstance(spec, dict) and len(spec) != 1):
                raise ValueError(f"env_wrapper entries must each be a wrapper name or {{name: kwargs}} with one "
                                 f"name, got {spec!r}: list several wrappers one per '- ' line (check the "
                                 "indentation)")
            name, kwargs = (spec, {}) if isinstance(spec, str) else next(iter(spec.items()))
            if name not in KNOWN_WRAPPERS:
                raise ValueError(f"unsupported env_wrapper {name!r}; known: {list(KNOWN_WRAPPERS)}")
            out[name] = dict(kwargs or {})
        if LOWPASS_WRAPPER in out and RESIDUAL_WRAPPER in out:
            raise ValueError(f"env_wrapper: {LOWPASS_WRAPPER} filters a plain agent's action; it does not go with "
                             f"{RESIDUAL_WRAPPER}")
        maps = [w for w in (FEATURES_WRAPPER, TASK_FEATURES_WRAPPER, OBSERVER_WRAPPER) if w in out]
        if len(maps) > 1:
            raise ValueError(f"env_wrapper: {' and '.join(maps)} are feature maps; give one")
        if OBSERVER_WRAPPER in out and RESIDUAL_WRAPPER in out:
            raise ValueError(f"env_wrapper: {OBSERVER_WRAPPER} needs the executed action, which a residual agent "
                             f"does not choose alone; it does not go with {RESIDUAL_WRAPPER}")
        return out

    def residual(self) -> dict[str, Any] | None:
        """The residual wrapper's arguments (controller, scale), or None."""
        return self.wrappers().get(RESIDUAL_WRAPPER)

    def feature_map(self):
        """The agents.features.FeatureMap the agent sees, or None for the raw observation."""
        from agents.features import FeatureMap

        wrappers = self.wrappers()
        if FEATURES_WRAPPER in wrappers:
            if wrappers[FEATURES_WRAPPER]:
                raise ValueError(f"{FEATURES_WRAPPER} takes no arguments, got {wrappers[FEATURES_WRAPPER]}")
            return FeatureMap()
        if TASK_FEATURES_WRAPPER in wrappers:
            return FeatureMap("task_scaled", **wrappers[TASK_FEATURES_WRAPPER])
        if OBSERVER_WRAPPER in wrappers:
            return FeatureMap("task_scaled", **{k: v for k, v in wrappers[OBSERVER_WRAPPER].items()
                                                if k not in OBSERVER_KWARGS})
        return None

    def observer(self) -> dict[str, float] | None:
        """The disturbance observer input's arguments {alpha, scale} (agents/observer_input.py), or None."""
        from agents.features import check_positive

        wrappers = self.wrappers()
        if OBSERVER_WRAPPER not in wrappers:
            return None
        kwargs = wrappers[OBSERVER_WRAPPER]
        return {k: check_positive(f"observer {k}", kwargs.get(k, default))
                for k, default in (("alpha", 2.0), ("scale", 0.05))}

    def action_filter(self) -> float | None:
        """The low-pass action's alpha (agents/action_filter.py), or None without the filter."""
        from agents.action_filter import check_alpha

        wrappers = self.wrappers()
        if LOWPASS_WRAPPER not in wrappers:
            return None
        kwargs = dict(wrappers[LOWPASS_WRAPPER])
        unknown = sorted(set(kwargs) - {"alpha"})
        if unknown:
            raise ValueError(f"{LOWPASS_WRAPPER}: unknown arguments {unknown}; known: ['alpha']")
        return check_alpha(kwargs.get("alpha", 0.3))

    def stacked_frames(self) -> int:
        """How many inputs the network sees side by side (1: the current one)."""
        from agents.frame_stack import check_frames

        return 1 if self.frame_stack is None else check_frames(self.frame_stack)

    def training_reward(self):
        """The agents.rewards.TrainingReward the agent trains on, or None for the env's reward."""
        from agents.rewards import TrainingReward

        wrappers = self.wrappers()
        return TrainingReward.from_kwargs(wrappers[REWARD_WRAPPER]) if REWARD_WRAPPER in wrappers else None


@dataclass(frozen=True)
class OffPolicyConfig(TrainConfig):
    """What SAC and TD3 share."""

    learning_rate: float = 3e-4
    buffer_size: int = 1_000_000
    learning_starts: int = 100
    batch_size: int = 256
    tau: float = 0.005
    gamma: float = 0.99
    train_freq: int = 1
    gradient_steps: int = 1


@dataclass(frozen=True)
class SACConfig(OffPolicyConfig):
    ent_coef: str | float = "auto"
    target_entropy: str | float = "auto"
    use_sde: bool = False


@dataclass(frozen=True)
class TD3Config(OffPolicyConfig):
    learning_rate: float = 1e-3
    policy_delay: int = 2
    target_policy_noise: float = 0.2
    target_noise_clip: float = 0.5
    noise_type: str | None = "normal"      # rl-zoo3 keys: the exploration noise
    noise_std: float = 0.1

    def algo_kwargs(self) -> dict[str, Any]:
        kw = super().algo_kwargs()
        kw.pop("noise_type", None)
        kw.pop("noise_std", None)
        return kw


@dataclass(frozen=True)
class PPOConfig(TrainConfig):
    learning_rate: float = 3e-4
    n_steps: int = 2048
    batch_size: int = 64
    n_epochs: int = 10
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    use_sde: bool = False
    sde_sample_freq: int = -1


CONFIG_TYPES: dict[str, type[TrainConfig]] = {"sac": SACConfig, "td3": TD3Config, "ppo": PPOConfig}


def _literal(node, text: str, name: str) -> Any:
    """The value of an rl-zoo3 expression node: literals, lists, tuples, {...} and dict(key=value, ...)."""
    import ast

    if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "dict" \
            and not node.args and all(k.arg is not None for k in node.keywords):
        keys = [k.arg for k in node.keywords]
        repeated = sorted({k for k in keys if keys.count(k) > 1})
        if repeated:
            raise ValueError(f"cannot parse {name}={text!r}: keyword {repeated} repeated")
        return {k.arg: _literal(k.value, text, name) for k in node.keywords}
    if isinstance(node, (ast.List, ast.Tuple)):
        values = [_literal(v, text, name) for v in node.elts]
        return values if isinstance(node, ast.List) else tuple(values)
    try:
        if isinstance(node, ast.Dict) and None not in node.keys:
            return {_literal(k, text, name): _literal(v, text, name) for k, v in zip(node.keys, node.values)}
        return ast.literal_eval(node)
    except TypeError as exc:                       # e.g. {[1]: 2}: an unhashable key
        raise ValueError(f"cannot parse {name}={text!r}: {exc}") from None
    except ValueError:
        raise ValueError(f"cannot parse {name}={text!r}: only numbers, strings, True/False/None, lists, tuples "
                         f"and dict(...) are allowed, got {ast.unparse(node)!r}") from None


def _eval_dict(text: str, name: str) -> dict[str, Any]:
    """rl-zoo3 writes dicts as Python expressions ("dict(net_arch=[64, 64])"); read them as literals only
    (parsed, never evaluated)."""
    import ast

    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        raise ValueError(f"cannot parse {name}={text!r}: {exc.msg}") from None
    value = _literal(tree.body, text, name)
    if not isinstance(value, dict):
        raise ValueError(f"{name} must evaluate to a dict, got {value!r}")
    return value


def _coerce(value: Any, annotation: Any, key: str) -> Any:
    """YAML reads 1e6 as a string; convert to the field's numeric type where the field wants one."""
    hints = typing.get_args(annotation) or (annotation,)
    if isinstance(value, str) and (int in hints or float in hints):
        try:
            number = float(value)
        except ValueError:
            if str in hints:
                return value
            raise ValueError(f"{key} must be a number, got {value!r}") from None
        return int(number) if int in hints and float not in hints else number
    if isinstance(value, float) and int in hints and float not in hints:
        if value != int(value):
            raise ValueError(f"{key} must be an integer, got {value}")
        return int(value)
    return value


def load_config(algo: str, env_id: str, path: str | Path | None = None) -> TrainConfig:
    """The hyperparameters of ``algo`` for ``env_id`` from ``path`` (default ``hyperparams/<algo>.yml``).

    Raises:
        ValueError: unknown algorithm, env id missing from the file, or keys that are not fields.
    """
    if algo not in CONFIG_TYPES:
        raise ValueError(f"algo must be one of {sorted(CONFIG_TYPES)}, got {algo!r}")
    path = Path(path) if path is not None else HYPERPARAMS_DIR / f"{algo}.yml"
    if not path.is_file():
        raise ValueError(f"no hyperparameter file {path}; the shipped ones are "
                         f"{sorted(p.name for p in HYPERPARAMS_DIR.glob('*.yml'))}")
    data = yaml.safe_load(path.read_text()) or {}
    if env_id not in data:
        raise ValueError(f"{path} has no hyperparameters for {env_id!r}; it has {sorted(data)}")
    entry = dict(data[env_id])
    cls = CONFIG_TYPES[algo]
    hints = typing.get_type_hints(cls)
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(entry) - known)
    if unknown:
        raise ValueError(f"{path} [{env_id}]: keys {unknown} are not hyperparameters of {algo} "
                         f"(known: {sorted(known)})")
    if "n_timesteps" not in entry:
        raise ValueError(f"{path} [{env_id}]: n_timesteps is required")
    config = cls(**{k: _coerce(v, hints[k], k) for k, v in entry.items()})
    try:                                   # the wrappers' arguments are checked now, not when training starts
        config.feature_map()
        config.training_reward()
        config.action_filter()
        config.observer()
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{path} [{env_id}]: env_wrapper: {exc}") from None
    try:
        config.stacked_frames()
    except ValueError as exc:
        raise ValueError(f"{path} [{env_id}]: {exc}") from None
    return config


def to_yaml(config: TrainConfig, env_id: str) -> str:
    """The config as an rl-zoo3 YAML entry (written next to a trained model)."""
    values = {f.name: getattr(config, f.name) for f in dataclasses.fields(config)}
    return yaml.safe_dump({env_id: values}, sort_keys=False)

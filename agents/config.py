"""Hyperparameters: versioned YAML files in rl-zoo3's layout, loaded into typed dataclasses.

``agents/hyperparams/<algo>.yml`` maps env ids to hyperparameters, exactly as rl-zoo3 reads them (so the same
file drives ``python -m rl_zoo3.train --algo sac --env UWManip-Track-v0 --conf-file agents/hyperparams/sac.yml``).
Keys that are not fields of the algorithm's dataclass are an error, never silently ignored.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import yaml

__all__ = ["CONFIG_TYPES", "HYPERPARAMS_DIR", "PPOConfig", "SACConfig", "TD3Config", "TrainConfig", "check_values",
           "load_config", "section_for"]

HYPERPARAMS_DIR = Path(__file__).parent / "hyperparams"
REWARD_WRAPPER = "agents.rewards.TrainingRewardWrapper"


def known_wrappers() -> tuple[str, ...]:
    """The env_wrapper names this trainer knows: the training reward's and the stages' (agents/pipeline.py)."""
    from agents.pipeline import wrapper_names

    return (*wrapper_names(), REWARD_WRAPPER)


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
            ``agents.rewards.TrainingRewardWrapper`` (kwargs: agents.rewards.TrainingReward's) and the wrappers
            of the agent's input stages (agents/pipeline.py's STAGES: ``agents.residual.ResidualWrapper``
            (kwargs controller, scale), ``agents.features.ErrorFeaturesWrapper`` (no kwargs) or
            ``agents.features.TaskScaledFeaturesWrapper`` (kwargs: the scales of agents.features.FeatureMap),
            ``agents.action_filter.LowPassActionWrapper`` (kwarg alpha) and
            ``agents.observer_input.TaskScaledObserverWrapper`` (the task-scaled features and the disturbance
            observer's estimate; kwargs alpha, scale and the FeatureMap's scales)).
        frame_stack: the network sees the last this many inputs (the frame stack stage after the
            normalisation, as rl-zoo3 stacks; agents/frame_stack.py); None or 1 for the current one only.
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
            if name not in known_wrappers():
                raise ValueError(f"unsupported env_wrapper {name!r}; known: {list(known_wrappers())}")
            out[name] = dict(kwargs or {})
        return out

    def pipeline_specs(self) -> list[dict[str, Any]]:
        """The agent's input stages this config asks for (agents/pipeline.py: their policy.json entries, in the
        pipeline's order, each stage reading its part of the config); ValueError for bad arguments or stages
        that do not go together."""
        from agents.pipeline import specs_from_config

        return specs_from_config(self)

    def stage(self, key: str) -> dict[str, Any] | None:
        """The entry of the stage ``key`` ("features", "residual", "frame_stack", ...), or None."""
        return next((s for s in self.pipeline_specs() if s["stage"] == key), None)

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


# ---- value checks: nonsense (n_envs: -1, gamma: 2) is refused when the file is read, not deep inside SB3 -----------
def _integer(minimum: int, also: tuple[int, ...] = ()):
    def check(value: Any) -> str | None:
        ok = isinstance(value, int) and not isinstance(value, bool) and (value >= minimum or value in also)
        return None if ok else f"an integer >= {minimum}" + "".join(f" or {a}" for a in also)
    return check


def _number(low: float, high: float = math.inf, low_open: bool = True, high_open: bool = False):
    def check(value: Any) -> str | None:
        ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) \
            and (low < value if low_open else low <= value) and (value < high if high_open else value <= high)
        return None if ok else (f"a number in {'(' if low_open else '['}{low}, {high}{')' if high_open else ']'}"
                                if high != math.inf else f"a number {'>' if low_open else '>='} {low}")
    return check


def _flag(value: Any) -> str | None:
    return None if isinstance(value, bool) else "true or false"


def _sac_ent_coef(value: Any) -> str | None:
    """SAC's ent_coef: a number >= 0, "auto", or "auto_<initial value > 0>"."""
    if isinstance(value, str) and value.startswith("auto"):
        rest = value[len("auto"):]
        try:
            if rest == "" or (rest.startswith("_") and float(rest[1:]) > 0):
                return None
        except ValueError:
            pass
    elif _number(0.0, low_open=False)(value) is None:
        return None
    return 'a number >= 0, "auto" or "auto_<initial value>"'


def _target_entropy(value: Any) -> str | None:
    return None if value == "auto" or _number(-math.inf)(value) is None else 'a number or "auto"'


_RULES: dict[str, Any] = {
    "n_timesteps": _integer(1), "n_envs": _integer(1), "learning_rate": _number(0.0),
    "gamma": _number(0.0, 1.0), "batch_size": _integer(1),
    # on-policy
    "n_steps": _integer(1), "n_epochs": _integer(1), "gae_lambda": _number(0.0, 1.0, low_open=False),
    "clip_range": _number(0.0), "ent_coef": _number(0.0, low_open=False), "vf_coef": _number(0.0, low_open=False),
    "max_grad_norm": _number(0.0), "use_sde": _flag, "sde_sample_freq": _integer(-1),
    # off-policy
    "buffer_size": _integer(1), "learning_starts": _integer(0), "tau": _number(0.0, 1.0), "train_freq": _integer(1),
    "gradient_steps": _integer(1, also=(-1,)), "target_entropy": _target_entropy,
    "policy_delay": _integer(1), "target_policy_noise": _number(0.0, low_open=False),
    "target_noise_clip": _number(0.0, low_open=False), "noise_std": _number(0.0, low_open=False),
}
_POLICIES = ("MlpPolicy",)                  # what agents/actor.py and agents/model_file.py load
_NORMALIZE_KEYS = ("norm_obs", "norm_reward", "clip_obs", "clip_reward", "gamma", "epsilon")


def check_values(config: TrainConfig) -> None:
    """Every hyperparameter of config is a value its algorithm can train with; ValueError naming the first that
    is not (the field, what it must be, what it is)."""
    rules = dict(_RULES)
    if isinstance(config, PPOConfig):
        rules["batch_size"] = _integer(2)                   # PPO normalises advantages over a mini-batch
    if isinstance(config, SACConfig):
        rules["ent_coef"] = _sac_ent_coef
    for f in fields(config):
        value = getattr(config, f.name)
        what = rules[f.name](value) if f.name in rules else None
        if what is not None:
            raise ValueError(f"{f.name} must be {what}, got {value!r}")
    if config.policy not in _POLICIES:
        raise ValueError(f"policy must be one of {list(_POLICIES)} (the networks uwmanip's agents load), got "
                         f"{config.policy!r}")
    if isinstance(config, TD3Config) and config.noise_type not in (None, "normal"):
        raise ValueError(f"noise_type must be null or 'normal', got {config.noise_type!r}")
    if isinstance(config, PPOConfig) and config.n_steps * config.n_envs < 2:
        raise ValueError(f"n_steps x n_envs must be at least 2 (PPO's rollout), got {config.n_steps} x {config.n_envs}")
    if not isinstance(config.normalize, (bool, str)):
        raise ValueError(f"normalize must be true, false or an rl-zoo3 dict(...) string, got {config.normalize!r}")
    if config.policy_kwargs is not None and not isinstance(config.policy_kwargs, str):
        raise ValueError(f"policy_kwargs must be an rl-zoo3 dict(...) string, got {config.policy_kwargs!r}")
    normalize = config.normalize_kwargs() or {}
    unknown = sorted(set(normalize) - set(_NORMALIZE_KEYS))
    if unknown:
        raise ValueError(f"normalize: unknown keys {unknown}; known: {list(_NORMALIZE_KEYS)}")
    for key in ("norm_obs", "norm_reward"):
        if key in normalize and _flag(normalize[key]) is not None:
            raise ValueError(f"normalize: {key} must be True or False, got {normalize[key]!r}")
    for key, rule in (("clip_obs", _number(0.0)), ("clip_reward", _number(0.0)), ("gamma", _number(0.0, 1.0)),
                      ("epsilon", _number(0.0))):
        if key in normalize and rule(normalize[key]) is not None:
            raise ValueError(f"normalize: {key} must be {rule(normalize[key])}, got {normalize[key]!r}")
    _check_policy_kwargs(config.parsed_policy_kwargs())


def _check_policy_kwargs(kwargs: dict[str, Any]) -> None:
    """net_arch (a list of layer sizes, or a dict of them per network) and log_std_init, the keys the shipped
    configs use; other keys are SB3's to check."""
    def sizes(value: Any) -> bool:
        return isinstance(value, list) and all(isinstance(n, int) and not isinstance(n, bool) and n >= 1
                                               for n in value)

    arch = kwargs.get("net_arch")
    if arch is not None and not (sizes(arch) or (isinstance(arch, dict) and all(sizes(v) for v in arch.values()))):
        raise ValueError(f"policy_kwargs: net_arch must be a list of layer sizes >= 1 (or dict(pi=[...], vf=[...])), "
                         f"got {arch!r}")
    if "log_std_init" in kwargs and _number(-math.inf)(kwargs["log_std_init"]) is not None:
        raise ValueError(f"policy_kwargs: log_std_init must be a number, got {kwargs['log_std_init']!r}")


def section_for(data: dict, env_id: str, path: str | Path) -> str:
    """The section of a hyperparameter file (``data``, read from ``path``) that ``env_id`` trains with: its own,
    or the one its registry entry borrows (``TaskEntry.hyperparams``) when it has none; ValueError otherwise."""
    if env_id in data:
        return env_id
    from uwmanip_gym import registry

    borrowed = registry.task(env_id).hyperparams if env_id in registry.env_ids() else None
    if borrowed is None or borrowed not in data:
        raise ValueError(f"{path} has no hyperparameters for {env_id!r}"
                         + (f" nor for {borrowed!r}, whose it uses" if borrowed else "")
                         + f"; it has {sorted(map(str, data))}")
    return borrowed


def load_config(algo: str, env_id: str, path: str | Path | None = None) -> TrainConfig:
    """The hyperparameters of ``algo`` for ``env_id`` from ``path`` (default ``hyperparams/<algo>.yml``): its own
    section, or for a task whose registry entry names ``hyperparams``, that env id's section when it has none.

    Raises:
        ValueError: unknown algorithm, env id missing from the file, or keys that are not fields.
    """
    if algo not in CONFIG_TYPES:
        raise ValueError(f"algo must be one of {sorted(CONFIG_TYPES)}, got {algo!r}")
    path = Path(path) if path is not None else HYPERPARAMS_DIR / f"{algo}.yml"
    if not path.is_file():
        raise ValueError(f"no hyperparameter file {path}; the shipped ones are "
                         f"{sorted(p.name for p in HYPERPARAMS_DIR.glob('*.yml'))}")
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise ValueError(f"{path} is not readable YAML: {exc}") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path} must map env ids to hyperparameters, got {type(data).__name__}")
    section = section_for(data, env_id, path)
    if not isinstance(data[section], dict):
        raise ValueError(f"{path} [{section}] must be a mapping of hyperparameters, got {data[section]!r}")
    entry = dict(data[section])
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
    try:
        check_values(config)
    except ValueError as exc:
        raise ValueError(f"{path} [{env_id}]: {exc}") from None
    try:                                   # the stages' arguments are checked now, not when training starts
        config.training_reward()
        config.pipeline_specs()
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{path} [{env_id}]: {exc}") from None
    return config


def to_yaml(config: TrainConfig, env_id: str) -> str:
    """The config as an rl-zoo3 YAML entry (written next to a trained model)."""
    values = {f.name: getattr(config, f.name) for f in dataclasses.fields(config)}
    return yaml.safe_dump({env_id: values}, sort_keys=False)

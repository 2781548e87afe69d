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
KNOWN_WRAPPERS = (RESIDUAL_WRAPPER, FEATURES_WRAPPER)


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
            ``agents.residual.ResidualWrapper`` (kwargs controller, scale) and
            ``agents.features.ErrorFeaturesWrapper`` (no kwargs).
    """

    n_timesteps: int
    policy: str = "MlpPolicy"
    n_envs: int = 1
    normalize: bool | str = False
    policy_kwargs: str | None = None
    env_wrapper: Any = None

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
            name, kwargs = (spec, {}) if isinstance(spec, str) else next(iter(spec.items()))
            if name not in KNOWN_WRAPPERS:
                raise ValueError(f"unsupported env_wrapper {name!r}; known: {list(KNOWN_WRAPPERS)}")
            out[name] = dict(kwargs or {})
        return out

    def residual(self) -> dict[str, Any] | None:
        """The residual wrapper's arguments (controller, scale), or None."""
        return self.wrappers().get(RESIDUAL_WRAPPER)

    def error_features(self) -> bool:
        return FEATURES_WRAPPER in self.wrappers()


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


def _eval_dict(text: str, name: str) -> dict[str, Any]:
    """rl-zoo3 writes dicts as Python expressions ("dict(net_arch=[64, 64])"); allow only dict/list literals."""
    try:
        value = eval(text, {"__builtins__": {}}, {"dict": dict, "list": list, "True": True, "False": False})
    except Exception as exc:  # noqa: BLE001 - re-raised with the offending text
        raise ValueError(f"cannot parse {name}={text!r}: {exc}") from None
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
    return cls(**{k: _coerce(v, hints[k], k) for k, v in entry.items()})


def to_yaml(config: TrainConfig, env_id: str) -> str:
    """The config as an rl-zoo3 YAML entry (written next to a trained model)."""
    values = {f.name: getattr(config, f.name) for f in dataclasses.fields(config)}
    return yaml.safe_dump({env_id: values}, sort_keys=False)

"""The sweep spec: a YAML file validated into typed dataclasses, and the trials it expands to.

::

    name: quick                            # the sweep's name (results/sweeps/<name>/ by default)
    env_ids: [UWManip-Track-v0]
    disturbances:                          # evaluation conditions, each a profile name or a grid
      - paper
      - {grid: current, base: paper, field: current_speed, values: [0.0, 0.25, 0.5]}
      - {grid: sensor noise, base: paper, scale: [0, 1, 4], fields: [q_noise_std, qd_noise_std]}
    policies:
      - controller: TSMC+DOB               # evaluated as it is
      - pretrained: ppo-residual-tsmc+dob  # a shipped agent, on the env ids it was trained for
      - algo: ppo                          # trained, then evaluated
        timesteps: 20000
        residual: null                     # or a controller name: a residual agent
        hyperparams: {n_envs: 8}           # overrides of agents/hyperparams/<algo>[_residual].yml
        train_env_kwargs: {randomize: true}   # env arguments of its training and validation only
    train_seeds: [0, 1]
    eval_seeds: [7000, 7001, 7002]         # or {start: 7000, count: 30}
    env_kwargs: {randomize: true}          # optional: env arguments of every trial, training and evaluation
    cpus_per_trial: 1

Unknown keys are errors at every level, as in the hyperparameter files; so are unknown controllers, agents,
profiles, disturbance fields and hyperparameters (the overrides are merged into the default file and loaded
by :func:`agents.config.load_config` with the same checks). Everything is checked before Ray starts.

Bounds. A spec file is at most 1 MB, and at most 2,000,000 values and characters once its YAML aliases are
expanded (an alias bomb is refused before anything reads it), nested at most 32 levels; a seed list or
``{start, count}`` has at most 10,000 seeds (training seeds below 2**31); at most 10,000 disturbances,
10,000 policies, 10,000 trials and 1,000,000 evaluation episodes, 100,000 bootstrap resamples, 1024
``cpus_per_trial``; policy and grid names have at most 64 characters, the sweep's name 100 (they become
folder and file names). Error messages show a value shortened.

Trials. One per (policy, env id, disturbance, train seed); controllers and shipped agents have no train seed.
An agent trains under its trial's disturbance, which must then be a profile (``none``, ``paper``, ``rough``),
and is evaluated under it. With ``train_disturbance: PROFILE`` it trains once per (env id, train seed) under
that profile and is evaluated under every disturbance of the spec: how a robustness grid treats agents.
"""

from __future__ import annotations

import collections
import copy
import dataclasses
import json
import math
import re
import reprlib
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

__all__ = ["AgentSpec", "ControllerSpec", "DisturbancePoint", "PretrainedSpec", "SpecError", "SweepSpec",
           "TrialSpec", "load_spec"]

NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")
TOP_KEYS = {"name", "env_ids", "disturbances", "policies", "train_seeds", "eval_seeds", "validation_seeds",
            "cpus_per_trial", "bootstrap", "env_kwargs"}
GRID_KEYS = {"grid", "base", "field", "values", "scale", "fields"}
CONTROLLER_KEYS = {"controller", "name"}
PRETRAINED_KEYS = {"pretrained", "name"}
AGENT_KEYS = {"algo", "name", "timesteps", "residual", "hyperparams", "train_disturbance", "eval_every", "model",
              "train_env_kwargs"}
BOOTSTRAP_KEYS = {"resamples", "seed", "confidence"}
MODELS = ("best", "final")
# Bounds of a spec (docs/sweeps.md, "Bounds"): what a real sweep needs, many times over, and far below what would
# exhaust the memory or the time of the check itself.
MAX_SPEC_BYTES = 1_000_000             # a spec file
MAX_SPEC_EXPANDED = 2_000_000          # values + string characters with YAML aliases expanded
MAX_SPEC_DEPTH = 32                    # nesting (a deeper or self-referring spec is refused)
MAX_SEEDS = 10_000                     # per seed list
MAX_TRAIN_SEED = 2**31 - 1             # SB3 seeds numpy's legacy generator (< 2**32) with seed + 1000 per segment
MAX_ITEMS = 10_000                     # disturbances, policies, trials
MAX_EPISODES = 1_000_000               # evaluation episodes of the whole sweep
MAX_RESAMPLES = 100_000                # bootstrap resamples
MAX_CPUS = 1024                        # cpus_per_trial (a trial runs on one node; torch takes a 32-bit count)
MAX_LABEL = 64                         # policy and grid names, which become folder and file names
MAX_KEY = 200                          # a trial's folder name (file systems allow 255 bytes)


class SpecError(ValueError):
    """The spec is invalid; the message names the entry (e.g. ``policies[2].hyperparams``) and what is wrong."""


# ---- small checks ---------------------------------------------------------------------------------------------
_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxstring, _REPR.maxother, _REPR.maxlong = 3, 60, 60, 40
_REPR.maxlist = _REPR.maxtuple = _REPR.maxdict = _REPR.maxset = 8


def _show(value: Any, limit: int = 200) -> str:
    """A short repr of a value for an error message (a spec's value may be huge: the message stays a line)."""
    return _clip(_REPR.repr(value), limit)


def _clip(text: str, limit: int = 300) -> str:
    """text, cut to limit characters (an exception's message may quote a huge value)."""
    text = str(text)
    return text if len(text) <= limit else f"{text[:limit - 3]}..."


def _keys(where: str, entry: Any, allowed: set[str], required: tuple[str, ...] = ()) -> dict:
    if not isinstance(entry, Mapping):
        raise SpecError(f"{where} must be a mapping, got {_show(entry)}")
    unknown = sorted(set(entry) - allowed, key=str)
    if unknown:
        raise SpecError(f"{where}: unknown keys {_show(unknown)}; allowed: {sorted(allowed)}")
    missing = [k for k in required if k not in entry]
    if missing:
        raise SpecError(f"{where}: missing keys {missing}")
    return dict(entry)


def _int(where: str, value: Any, minimum: int, maximum: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise SpecError(f"{where} must be an integer >= {minimum}, got {_show(value)}")
    if value < minimum:
        raise SpecError(f"{where} must be >= {minimum}, got {_show(value)}")
    if maximum is not None and value > maximum:
        raise SpecError(f"{where} must be at most {maximum}, got {_show(value)}")
    return value


def _number(where: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise SpecError(f"{where} must be a finite number, got {_show(value)}")
    return float(value)


def _label(where: str, value: Any) -> str:
    """A name shown in the results, and part of folder and file names: short, printable."""
    if not isinstance(value, str) or not value.strip():
        raise SpecError(f"{where} must be a non-empty string, got {_show(value)}")
    if len(value) > MAX_LABEL:
        raise SpecError(f"{where} has {len(value)} characters; at most {MAX_LABEL} (it becomes part of folder "
                        f"and file names): {_show(value, 80)}")
    if not value.isprintable():
        raise SpecError(f"{where} must be printable (no newlines or control characters), got {_show(value)}")
    return value


def _seeds(where: str, value: Any, allow_empty: bool = False, maximum: int | None = None) -> tuple[int, ...]:
    """A list of distinct non-negative integers (at most ``maximum``), or {start: S, count: N}; at most
    MAX_SEEDS of them."""
    if isinstance(value, Mapping):
        entry = _keys(where, value, {"start", "count"}, ("start", "count"))
        start = _int(f"{where}.start", entry["start"], 0, maximum)
        count = _int(f"{where}.count", entry["count"], 1, MAX_SEEDS)
        if maximum is not None and start + count - 1 > maximum:
            raise SpecError(f"{where}: the last seed {start + count - 1} is above {maximum}")
        return tuple(range(start, start + count))
    if not isinstance(value, list):
        raise SpecError(f"{where} must be a list of non-negative integers or {{start: S, count: N}}, got "
                        f"{_show(value)}")
    if len(value) > MAX_SEEDS:
        raise SpecError(f"{where} has {len(value)} seeds; at most {MAX_SEEDS}")
    seeds = tuple(_int(f"{where}[{i}]", s, 0, maximum) for i, s in enumerate(value))
    if not seeds and not allow_empty:
        raise SpecError(f"{where} must not be empty")
    dup = _repeated(seeds)
    if dup:
        raise SpecError(f"{where} must be distinct; repeated: {_show(dup)}")
    return seeds


def _repeated(items) -> list:
    """The items that occur more than once, sorted (in linear time: a spec may list thousands)."""
    return sorted(k for k, n in collections.Counter(items).items() if n > 1)


def _profiles() -> dict:
    from uwmanip_gym import PROFILES

    return PROFILES


def _profile(where: str, value: Any) -> str:
    profiles = _profiles()
    if not isinstance(value, str) or value not in profiles:
        raise SpecError(f"{where} must be a disturbance profile, one of {sorted(profiles)}, got {_show(value)}")
    return value


def _safe(text: str) -> str:
    """A folder-name-safe version of a label."""
    return re.sub(r"[^A-Za-z0-9_.+=-]+", "_", text).strip("_")


def _fmt(x: float) -> str:
    return f"{x:g}"


# ---- disturbances ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class DisturbancePoint:
    """One evaluation condition.

    Attributes:
        label: its name in the results ("paper", "paper[current_speed=0.5]", "paper[sensor noise x4]").
        config: the DisturbanceConfig.
        profile: the profile name when the point is an unmodified profile (agents can train under it), else None.
        grid: the grid it belongs to (None for a plain profile).
        value: its coordinate on the grid (the field's value, or the scale factor).
    """

    label: str
    config: Any
    profile: str | None = None
    grid: str | None = None
    value: float | None = None

    def to_json(self) -> dict[str, Any]:
        return {"label": self.label, "fields": dataclasses.asdict(self.config), "profile": self.profile,
                "grid": self.grid, "value": self.value}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> "DisturbancePoint":
        from uwmanip_gym import DisturbanceConfig

        fields = {k: tuple(v) if isinstance(v, list) else v for k, v in data["fields"].items()}
        return cls(data["label"], DisturbanceConfig(**fields), data["profile"], data["grid"], data["value"])


def _disturbance_config(where: str, base, changes: dict):
    try:
        return dataclasses.replace(base, **changes)
    except (TypeError, ValueError) as exc:
        raise SpecError(f"{where}: {_clip(exc)}") from None


def _scaled(where: str, base, factor: float, chosen: list[str] | None):
    """The base profile with the magnitudes of the chosen fields (all without a list) scaled as
    ``DisturbanceConfig.scaled`` does, the other fields as in the base: only the chosen fields are scaled, so
    that a factor that would put an unlisted field out of its range is no error."""
    from uwmanip_gym import DisturbanceConfig

    try:
        if chosen is None:
            return base.scaled(factor)
        # a config with only the chosen fields of the base (the others at their defaults, which scale to
        # themselves or to 0), scaled; then its chosen fields on the base
        alone = DisturbanceConfig(**{f: getattr(base, f) for f in chosen}).scaled(factor)
    except (TypeError, ValueError) as exc:
        raise SpecError(f"{where}: {_clip(exc)}") from None
    return _disturbance_config(where, base, {f: getattr(alone, f) for f in chosen})


def _grid_list(where: str, value: Any, what: str, room: int) -> list:
    """A grid's values or scale: a non-empty list of at most ``room`` entries (the disturbances left)."""
    if not isinstance(value, list) or not value:
        raise SpecError(f"{where} must be a non-empty list of {what}, got {_show(value)}")
    if len(value) > room:
        raise SpecError(f"{where} has {len(value)} entries: more than the {MAX_ITEMS} disturbances a spec may have")
    return value


def _grid(where: str, entry: Any, room: int = MAX_ITEMS) -> list[DisturbancePoint]:
    from uwmanip_gym import DisturbanceConfig

    entry = _keys(where, entry, GRID_KEYS, ("grid",))
    grid = _label(f"{where}.grid", entry["grid"])
    base_name = _profile(f"{where}.base", entry.get("base", "paper"))
    base = _profiles()[base_name]
    names = [f.name for f in dataclasses.fields(DisturbanceConfig)]
    if ("field" in entry) == ("scale" in entry):
        raise SpecError(f"{where}: give either field + values (set one field to each value) or scale (+ fields: "
                        "scale the base profile's magnitudes), not both or neither")
    points = []
    if "field" in entry:
        if "fields" in entry:
            raise SpecError(f"{where}: fields goes with scale; with field, vary one field over values")
        name = entry["field"]
        if not isinstance(name, str) or name not in names:
            raise SpecError(f"{where}.field must be a DisturbanceConfig field, one of {names}, got {_show(name)}")
        if isinstance(getattr(base, name), tuple):
            raise SpecError(f"{where}.field {name!r} is a (low, high) pair; vary it with scale: [...] and "
                            f"fields: [{name}] instead")
        values = _grid_list(f"{where}.values", entry.get("values"), "numbers", room)
        for i, v in enumerate(values):
            x = _number(f"{where}.values[{i}]", v)
            config = _disturbance_config(f"{where}.values[{i}]", base, {name: x})
            points.append(DisturbancePoint(f"{base_name}[{grid}={_fmt(x)}]", config, None, grid, x))
    else:
        if "values" in entry:
            raise SpecError(f"{where}: values goes with field; with scale, the factors are the scale list")
        scales = _grid_list(f"{where}.scale", entry["scale"], "factors >= 0", room)
        chosen = entry.get("fields")
        if chosen is not None:
            if not isinstance(chosen, list) or not chosen or any(not isinstance(f, str) or f not in names
                                                                 for f in chosen):
                raise SpecError(f"{where}.fields must be a non-empty list of DisturbanceConfig fields ({names}), "
                                f"got {_show(chosen)}")
            chosen = list(dict.fromkeys(chosen))
        for i, k in enumerate(scales):
            k = _number(f"{where}.scale[{i}]", k)
            if k < 0:
                raise SpecError(f"{where}.scale[{i}] must be >= 0, got {k:g}")
            config = _scaled(f"{where}.scale[{i}]", base, k, chosen)
            points.append(DisturbancePoint(f"{base_name}[{grid} x{_fmt(k)}]", config, None, grid, k))
    return points


def _disturbances(value: Any) -> tuple[DisturbancePoint, ...]:
    if not isinstance(value, list) or not value:
        raise SpecError(f"disturbances must be a non-empty list of profile names and grids, got {_show(value)}")
    points: list[DisturbancePoint] = []
    for i, entry in enumerate(value):
        where = f"disturbances[{i}]"
        if len(points) >= MAX_ITEMS:
            raise SpecError(f"{where}: more than {MAX_ITEMS} disturbances")
        if isinstance(entry, str):
            name = _profile(where, entry)
            points.append(DisturbancePoint(name, _profiles()[name], name))
        else:
            points += _grid(where, entry, MAX_ITEMS - len(points))
    dup = _repeated(p.label for p in points)
    if dup:
        raise SpecError(f"disturbances: {_show(dup)} appear more than once")
    return tuple(points)


# ---- policies -------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ControllerSpec:
    """A controller of ``baselines.CONTROLLERS``, evaluated as it is."""

    controller: str
    name: str

    kind = "controller"


@dataclass(frozen=True)
class PretrainedSpec:
    """A shipped agent (``agents.PRETRAINED``), evaluated as it is on the env ids it was trained for."""

    pretrained: str
    name: str
    env_ids: tuple[str, ...]

    kind = "pretrained"


@dataclass(frozen=True)
class AgentSpec:
    """An SB3 agent trained in the trial, then evaluated.

    Attributes:
        algo: "ppo", "sac" or "td3".
        name: its label in the results (default: "ppo", or "ppo-residual-tsmc+dob" for a residual agent).
        timesteps: training steps (None: the config's n_timesteps).
        residual: the controller a residual agent acts on top of, or None.
        hyperparams: the overrides, as given.
        hyperparams_yaml: env id -> the merged rl-zoo3 YAML text the trial trains with.
        train_disturbance: a profile to train under (then every disturbance of the spec is evaluated), or None
            (train under the trial's own disturbance).
        eval_every: steps between validation evaluations (None: train's default, about ten per run).
        model: which model is evaluated at the end: "best" (on the validation seeds) or "final".
    """

    algo: str
    name: str
    timesteps: int | None
    residual: str | None
    hyperparams: dict[str, Any]
    hyperparams_yaml: dict[str, str] = field(repr=False, compare=False)
    train_disturbance: str | None = None
    eval_every: int | None = None
    model: str = "best"
    train_env_kwargs: dict[str, Any] = field(default_factory=dict)

    kind = "agent"


def _merged_yaml(where: str, algo: str, residual: str | None, env_id: str, overrides: dict[str, Any]) -> str:
    """The default hyperparameter file's entry for env_id with the overrides, as rl-zoo3 YAML (one env id)."""
    import yaml

    from agents.config import HYPERPARAMS_DIR, section_for

    base = HYPERPARAMS_DIR / f"{algo}{'_residual' if residual else ''}.yml"
    if not base.is_file():
        raise SpecError(f"{where}: no default hyperparameter file {base.name} for algo {algo!r}"
                        f"{' with a residual' if residual else ''}; shipped: "
                        f"{sorted(p.name for p in HYPERPARAMS_DIR.glob('*.yml'))}")
    data = yaml.safe_load(base.read_text()) or {}
    try:
        section = section_for(data, env_id, base.name)    # its own section, or the one its task borrows
    except ValueError as exc:
        raise SpecError(f"{where}: {exc}") from None
    entry = {**copy.deepcopy(data[section]), **copy.deepcopy(overrides)}
    try:
        return yaml.safe_dump({env_id: entry}, sort_keys=False)
    except yaml.YAMLError as exc:                  # a parsed mapping from Python may hold any object
        raise SpecError(f"{where} must hold YAML values: {_clip(exc)}") from None


def _env_kwargs(where: str, value: Any, env_ids) -> dict[str, Any]:
    """Env arguments of every trial: JSON values, no disturbance (the spec's disturbances set it), and every env
    id must accept them."""
    import gymnasium as gym

    if not isinstance(value, Mapping):
        raise SpecError(f"{where} must be a mapping of env arguments, got {_show(value)}")
    value = dict(value)
    if "disturbance" in value:
        raise SpecError(f"{where}: set the disturbance with disturbances:, not env_kwargs")
    try:
        json.dumps(value, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise SpecError(f"{where} must hold JSON values, got {_show(value)}: {_clip(exc)}") from None
    for env_id in env_ids:
        try:
            gym.make(env_id, **value).close()
        except (TypeError, ValueError) as exc:
            raise SpecError(f"{where} on {env_id}: {_clip(exc)}") from None
    return value


def _check_agent(where: str, agent: AgentSpec, env_ids, validation_seeds, profiles_used) -> None:
    """Everything train() would check, for every env id (plan_run creates nothing)."""
    from agents.train import plan_run

    with tempfile.TemporaryDirectory(prefix="uwmanip-sweep-check-") as tmp:
        for env_id in env_ids:
            path = Path(tmp) / f"{_safe(env_id)}.yml"
            path.write_text(agent.hyperparams_yaml[env_id])
            for profile in profiles_used:
                try:
                    plan_run(agent.algo, env_id, agent.timesteps, 0, agent.residual, path, runs_dir=tmp,
                             eval_every=agent.eval_every, eval_seeds=validation_seeds,
                             env_kwargs={**agent.train_env_kwargs, "disturbance": profile})
                except (TypeError, ValueError) as exc:      # TypeError: a hyperparameter of the wrong type
                    raise SpecError(f"{where} on {env_id}: "
                                    f"{_clip(str(exc).replace(str(path), 'hyperparams'))}") from None


def _policy(where: str, entry: Any, env_ids: tuple[str, ...]):
    if not isinstance(entry, Mapping):
        raise SpecError(f"{where} must be a mapping with one of controller, pretrained or algo, got "
                        f"{_show(entry)}")
    kinds = [k for k in ("controller", "pretrained", "algo") if k in entry]
    if len(kinds) != 1:
        raise SpecError(f"{where} must have exactly one of controller, pretrained or algo, got keys "
                        f"{_show(sorted(entry, key=str))}")
    kind = kinds[0]
    if kind == "controller":
        from baselines import CONTROLLERS

        entry = _keys(where, entry, CONTROLLER_KEYS)
        name = entry["controller"]
        if not isinstance(name, str) or name not in CONTROLLERS:      # (a list is unhashable: not a name)
            raise SpecError(f"{where}.controller must be one of {list(CONTROLLERS)}, got {_show(name)}")
        return ControllerSpec(name, _label(f"{where}.name", entry.get("name", name)))
    if kind == "pretrained":
        from agents.pretrained import PRETRAINED, display_name

        entry = _keys(where, entry, PRETRAINED_KEYS)
        algo = entry["pretrained"]
        on = tuple(e for e in env_ids if (e, algo) in PRETRAINED) if isinstance(algo, str) else ()
        if not on:
            raise SpecError(f"{where}.pretrained: no shipped agent {_show(algo)} for {list(env_ids)}; shipped: "
                            f"{sorted(PRETRAINED)}")
        return PretrainedSpec(algo, _label(f"{where}.name", entry.get("name", display_name(algo))), on)
    from agents.policy import ALGORITHMS
    from agents.train import algo_name

    entry = _keys(where, entry, AGENT_KEYS)
    algo = entry["algo"]
    if not isinstance(algo, str) or algo not in ALGORITHMS:
        raise SpecError(f"{where}.algo must be one of {sorted(ALGORITHMS)}, got {_show(algo)}")
    residual = entry.get("residual")
    if residual is not None:
        from baselines import CONTROLLERS

        if not isinstance(residual, str) or residual not in CONTROLLERS:
            raise SpecError(f"{where}.residual must be null or one of {list(CONTROLLERS)}, got {_show(residual)}")
    timesteps = entry.get("timesteps")
    timesteps = None if timesteps is None else _int(f"{where}.timesteps", timesteps, 1)
    eval_every = entry.get("eval_every")
    eval_every = None if eval_every is None else _int(f"{where}.eval_every", eval_every, 1)
    overrides = entry.get("hyperparams") or {}
    if not isinstance(overrides, Mapping):
        raise SpecError(f"{where}.hyperparams must be a mapping of hyperparameters, got {_show(overrides)}")
    overrides = dict(overrides)
    bad = [k for k in overrides if not isinstance(k, str)]
    if bad:
        raise SpecError(f"{where}.hyperparams: the keys must be hyperparameter names, got {_show(bad)}")
    model = entry.get("model", "best")
    if not isinstance(model, str) or model not in MODELS:
        raise SpecError(f"{where}.model must be one of {list(MODELS)}, got {_show(model)}")
    train_dist = entry.get("train_disturbance")
    train_dist = None if train_dist is None else _profile(f"{where}.train_disturbance", train_dist)
    yaml_text = {e: _merged_yaml(f"{where}.hyperparams", algo, residual, e, overrides) for e in env_ids}
    name = _label(f"{where}.name", entry.get("name", algo_name(algo, residual)))
    train_kwargs = _env_kwargs(f"{where}.train_env_kwargs", entry.get("train_env_kwargs") or {}, env_ids)
    return AgentSpec(algo, name, timesteps, residual, overrides, yaml_text, train_dist, eval_every, model,
                     train_kwargs)


# ---- trials ---------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class TrialSpec:
    """One trial: a policy on one env id, evaluated under one or more disturbances, for one train seed.

    Its numbers depend only on these fields (never on where or when it runs).
    """

    key: str
    policy: str
    kind: str
    env_id: str
    disturbances: tuple[DisturbancePoint, ...]
    train_seed: int | None
    eval_seeds: tuple[int, ...]
    cpus: int
    source: str                                   # controller name, shipped agent's algo, or the algo trained
    agent: dict[str, Any] | None = None           # the training arguments of an agent trial
    env_kwargs: dict[str, Any] = field(default_factory=dict)   # env arguments (training and evaluation)

    @property
    def disturbance(self) -> str:
        """The trial's disturbance coordinate: the point's label, or "train:<profile>" for an agent evaluated
        on every point."""
        if self.kind == "agent" and self.agent["train_disturbance"] is not None:
            return f"train:{self.agent['train_disturbance']}"
        return self.disturbances[0].label

    def to_config(self) -> dict[str, Any]:
        """A JSON-able dict (what Ray sends to the trial)."""
        return {"key": self.key, "policy": self.policy, "kind": self.kind, "env_id": self.env_id,
                "disturbances": [p.to_json() for p in self.disturbances], "train_seed": self.train_seed,
                "eval_seeds": list(self.eval_seeds), "cpus": self.cpus, "source": self.source,
                "agent": self.agent, **({"env_kwargs": dict(self.env_kwargs)} if self.env_kwargs else {})}

    @classmethod
    def from_config(cls, data: Mapping[str, Any]) -> "TrialSpec":
        return cls(data["key"], data["policy"], data["kind"], data["env_id"],
                   tuple(DisturbancePoint.from_json(p) for p in data["disturbances"]), data["train_seed"],
                   tuple(data["eval_seeds"]), int(data["cpus"]), data["source"], data["agent"],
                   dict(data.get("env_kwargs") or {}))


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep spec (see the module docstring); :meth:`trials` expands it."""

    name: str
    env_ids: tuple[str, ...]
    disturbances: tuple[DisturbancePoint, ...]
    policies: tuple[Any, ...]
    train_seeds: tuple[int, ...]
    eval_seeds: tuple[int, ...]
    validation_seeds: tuple[int, ...] | None = None
    cpus_per_trial: int = 1
    bootstrap_resamples: int = 2000
    bootstrap_seed: int = 0
    confidence: float = 0.95
    source: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)
    env_kwargs: dict[str, Any] = field(default_factory=dict)

    def trials(self) -> list[TrialSpec]:
        """Every trial, in a fixed order: env id, policy, disturbance, train seed."""
        from uwmanip_gym.registry import short_name

        out = []
        for env_id in self.env_ids:
            env = short_name(env_id)
            for pol in self.policies:
                if pol.kind == "pretrained" and env_id not in pol.env_ids:
                    continue
                if pol.kind != "agent":
                    for point in self.disturbances:
                        out.append(TrialSpec(_safe(f"{pol.name}__{env}__{point.label}"), pol.name, pol.kind, env_id,
                                             (point,), None, self.eval_seeds, self.cpus_per_trial,
                                             getattr(pol, "controller", None) or pol.pretrained,
                                             env_kwargs=dict(self.env_kwargs)))
                    continue
                groups = [(f"train-{pol.train_disturbance}", self.disturbances, pol.train_disturbance)] \
                    if pol.train_disturbance is not None else [(p.label, (p,), p.profile) for p in self.disturbances]
                for label, points, train_profile in groups:
                    for seed in self.train_seeds:
                        agent = {"algo": pol.algo, "residual": pol.residual, "timesteps": pol.timesteps,
                                 "hyperparams_yaml": pol.hyperparams_yaml[env_id], "eval_every": pol.eval_every,
                                 "validation_seeds": None if self.validation_seeds is None
                                 else list(self.validation_seeds), "train_disturbance": pol.train_disturbance,
                                 "train_profile": train_profile, "model": pol.model,
                                 **({"train_env_kwargs": dict(pol.train_env_kwargs)} if pol.train_env_kwargs
                                    else {})}
                        out.append(TrialSpec(_safe(f"{pol.name}__{env}__{label}__s{seed}"), pol.name, "agent",
                                             env_id, tuple(points), seed, self.eval_seeds, self.cpus_per_trial,
                                             pol.algo, agent, dict(self.env_kwargs)))
        return out

    def fingerprint(self) -> str:
        """What must not change between a sweep and its resume: the trials' configs, as canonical JSON."""
        return json.dumps([t.to_config() for t in self.trials()], sort_keys=True)


def _read_spec_file(spec: str | Path) -> Any:
    """The parsed YAML of a spec file of at most MAX_SPEC_BYTES."""
    import yaml

    path = Path(spec)
    if not path.is_file():
        raise SpecError(f"no spec file {_show(str(spec))}")
    with open(path, "rb") as f:
        raw = f.read(MAX_SPEC_BYTES + 1)           # never more than the bound, whatever the file claims
    if len(raw) > MAX_SPEC_BYTES:
        raise SpecError(f"{spec}: larger than {MAX_SPEC_BYTES} bytes; a sweep spec is a short YAML file")
    try:
        return yaml.safe_load(raw.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise SpecError(f"{spec}: not a UTF-8 text file ({exc.reason} at byte {exc.start})") from None
    except (yaml.YAMLError, ValueError) as exc:    # ValueError: e.g. an integer of more than 4300 digits
        raise SpecError(f"{spec}: not valid YAML: {_clip(exc, 1000)}") from None
    except RecursionError:
        raise SpecError(f"{spec}: nested too deeply (at most {MAX_SPEC_DEPTH} levels)") from None


def _check_size(data: Any) -> None:
    """Refuse a spec that is huge once its YAML aliases are expanded, or nested too deeply.

    YAML shares an aliased node (``*a``) rather than copying it, so a few hundred bytes of nested aliases (an
    alias bomb) parse quickly into a value of billions of entries that every repr, copy, dump or loop over it
    would expand. The walk counts each value (and each string's characters) as often as it is reached and
    stops at the bound, so it costs at most MAX_SPEC_EXPANDED steps; the depth bound also stops a value that
    contains itself (``&a [*a]``).
    """
    budget = MAX_SPEC_EXPANDED
    stack = [(data, 0)]
    while stack:
        value, depth = stack.pop()
        if depth > MAX_SPEC_DEPTH:
            raise SpecError(f"spec: nested more than {MAX_SPEC_DEPTH} levels deep (or a YAML alias refers to "
                            "its own anchor)")
        size = len(value) if isinstance(value, (str, bytes, Mapping, list, tuple)) else 0
        budget -= 1 + size
        if budget < 0:
            raise SpecError(f"spec: more than {MAX_SPEC_EXPANDED} values and characters once its YAML aliases "
                            "(*name) are expanded; a sweep spec is far smaller (an alias bomb?)")
        if isinstance(value, Mapping):
            for k, v in value.items():
                stack += ((k, depth + 1), (v, depth + 1))
        elif isinstance(value, (list, tuple)):
            stack.extend((v, depth + 1) for v in value)


def _counts(env_ids, policies, points, train_seeds) -> tuple[int, int]:
    """(trials, evaluation episodes per evaluation seed) of the spec, counted without expanding it."""
    trials = episodes = 0
    for env_id in env_ids:
        for pol in policies:
            if pol.kind == "pretrained" and env_id not in pol.env_ids:
                continue
            if pol.kind != "agent":
                n, per = len(points), 1
            elif pol.train_disturbance is not None:
                n, per = len(train_seeds), len(points)
            else:
                n, per = len(points) * len(train_seeds), 1
            trials += n
            episodes += n * per
    return trials, episodes


def load_spec(spec: str | Path | Mapping[str, Any]) -> SweepSpec:
    """Read and validate a spec (a YAML file's path or the parsed mapping).

    Raises:
        SpecError: what is wrong, naming the entry.
    """
    import uwmanip_gym

    data = _read_spec_file(spec) if isinstance(spec, (str, Path)) else spec
    _check_size(data)                              # before anything else reads, copies or prints it
    top = _keys("spec", data, TOP_KEYS, ("name", "env_ids", "disturbances", "policies", "eval_seeds"))
    name = top["name"]
    if not isinstance(name, str) or not NAME.fullmatch(name) or len(name) > 100:
        raise SpecError(f"name must be letters, digits, '_', '.' and '-' (a folder name), at most 100 "
                        f"characters, got {_show(name)}")
    env_ids = top["env_ids"]
    if not isinstance(env_ids, list) or not env_ids or any(e not in uwmanip_gym.ENV_IDS for e in env_ids) \
            or len(set(env_ids)) != len(env_ids):
        raise SpecError(f"env_ids must be a non-empty list of distinct ids from {list(uwmanip_gym.ENV_IDS)}, "
                        f"got {_show(env_ids)}")
    env_ids = tuple(env_ids)
    disturbances = _disturbances(top["disturbances"])
    if not isinstance(top["policies"], list) or not top["policies"]:
        raise SpecError(f"policies must be a non-empty list, got {_show(top['policies'])}")
    if len(top["policies"]) > MAX_ITEMS:
        raise SpecError(f"policies: {len(top['policies'])} entries; at most {MAX_ITEMS}")
    policies = tuple(_policy(f"policies[{i}]", p, env_ids) for i, p in enumerate(top["policies"]))
    dup = _repeated(p.name for p in policies)
    if dup:
        raise SpecError(f"policies: the names {_show(dup)} are used twice; give each entry a distinct name:")
    agents = [(i, p) for i, p in enumerate(policies) if p.kind == "agent"]
    train_seeds = _seeds("train_seeds", top.get("train_seeds", [0]), allow_empty=not agents,
                         maximum=MAX_TRAIN_SEED)
    if agents and not train_seeds:
        raise SpecError("train_seeds must not be empty when a policy is trained")
    eval_seeds = _seeds("eval_seeds", top["eval_seeds"])
    validation = top.get("validation_seeds")
    validation = None if validation is None else _seeds("validation_seeds", validation)
    n_trials, n_episodes = _counts(env_ids, policies, disturbances, train_seeds)
    if n_trials > MAX_ITEMS:
        raise SpecError(f"the spec has {n_trials} trials (policies x env ids x disturbances x train seeds); at "
                        f"most {MAX_ITEMS}")
    if n_episodes * len(eval_seeds) > MAX_EPISODES:
        raise SpecError(f"the spec has {n_episodes * len(eval_seeds)} evaluation episodes (trials x disturbances "
                        f"evaluated x eval_seeds); at most {MAX_EPISODES}")
    cpus = _int("cpus_per_trial", top.get("cpus_per_trial", 1), 1, MAX_CPUS)
    boot = _keys("bootstrap", top.get("bootstrap") or {}, BOOTSTRAP_KEYS)
    resamples = _int("bootstrap.resamples", boot.get("resamples", 2000), 100, MAX_RESAMPLES)
    boot_seed = _int("bootstrap.seed", boot.get("seed", 0), 0)
    confidence = _number("bootstrap.confidence", boot.get("confidence", 0.95))
    if not 0.0 < confidence < 1.0:
        raise SpecError(f"bootstrap.confidence must be strictly between 0 and 1, got {confidence:g}")
    for i, agent in agents:
        if agent.train_disturbance is None:
            bad = [p.label for p in disturbances if p.profile is None]
            if bad:
                raise SpecError(f"policies[{i}] ({agent.name}): an agent trains under its trial's disturbance, "
                                f"which must be a profile ({sorted(_profiles())}); {_show(bad)} are not. Set "
                                "train_disturbance: paper (say) to train once under a profile and evaluate under "
                                "every disturbance")
            used = sorted({p.profile for p in disturbances})
        else:
            used = [agent.train_disturbance]
        _check_agent(f"policies[{i}] ({agent.name})", agent, env_ids, validation, used)
        if agent.model == "best":
            from agents.train import VALIDATION_SEEDS

            picked_on = set(validation if validation is not None else VALIDATION_SEEDS)
            shared = sorted(picked_on & set(eval_seeds))
            if shared:
                raise SpecError(f"policies[{i}] ({agent.name}): eval_seeds {_show(shared)} are also validation "
                                "seeds, on which the best model is chosen; use evaluation seeds the model was not "
                                "selected on")
    env_kwargs = _env_kwargs("env_kwargs", top.get("env_kwargs") or {}, env_ids)
    spec = SweepSpec(name, env_ids, disturbances, policies, train_seeds, eval_seeds, validation, cpus, resamples,
                     boot_seed, confidence, source=copy.deepcopy(dict(data)), env_kwargs=env_kwargs)
    keys = [t.key for t in spec.trials()]
    dup = _repeated(keys)
    if dup:
        raise SpecError(f"trials {_show(dup)} have the same folder name; give the policies or grids distinct "
                        "names")
    long = [k for k in keys if len(k) > MAX_KEY]
    if long:
        raise SpecError(f"trial {_show(long[0], 80)}: its folder name has {len(long[0])} characters, at most "
                        f"{MAX_KEY}; shorten the policy or grid names")
    return spec

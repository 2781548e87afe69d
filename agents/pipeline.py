"""The registry of the agent's input stages and the pipeline's policy.json format.

``STAGES`` lists every stage class (agents/stage.py explains what a stage owns), in the order the observation
passes them: the residual controller (it acts on the env's observation), the feature map, the observer's estimate,
the previous low-pass action, the normalisation, the frame stack. A pipeline holds each at most once, in this
order. A new stage is a class in its own module and one entry here.

policy.json stores the pipeline under ``pipeline`` as a list of the stages' entries::

    "pipeline": [{"stage": "residual", "controller": "TSMC+DOB", "scale": 0.1},
                 {"stage": "features", "kind": "errors"},
                 {"stage": "normalize", "clip_obs": 10.0, "epsilon": 1e-08}]

and a stage with arrays keeps them in its file next to it (the normalisation's ``obs_rms.npz``). Agents saved
before (keys ``residual``, ``features``, ``observer``, ``action_filter``, ``clip_obs``, ``epsilon``,
``frame_stack``, ``normalized_obs``) load through :func:`legacy_specs`, which gives the same stages.
"""

from __future__ import annotations

import dataclasses
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from agents.action_filter import LowPass
from agents.features import FeatureMap, Features, check_positive
from agents.frame_stack import FrameStack, check_frames
from agents.normalization import Normalize
from agents.observer_input import ObserverInput
from agents.residual import Residual
from agents.stage import Pipeline, Stage

__all__ = ["LEGACY_KEYS", "STAGES", "build", "check_specs", "copy", "legacy_specs", "load", "save",
           "specs_from_config", "stage_files", "with_stage", "wrapper_names"]

# The registry: every stage, in the order the observation passes them.
STAGES: tuple[type[Stage], ...] = (Residual, Features, ObserverInput, LowPass, Normalize, FrameStack)

# policy.json's keys before the pipeline (what legacy_specs reads)
LEGACY_KEYS = ("residual", "features", "observer", "action_filter", "clip_obs", "epsilon", "frame_stack",
               "normalized_obs")

_BY_KEY = {cls.key: cls for cls in STAGES}


def wrapper_names() -> tuple[str, ...]:
    """The rl-zoo3 ``env_wrapper`` names the stages are configured by."""
    return tuple(name for cls in STAGES for name in cls.wrapper_names)


def stage_files() -> tuple[str, ...]:
    """The files stages keep their arrays in (in an agent folder)."""
    return tuple(cls.FILE for cls in STAGES if cls.FILE is not None)


# ---- specs: the stages' entries ---------------------------------------------------------------------------------
def check_specs(specs: Any) -> list[dict[str, Any]]:
    """policy.json's ``pipeline``, each entry checked by its stage (defaults filled in): a list of
    {"stage": key, ...}, each key of ``STAGES`` at most once and in its order; ValueError otherwise."""
    if not isinstance(specs, list):
        raise ValueError(f"pipeline must be a list of stages ({{\"stage\": name, ...}}), got {specs!r}")
    out = []
    for spec in specs:
        if not isinstance(spec, dict) or spec.get("stage") not in _BY_KEY:
            raise ValueError(f"pipeline: each stage must be {{\"stage\": one of {list(_BY_KEY)}, ...}}, got "
                             f"{spec!r}")
        try:
            out.append(_BY_KEY[spec["stage"]].check(spec))
        except (TypeError, ValueError) as err:
            raise ValueError(f"pipeline stage {spec['stage']!r}: {err}") from None
    order = [s["stage"] for s in out]
    canonical = [k for k in _BY_KEY if k in order]
    if order != canonical:
        raise ValueError(f"pipeline: the stages {order} must come once each, in the order {list(_BY_KEY)}")
    for key in order:
        for other, why in _BY_KEY[key].excludes.items():
            if other in order:
                raise ValueError(why)
    return out


def build(specs, env=None, arrays: dict[str, dict[str, np.ndarray]] | None = None,
          training: bool = False) -> Pipeline:
    """The pipeline of policy.json entries (checked); ``env`` is the env whose design data the stages use,
    ``arrays`` the arrays of each stage's file ({file name: {name: array}}); ``training``: the training wrapper's
    stages (the normalisation updates its statistics)."""
    stages = []
    for spec in check_specs(list(specs)):
        cls = _BY_KEY[spec["stage"]]
        stage = cls.from_json(spec, env, (arrays or {}).get(cls.FILE) if cls.FILE else None)
        stage.training = training
        stages.append(stage)
    return Pipeline(stages)


def copy(pipeline: Pipeline, env=None) -> Pipeline:
    """A new pipeline of the same stages as saved (settings and arrays as they are now, no row's state): what an
    agent acting with ``pipeline``'s stages holds (its ``to_json`` and files, built again)."""
    arrays = {name: {k: np.array(v, copy=True) for k, v in a.items()} for name, a in pipeline.files().items()}
    return build(pipeline.to_json(), env, arrays)


def with_stage(pipeline: Pipeline, stage: Stage) -> Pipeline:
    """The pipeline with ``stage`` in place of the stage of its key (or added in its place in the order)."""
    order = [cls.key for cls in STAGES]
    kept = [s for s in pipeline if s.key != stage.key] + [stage]
    return Pipeline(sorted(kept, key=lambda s: order.index(s.key)))


def specs_from_config(config) -> list[dict[str, Any]]:
    """The stages a training config (agents.config.TrainConfig) asks for, in the pipeline's order (checked)."""
    return check_specs([spec for cls in STAGES if (spec := cls.from_config(config)) is not None])


# ---- policy.json and the stages' files --------------------------------------------------------------------------
def load(specs, folder: str | Path, env=None) -> Pipeline:
    """The pipeline of policy.json's ``pipeline`` (checked), the stages' arrays read from their files in folder
    (without pickles); FileNotFoundError for a missing file, ValueError naming a bad one."""
    folder = Path(folder)
    stages = []
    for spec in check_specs(specs):
        cls = _BY_KEY[spec["stage"]]
        if cls.FILE is None:
            stages.append(cls.from_json(spec, env))
            continue
        path = folder / cls.FILE
        arrays = _read_arrays(path, spec["stage"])
        try:
            stages.append(cls.from_json(spec, env, arrays))
        except ValueError as err:
            raise ValueError(f"{path}: {err}") from None
    return Pipeline(stages)


def _read_arrays(path: Path, stage: str) -> dict[str, np.ndarray]:
    if not path.exists():
        raise FileNotFoundError(f"{path} is missing: the agent's {stage} stage keeps its arrays there"
                                + (" (the agent was trained on normalised observations)" if stage == "normalize"
                                   else ""))
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except (OSError, EOFError, ValueError, zipfile.BadZipFile) as err:
        raise ValueError(f"{path} is not a readable file of arrays ({err})") from None


def save(pipeline: Pipeline, folder: str | Path) -> list[dict[str, Any]]:
    """Write the stages' files into folder; policy.json's ``pipeline``."""
    for name, arrays in pipeline.files().items():
        np.savez(Path(folder) / name, **arrays)
    return pipeline.to_json()


# ---- the format before the pipeline -----------------------------------------------------------------------------
def legacy_specs(residual=None, features: Any = False, observer: dict | None = None,
                 action_filter: float | None = None, normalized: bool = False, clip_obs: float = 10.0,
                 epsilon: float = 1e-8, frame_stack: int = 1) -> list[dict[str, Any]]:
    """The stages of an agent saved before the pipeline (its policy.json keys, or AgentPolicy's arguments):
    ``residual`` [controller, scale] or None, ``features`` (false, true for the error features, a FeatureMap or
    its dict), ``observer`` {alpha, scale} or None, ``action_filter`` alpha or None, ``normalized`` (statistics
    present), ``frame_stack`` k; ValueError naming a bad value."""
    specs: list[dict[str, Any]] = []
    if residual is not None:
        if isinstance(residual, (str, bytes)) or not isinstance(residual, (list, tuple)) or len(residual) != 2:
            raise ValueError(f"residual must be null or [controller name, scale], got {residual!r}")
        specs.append(Residual.check({"controller": residual[0], "scale": residual[1]}))
    fm = features if isinstance(features, FeatureMap) else FeatureMap.from_json(features)
    if fm is not None:
        specs.append({"stage": "features", **({"kind": "errors"} if fm.kind == "errors" else dataclasses.asdict(fm))})
    if observer is not None:
        if not isinstance(observer, dict) or not set(observer) <= {"alpha", "scale"}:
            raise ValueError(f"observer must be null or {{alpha, scale}}, got {observer!r}")
        specs.append({"stage": "observer", **observer})
    if action_filter is not None:
        specs.append({"stage": "low_pass", "alpha": action_filter})
    clip_obs, epsilon = check_positive("clip_obs", clip_obs), check_positive("epsilon", epsilon)
    if normalized:
        specs.append({"stage": "normalize", "clip_obs": clip_obs, "epsilon": epsilon})
    if check_frames(frame_stack) > 1:
        specs.append({"stage": "frame_stack", "frames": frame_stack})
    return check_specs(specs)

"""Disturbances and model uncertainty: what makes an episode's true plant differ from the nominal model.

A :class:`DisturbanceConfig` describes the laws; :func:`draw_episode` turns one seed into one realisation. Every
random source has its own stream spawned from the episode's :class:`numpy.random.SeedSequence`:

====================  ==========================================================================================
stream                what it draws
====================  ==========================================================================================
``plant``             the true plant: link density (masses), Ca, Cd, Cf, linear damping, initial payload
``payload``           whether, when and by how much the payload changes during the episode
``current_mean``      the heading of the mean ocean current
``current``           the Gauss-Markov fluctuation of the current (counter-based, drawn inside the kernel)
``torque``            internal torque noise of the actuators (counter-based)
``sensor``            measurement noise on q and qd (counter-based)
``task``              the random start, goal or path of the randomised tasks (see tasks.py)
====================  ==========================================================================================

Every stream is keyed by one word of the seed sequence's state: the reset-time draws are the first uniforms of
a counter-based stream (splitmix64 of key and index), the in-episode signals its normals (see _env_kernel), and
the random tasks a numpy generator seeded with the ``task`` key. None of them ever sees an action, so two
policies run on one seed meet identical disturbances.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from uwmanip_gym.params import ArmParams

__all__ = ["DisturbanceConfig", "EpisodeDraw", "PROFILES", "draw_episode", "plant_changes", "resolve_disturbance",
           "sample_plant"]

STREAMS = ("plant", "payload", "current_mean", "task", "current", "torque", "sensor")


def _pair(name: str, value) -> tuple[float, float]:
    lo, hi = (float(v) for v in value)
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi:
        raise ValueError(f"DisturbanceConfig.{name} must be a finite (low, high) pair with low <= high, got {value}")
    return lo, hi


@dataclass(frozen=True)
class DisturbanceConfig:
    """Laws of the disturbances of an episode (SI units; 0 switches a source off).

    Attributes:
        current_speed: speed of the mean ocean current [m/s]; horizontal, with a heading uniform on [0, 2 pi).
        current_std: stationary standard deviation of each horizontal component of the fluctuation [m/s].
        current_vertical_std: stationary standard deviation of the vertical fluctuation [m/s].
        current_time_constant: correlation time of the first-order Gauss-Markov fluctuation [s].
        mass_uncertainty: relative half-width of the uniform draw of the link density (all link masses) [-].
        hydro_uncertainty: relative half-width of the independent uniform draws of Ca, Cd, Cf and the linear
            damping [-].
        payload_range: (low, high) of the uniform draw of the payload at the start, added to the nominal [kg].
        payload_change_probability: probability that the payload changes once during the episode [-].
        payload_change_window: (low, high) of the uniform draw of the time of that change [s].
        payload_change_mass: (low, high) of the uniform draw of the mass added at the change (negative drops) [kg].
        torque_noise_std: standard deviation of white actuator torque noise, held over a control period [N m].
        q_noise_std: standard deviation of the position measurement noise [rad].
        qd_noise_std: standard deviation of the velocity measurement noise [rad/s].
    """

    current_speed: float = 0.0
    current_std: float = 0.0
    current_vertical_std: float = 0.0
    current_time_constant: float = 5.0
    mass_uncertainty: float = 0.0
    hydro_uncertainty: float = 0.0
    payload_range: tuple[float, float] = (0.0, 0.0)
    payload_change_probability: float = 0.0
    payload_change_window: tuple[float, float] = (0.0, 0.0)
    payload_change_mass: tuple[float, float] = (0.0, 0.0)
    torque_noise_std: float = 0.0
    q_noise_std: float = 0.0
    qd_noise_std: float = 0.0

    def __post_init__(self) -> None:
        for name in ("payload_range", "payload_change_window", "payload_change_mass"):
            object.__setattr__(self, name, _pair(name, getattr(self, name)))
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, tuple):
                continue
            if not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise ValueError(f"DisturbanceConfig.{f.name} must be a finite number >= 0, got {v!r}")
        if self.current_time_constant <= 0:
            raise ValueError(f"current_time_constant must be > 0, got {self.current_time_constant}")
        if self.mass_uncertainty >= 1 or self.hydro_uncertainty >= 1:
            raise ValueError("mass_uncertainty and hydro_uncertainty are relative half-widths and must be < 1")
        if self.payload_change_probability > 1:
            raise ValueError(f"payload_change_probability must be in [0, 1], got {self.payload_change_probability}")
        if self.payload_range[0] < 0:
            raise ValueError(f"payload_range must be >= 0, got {self.payload_range}")

    def scaled(self, factor: float) -> "DisturbanceConfig":
        """The same laws with every magnitude (speeds, stds, uncertainties, payloads) multiplied by factor."""
        if not (math.isfinite(factor) and factor >= 0):
            raise ValueError(f"factor must be a finite number >= 0, got {factor}")
        keep = {"current_time_constant", "payload_change_probability", "payload_change_window"}
        changes = {}
        for f in dataclasses.fields(self):
            if f.name in keep:
                continue
            v = getattr(self, f.name)
            changes[f.name] = tuple(factor * x for x in v) if isinstance(v, tuple) else factor * v
        changes["mass_uncertainty"] = min(changes["mass_uncertainty"], 0.95)
        changes["hydro_uncertainty"] = min(changes["hydro_uncertainty"], 0.95)
        return dataclasses.replace(self, **changes)


PROFILES: dict[str, DisturbanceConfig] = {
    "none": DisturbanceConfig(),
    # The paper's conditions, made explicit: a moderate current, model errors, a payload picked up during
    # the task, actuator noise and sensor noise (the paper lists these but gives no magnitudes).
    "paper": DisturbanceConfig(
        current_speed=0.25, current_std=0.1, current_vertical_std=0.03, current_time_constant=5.0,
        mass_uncertainty=0.1, hydro_uncertainty=0.25, payload_range=(0.0, 0.3),
        payload_change_probability=1.0, payload_change_window=(1.0, 4.0), payload_change_mass=(0.2, 0.5),
        torque_noise_std=0.3, q_noise_std=5e-4, qd_noise_std=0.01),
    "rough": DisturbanceConfig(
        current_speed=0.6, current_std=0.2, current_vertical_std=0.08, current_time_constant=3.0,
        mass_uncertainty=0.25, hydro_uncertainty=0.5, payload_range=(0.0, 0.6),
        payload_change_probability=1.0, payload_change_window=(0.5, 4.0), payload_change_mass=(0.4, 1.0),
        torque_noise_std=1.0, q_noise_std=2e-3, qd_noise_std=0.05),
}


def resolve_disturbance(disturbance) -> DisturbanceConfig:
    """A profile name or a DisturbanceConfig -> DisturbanceConfig (ValueError for anything else)."""
    if isinstance(disturbance, DisturbanceConfig):
        return disturbance
    if isinstance(disturbance, str) and disturbance in PROFILES:
        return PROFILES[disturbance]
    raise ValueError(f"disturbance must be one of {sorted(PROFILES)} or a DisturbanceConfig, got {disturbance!r}")


PLANT_DRAWS = 6      # uniforms per plant draw: density, Ca, Cd, Cf, linear damping, payload


def plant_changes(params: ArmParams, config: DisturbanceConfig, u) -> dict[str, float]:
    """The true plant's values of the uncertain ArmParams fields, from PLANT_DRAWS uniforms on [0, 1)."""
    u = np.asarray(u, dtype=float)
    if u.shape != (PLANT_DRAWS,):
        raise ValueError(f"plant_changes needs {PLANT_DRAWS} uniforms, got shape {u.shape}")

    def scale(delta: float, x: float) -> float:
        return 1.0 + delta * (2.0 * x - 1.0)

    mu, hy = config.mass_uncertainty, config.hydro_uncertainty
    lo, hi = config.payload_range
    return {
        "density": params.density * scale(mu, u[0]),
        "added_mass_coefficient": params.added_mass_coefficient * scale(hy, u[1]),
        "drag_coefficient": params.drag_coefficient * scale(hy, u[2]),
        "skin_friction_coefficient": params.skin_friction_coefficient * scale(hy, u[3]),
        "linear_damping": params.linear_damping * scale(hy, u[4]),
        "payload_mass": params.payload_mass + lo + (hi - lo) * float(u[5]),
    }


def sample_plant(params: ArmParams, config: DisturbanceConfig, rng: np.random.Generator) -> ArmParams:
    """Draw a true plant around the nominal params (the geometry is known exactly): each uncertain factor
    uniform in [1 - delta, 1 + delta], the payload uniform in ``payload_range``."""
    return dataclasses.replace(params, **plant_changes(params, config, rng.random(PLANT_DRAWS)))


@dataclass(frozen=True)
class EpisodeDraw:
    """One realisation of the exogenous randomness of an episode."""

    plant_changes: dict[str, float]   # the true plant at the start: ArmParams fields that differ from nominal
    payload_after_event: float        # payload from event_step on [kg] (== the start's if there is no event)
    event_step: int                   # control step from which the payload changes
    mean_current: np.ndarray          # mean water velocity, world frame [m/s]
    keys: np.ndarray                  # uint64 keys of the counter-based streams (current, torque, sensor)
    task_key: int                     # key of the task's own stream

    def plant(self, params: ArmParams, after_event: bool = False) -> ArmParams:
        """The true plant as ArmParams (built on demand; the env's kernels use coefficients directly)."""
        changes = dict(self.plant_changes)
        if after_event:
            changes["payload_mass"] = self.payload_after_event
        return dataclasses.replace(params, **changes)

    def task_rng(self) -> np.random.Generator:
        """A generator on the task's stream (for the randomised tasks)."""
        return np.random.default_rng(self.task_key)


def draw_episode(params: ArmParams, config: DisturbanceConfig, dt: float, seed_seq: np.random.SeedSequence,
                 ) -> EpisodeDraw:
    """Draw everything exogenous about one episode from its seed sequence (see the module docstring).

    Each stream's key is one word of ``seed_seq.generate_state``; the reset-time draws are the first uniforms of
    the counter-based streams of their keys (cheap: an autoresetting batch of thousands of arms resets often)."""
    from uwmanip_gym._env_kernel import counter_uniforms

    key = dict(zip(STREAMS, seed_seq.generate_state(len(STREAMS), np.uint64)))
    changes = plant_changes(params, config, counter_uniforms(key["plant"], PLANT_DRAWS))
    u_happens, u_time, u_mass = counter_uniforms(key["payload"], 3)
    added = config.payload_change_mass[0] + (config.payload_change_mass[1] - config.payload_change_mass[0]) * u_mass
    if u_happens < config.payload_change_probability and added != 0.0:
        t_event = config.payload_change_window[0] + (
            config.payload_change_window[1] - config.payload_change_window[0]) * u_time
        payload_after = max(0.0, changes["payload_mass"] + added)
        event_step = int(math.ceil(t_event / dt - 1e-9))
    else:
        payload_after = changes["payload_mass"]
        event_step = np.iinfo(np.int32).max
    heading = 2.0 * math.pi * counter_uniforms(key["current_mean"], 1)[0]
    mean = config.current_speed * np.array([math.cos(heading), math.sin(heading), 0.0])
    keys = np.array([key["current"], key["torque"], key["sensor"]], dtype=np.uint64)
    return EpisodeDraw(changes, payload_after, event_step, mean, keys, int(key["task"]))

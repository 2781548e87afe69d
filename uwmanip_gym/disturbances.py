"""Disturbances and model uncertainty: what makes an episode's true plant differ from the nominal model.

A :class:`DisturbanceConfig` describes the laws; :func:`draw_episode` turns one seed into one realisation. Every
random source has its own named stream (the table is :data:`uwmanip_gym.streams.STREAMS`: ``plant``, ``payload``,
``current_mean``, ``task`` drawn at reset, ``current``, ``torque``, ``sensor`` inside the kernel), whose key comes
from the episode's :class:`numpy.random.SeedSequence` and the stream's name alone (:class:`~uwmanip_gym.streams.
StreamKeys`): the reset-time draws are the first uniforms of a counter-based stream, the in-episode signals its
normals (see _env_kernel), and the random tasks a numpy generator seeded with the ``task`` key. None of them ever
sees an action, so two policies run on one seed meet identical disturbances.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from uwmanip_gym import portable as pm
from uwmanip_gym.params import ArmParams
from uwmanip_gym.streams import StreamKeys, counter_uniforms
from uwmanip_gym.validation import check_flag, check_real, check_reals

__all__ = ["DisturbanceConfig", "EpisodeDraw", "PROFILES", "check_plant_range", "draw_episode", "draw_exogenous",
           "friction_changes",
           "plant_changes", "resolve_disturbance", "sample_plant"]

# Admissible ranges (SI units): (low, high, high excluded). They keep every signal finite and the observation
# inside its space (sensor noise; see docs/disturbances.md, "Ranges").
BOUNDS: dict[str, tuple[float, float, bool]] = {
    "current_speed": (0.0, 10.0, False),
    "current_std": (0.0, 10.0, False),
    "current_vertical_std": (0.0, 10.0, False),
    "current_time_constant": (0.0, 1e6, False),          # and > 0, checked below
    "mass_uncertainty": (0.0, 1.0, True),
    "hydro_uncertainty": (0.0, 1.0, True),
    "payload_range": (0.0, 1e3, False),
    "payload_change_probability": (0.0, 1.0, False),
    "payload_change_window": (0.0, 1e4, False),
    "payload_change_mass": (-1e3, 1e3, False),
    "torque_noise_std": (0.0, 1e4, False),
    "q_noise_std": (0.0, 1.0, False),
    "qd_noise_std": (0.0, 100.0, False),
    # the ocean physics (docs/model.md, section 12); each is off at its default
    "friction_uncertainty": (0.0, 1.0, True),
    "joint_coulomb_friction": (0.0, 1e4, False),
    "joint_viscous_friction": (0.0, 1e4, False),
    "payload_density": (0.0, 1e5, False),
    "lift_coefficient": (0.0, 2.0, False),
    "strouhal_number": (0.0, 1.0, False),                # and > 0
    "wave_height": (0.0, 30.0, False),
    "wave_period": (1.0, 30.0, False),
    "wave_peak_enhancement": (1.0, 10.0, False),
    "wave_depth": (0.0, 1e4, False),                     # and > 0
}
PAIRS = ("payload_range", "payload_change_window", "payload_change_mass")
PER_JOINT = ("joint_coulomb_friction", "joint_viscous_friction")     # one value per joint (3 on the paper's arm)
MAX_JOINTS = 8
FLAGS = ("finite_length_drag",)
OPEN_BELOW = ("current_time_constant", "strouhal_number", "wave_depth")


def _per_joint(name: str, value) -> tuple[float, ...]:
    lo, hi, _ = BOUNDS[name]
    size = len(value) if isinstance(value, (tuple, list, np.ndarray)) else 3
    if not 1 <= size <= MAX_JOINTS:
        raise ValueError(f"DisturbanceConfig.{name} needs one value per joint (1 to {MAX_JOINTS}), got {value!r}")
    return check_reals(f"DisturbanceConfig.{name}", value, size, lo, hi)


def _pair(name: str, value) -> tuple[float, float]:
    lo_bound, hi_bound, _ = BOUNDS[name]
    lo, hi = check_reals(f"DisturbanceConfig.{name}", value, 2, lo_bound, hi_bound)
    if lo > hi:
        raise ValueError(f"DisturbanceConfig.{name} must be a (low, high) pair with low <= high, got {value!r}")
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
        friction_uncertainty: relative half-width of the independent uniform draws of each joint's Coulomb and
            viscous friction [-].
        joint_coulomb_friction: Coulomb friction of the true plant's joints beyond the nominal (seals and gears
            that the design data leave out), one value per joint (all zeros: none, for any arm) [N m].
        joint_viscous_friction: the same for viscous friction [N m s/rad].
        payload_density: density of the drawn payloads (the initial one and the one picked up) [kg/m^3]: their
            volume mass / density makes them lighter in water; 0: no volume (a point mass, as in the paper).
        lift_coefficient: amplitude C_L of the vortex-induced lift per strip, 0.5 rho C_L D |v_n|^2 [-].
        strouhal_number: St of the vortex shedding, frequency St |v_n| / D [-].
        wave_height: significant wave height H_s of a JONSWAP sea [m].
        wave_period: its peak period T_p [s].
        wave_peak_enhancement: its peak enhancement gamma (1: Pierson-Moskowitz) [-].
        wave_depth: depth of the shoulder below the mean sea surface [m].
        finite_length_drag: the true plant's links have the drag of finite cylinders with a free end
            (:func:`uwmanip_gym.model.finite_length_drag_factors`) instead of the nominal 2-D value.

    Every field is a real number, or a pair or triple of them (numpy scalars accepted, bools not: TypeError),
    within its range in :data:`BOUNDS` (ValueError outside it), but ``finite_length_drag``, a bool.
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
    friction_uncertainty: float = 0.0
    joint_coulomb_friction: tuple[float, ...] = (0.0, 0.0, 0.0)
    joint_viscous_friction: tuple[float, ...] = (0.0, 0.0, 0.0)
    payload_density: float = 0.0
    lift_coefficient: float = 0.0
    strouhal_number: float = 0.2
    wave_height: float = 0.0
    wave_period: float = 8.0
    wave_peak_enhancement: float = 3.3
    wave_depth: float = 10.0
    finite_length_drag: bool = False

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            name, value = f"DisturbanceConfig.{f.name}", getattr(self, f.name)
            if f.name in FLAGS:
                checked = check_flag(name, value)
            elif f.name in PAIRS:
                checked = _pair(f.name, value)
            elif f.name in PER_JOINT:
                checked = _per_joint(f.name, value)
            else:
                lo, hi, hi_open = BOUNDS[f.name]
                checked = check_real(name, value, lo, hi, hi_open=hi_open, lo_open=f.name in OPEN_BELOW)
            object.__setattr__(self, f.name, checked)

    def scaled(self, factor: float) -> "DisturbanceConfig":
        """The same laws with every magnitude (speeds, stds, uncertainties, payloads, frictions, lift, wave
        height) multiplied by factor; factor 0 also switches ``finite_length_drag`` off (the undisturbed plant)."""
        factor = check_real("factor", factor, 0.0)
        keep = {"current_time_constant", "payload_change_probability", "payload_change_window", "payload_density",
                "strouhal_number", "wave_period", "wave_peak_enhancement", "wave_depth", "finite_length_drag"}
        changes = {}
        for f in dataclasses.fields(self):
            if f.name in keep:
                continue
            v = getattr(self, f.name)
            changes[f.name] = tuple(factor * x for x in v) if isinstance(v, tuple) else factor * v
        for name in ("mass_uncertainty", "hydro_uncertainty", "friction_uncertainty"):
            changes[name] = min(changes[name], 0.95)
        for name in ("lift_coefficient", "wave_height"):
            changes[name] = min(changes[name], BOUNDS[name][1])
        changes["finite_length_drag"] = self.finite_length_drag and factor > 0.0
        return dataclasses.replace(self, **changes)


PROFILES: dict[str, DisturbanceConfig] = {
    "none": DisturbanceConfig(),
    # The paper's conditions, made explicit: a moderate current, model errors, a payload picked up during
    # the task, actuator noise and sensor noise (the paper lists these but gives no magnitudes).
    "paper": DisturbanceConfig(
        current_speed=0.25, current_std=0.1, current_vertical_std=0.03, current_time_constant=5.0,
        mass_uncertainty=0.1, hydro_uncertainty=0.25, payload_range=(0.0, 0.3),
        payload_change_probability=1.0, payload_change_window=(1.0, 4.0), payload_change_mass=(0.2, 0.5),
        torque_noise_std=0.3, q_noise_std=5e-4, qd_noise_std=0.01, friction_uncertainty=0.25),
    "rough": DisturbanceConfig(
        current_speed=0.6, current_std=0.2, current_vertical_std=0.08, current_time_constant=3.0,
        mass_uncertainty=0.25, hydro_uncertainty=0.5, payload_range=(0.0, 0.6),
        payload_change_probability=1.0, payload_change_window=(0.5, 4.0), payload_change_mass=(0.4, 1.0),
        torque_noise_std=1.0, q_noise_std=2e-3, qd_noise_std=0.05, friction_uncertainty=0.5),
    # "paper" plus the physics a marine engineer expects (docs/model.md, section 12): seal and gear friction that
    # the nominal model leaves out, rocks as payloads, vortex-induced lift, a moderate sea at 10 m, and links
    # with the drag of finite cylinders.
    "ocean": DisturbanceConfig(
        current_speed=0.25, current_std=0.1, current_vertical_std=0.03, current_time_constant=5.0,
        mass_uncertainty=0.1, hydro_uncertainty=0.25, payload_range=(0.0, 0.3),
        payload_change_probability=1.0, payload_change_window=(1.0, 4.0), payload_change_mass=(0.2, 0.5),
        torque_noise_std=0.3, q_noise_std=5e-4, qd_noise_std=0.01, friction_uncertainty=0.3,
        joint_coulomb_friction=(0.5, 1.0, 0.25), joint_viscous_friction=(0.1, 0.2, 0.05), payload_density=2600.0,
        lift_coefficient=0.3, strouhal_number=0.2, wave_height=1.0, wave_period=6.0, wave_peak_enhancement=3.3,
        wave_depth=10.0, finite_length_drag=True),
}


def resolve_disturbance(disturbance) -> DisturbanceConfig:
    """A profile name or a DisturbanceConfig -> DisturbanceConfig (ValueError for an unknown name, TypeError for
    anything else)."""
    if isinstance(disturbance, DisturbanceConfig):
        return disturbance
    if isinstance(disturbance, str):
        if disturbance in PROFILES:
            return PROFILES[disturbance]
        raise ValueError(f"disturbance must be one of {sorted(PROFILES)} or a DisturbanceConfig, got {disturbance!r}")
    raise TypeError(f"disturbance must be one of {sorted(PROFILES)} or a DisturbanceConfig, got "
                    f"{disturbance!r} ({type(disturbance).__name__})")


PLANT_DRAWS = 6      # uniforms per plant draw: density, Ca, Cd, Cf, linear damping, payload
FRICTION_DRAWS = 6   # uniforms per friction draw (stream "friction"): Coulomb, viscous of each joint


def _scale(delta: float, x: float) -> float:
    return 1.0 + delta * (2.0 * x - 1.0)


def plant_changes(params: ArmParams, config: DisturbanceConfig, u) -> dict[str, float]:
    """The true plant's values of the uncertain ArmParams fields, from PLANT_DRAWS uniforms on [0, 1) (and, with
    ``finite_length_drag`` or a ``payload_density``, its drag factors and payload volume)."""
    u = np.asarray(u, dtype=float)
    if u.shape != (PLANT_DRAWS,):
        raise ValueError(f"plant_changes needs {PLANT_DRAWS} uniforms, got shape {u.shape}")
    mu, hy = config.mass_uncertainty, config.hydro_uncertainty
    lo, hi = config.payload_range
    extra_payload = lo + (hi - lo) * float(u[5])
    changes = {
        "density": params.density * _scale(mu, u[0]),
        "added_mass_coefficient": params.added_mass_coefficient * _scale(hy, u[1]),
        "drag_coefficient": params.drag_coefficient * _scale(hy, u[2]),
        "skin_friction_coefficient": params.skin_friction_coefficient * _scale(hy, u[3]),
        "linear_damping": params.linear_damping * _scale(hy, u[4]),
        "payload_mass": params.payload_mass + lo + (hi - lo) * float(u[5]),
    }
    if config.payload_density > 0.0:
        changes["payload_volume"] = params.payload_volume + extra_payload / config.payload_density
    if config.finite_length_drag:
        from uwmanip_gym.model import finite_length_drag_factors

        changes["drag_factors"] = finite_length_drag_factors(params)
    return changes


def check_joint_count(config: DisturbanceConfig, n: int, robot: str) -> None:
    """ValueError unless the per-joint fields of ``config`` have n values (or are all zero: no extra friction)."""
    for name in PER_JOINT:
        value = getattr(config, name)
        if len(value) != n and any(value):
            raise ValueError(f"DisturbanceConfig.{name} has {len(value)} values, but {robot} has {n} joints: give "
                             f"one per joint")


def has_plant_friction(params: ArmParams, config: DisturbanceConfig) -> bool:
    """Whether the true plants of ``config`` around ``params`` have joint friction."""
    return params.has_friction or any(config.joint_coulomb_friction) or any(config.joint_viscous_friction)


def friction_changes(params: ArmParams, config: DisturbanceConfig, u) -> dict[str, tuple[float, float, float]]:
    """The true plant's joint friction from FRICTION_DRAWS uniforms: the nominal plus the config's unmodelled
    friction, each times an independent uniform factor in [1 - delta, 1 + delta] (as the masses are drawn)."""
    u = np.asarray(u, dtype=float)
    if u.shape != (FRICTION_DRAWS,):
        raise ValueError(f"friction_changes needs {FRICTION_DRAWS} uniforms, got shape {u.shape}")
    check_joint_count(config, 3, "the paper's arm")
    d = config.friction_uncertainty
    coulomb = tuple((params.coulomb_friction[i] + config.joint_coulomb_friction[i]) * _scale(d, u[i])
                    for i in range(3))
    viscous = tuple((params.viscous_friction[i] + config.joint_viscous_friction[i]) * _scale(d, u[3 + i])
                    for i in range(3))
    return {"coulomb_friction": coulomb, "viscous_friction": viscous}


def sample_plant(params: ArmParams, config: DisturbanceConfig, rng: np.random.Generator) -> ArmParams:
    """Draw a true plant around the nominal params (the geometry is known exactly): each uncertain factor
    uniform in [1 - delta, 1 + delta], the payload uniform in ``payload_range``, the joint friction around the
    nominal plus the config's unmodelled friction."""
    changes = plant_changes(params, config, rng.random(PLANT_DRAWS))
    if has_plant_friction(params, config):
        changes.update(friction_changes(params, config, rng.random(FRICTION_DRAWS)))
    return dataclasses.replace(params, **changes)


def _after_event(config: DisturbanceConfig, changes: dict, added: float) -> dict[str, float]:
    """The payload (and its volume) after adding ``added`` kg at the event (never below zero)."""
    after = {"payload_mass": max(0.0, changes["payload_mass"] + added)}
    if config.payload_density > 0.0:
        after["payload_volume"] = max(0.0, changes["payload_volume"] + added / config.payload_density)
    return after


def check_plant_range(params: ArmParams, config: DisturbanceConfig) -> None:
    """Raise ValueError if some true plant that ``config`` can draw around ``params`` leaves ArmParams' ranges.

    The draws are monotone in their uniforms, so the two corners (all 0, all 1) and the largest payload after the
    event bound every plant; checked once when an env is made, so that no episode fails when it is drawn.
    """
    check_joint_count(config, 3, "the paper's arm")
    corners = []
    for u in (0.0, 1.0 - 2.0 ** -53):
        changes = plant_changes(params, config, np.full(PLANT_DRAWS, u))
        if has_plant_friction(params, config):
            changes.update(friction_changes(params, config, np.full(FRICTION_DRAWS, u)))
        corners.append(changes)
    top = {**corners[1], **_after_event(config, corners[1], max(0.0, config.payload_change_mass[1]))}
    try:
        for changes in corners + [top]:
            dataclasses.replace(params, **changes)
    except ValueError as e:
        raise ValueError(f"the disturbance {config} draws true plants outside ArmParams' ranges around the nominal "
                         f"params: {e}") from None


@dataclass(frozen=True)
class EpisodeDraw:
    """One realisation of the exogenous randomness of an episode."""

    plant_changes: dict[str, float]   # the true plant at the start: ArmParams fields that differ from nominal
    payload_after_event: float        # payload from event_step on [kg] (== the start's if there is no event)
    event_step: int                   # control step from which the payload changes
    mean_current: np.ndarray          # mean water velocity, world frame [m/s]
    keys: StreamKeys                  # the keys of the episode's streams, by name
    after_event: dict[str, float]     # the ArmParams fields that change at the event (payload, its volume)

    def plant(self, params: ArmParams, after_event: bool = False) -> ArmParams:
        """The true plant as ArmParams (built on demand; the env's kernels use coefficients directly)."""
        changes = dict(self.plant_changes)
        if after_event:
            changes.update(self.after_event)
        return dataclasses.replace(params, **changes)

    def task_rng(self) -> np.random.Generator:
        """A generator on the task's stream (for the randomised tasks)."""
        return np.random.default_rng(int(self.keys["task"]))


def draw_episode(params: ArmParams, config: DisturbanceConfig, dt: float, seed_seq: np.random.SeedSequence,
                 ) -> EpisodeDraw:
    """Draw everything exogenous about one episode from its seed sequence (see the module docstring).

    The reset-time draws are the first uniforms of the counter-based streams of their keys (cheap: an
    autoresetting batch of thousands of arms resets often)."""
    keys = StreamKeys(seed_seq)
    changes = plant_changes(params, config, counter_uniforms(keys["plant"], PLANT_DRAWS))
    if has_plant_friction(params, config):
        changes.update(friction_changes(params, config, counter_uniforms(keys["friction"], FRICTION_DRAWS)))
    return draw_exogenous(config, dt, keys, changes)


def draw_exogenous(config: DisturbanceConfig, dt: float, keys: StreamKeys, changes: dict) -> EpisodeDraw:
    """The draws of an episode that do not depend on the robot: the payload event (from the true plant's
    ``changes``, which hold its payload) and the mean current; :func:`draw_episode` and the arm env's draw
    (:func:`uwmanip_gym.arm_episode.draw_arm_episode`) share it."""
    u_happens, u_time, u_mass = counter_uniforms(keys["payload"], 3)
    added = config.payload_change_mass[0] + (config.payload_change_mass[1] - config.payload_change_mass[0]) * u_mass
    if u_happens < config.payload_change_probability and added != 0.0:
        t_event = config.payload_change_window[0] + (
            config.payload_change_window[1] - config.payload_change_window[0]) * u_time
        after = _after_event(config, changes, added)
        event_step = int(math.ceil(t_event / dt - 1e-9))
    else:
        after = {}
        event_step = np.iinfo(np.int32).max
    heading = 2.0 * math.pi * counter_uniforms(keys["current_mean"], 1)[0]
    mean = config.current_speed * np.array([pm.cos(heading), pm.sin(heading), 0.0])
    payload_after = after.get("payload_mass", changes["payload_mass"])
    return EpisodeDraw(changes, payload_after, event_step, mean, keys, after)

"""``python -m uwmanip_gym.arms``: a table of the arms the package ships (the README's table comes from it).

    python -m uwmanip_gym.arms              # Markdown table
    python -m uwmanip_gym.arms --figure docs/figures/arms.png    # and a picture of each arm at a pose
"""

from __future__ import annotations

import argparse

import numpy as np

from uwmanip_gym.arms.alpha5 import alpha5
from uwmanip_gym.arms.model import SerialArmModel
from uwmanip_gym.arms.paper import paper_arm
from uwmanip_gym.arms.spec import ArmSpec

ARMS = {"paper_arm": paper_arm, "alpha5": alpha5}     # name: the function that builds it
POSES = {"paper_arm": (0.6, 0.5, -0.9), "alpha5": (3.1, 1.7, 2.8, 0.4)}   # the figure's joint angles [rad]


def reach(spec: ArmSpec, samples: int = 20000, seed: int = 0) -> float:
    """The largest distance of the tip from the first joint's origin over random joint positions within the
    limits (each infinite range sampled over [-pi, pi]) [m]."""
    rng = np.random.default_rng(seed)
    lo = np.array([max(j.lower, -np.pi) for j in spec.joints])
    hi = np.array([min(j.upper, np.pi) for j in spec.joints])
    q = rng.uniform(lo, hi, (samples, spec.n_joints))
    tips = SerialArmModel(spec).fk(q)
    return float(np.linalg.norm(tips - np.asarray(spec.joints[0].origin_xyz), axis=1).max())


def summary(spec: ArmSpec) -> dict:
    """The numbers of one arm: joints, reach, mass, displaced volume, weight in water, limits."""
    mass = sum(link.mass for link in spec.links) + spec.payload_mass
    volume = sum(link.displaced_volume for link in spec.links) + spec.payload_volume
    g, rho = spec.fluid.gravity, spec.fluid.density
    return {"joints": spec.n_joints, "reach_m": reach(spec), "mass_kg": mass, "volume_l": volume * 1e3,
            "weight_in_water_n": (mass - rho * volume) * g, "torque_limits_nm": spec.torque_limits,
            "speed_limits_rad_s": spec.speed_limits, "coulomb_nm": tuple(j.coulomb_friction for j in spec.joints),
            "armature_kg_m2": tuple(j.armature for j in spec.joints)}


def _fmt(values) -> str:
    return ", ".join(f"{v:.3g}" for v in values)


def table() -> str:
    """The Markdown table of every arm in :data:`ARMS`."""
    rows = ["| arm | function | joints | tip reach from the base [m] | moving mass [kg] | volume [L] | weight in water [N] | "
            "torque limits [N m] | speed limits [rad/s] | Coulomb friction [N m] | drive inertia [kg m^2] |",
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for name, build in ARMS.items():
        spec = build()
        s = summary(spec)
        rows.append(f"| {spec.name} | `{build.__name__}()` | {s['joints']} | {s['reach_m']:.3f} | {s['mass_kg']:.3f} | "
                    f"{s['volume_l']:.3f} | {s['weight_in_water_n']:.2f} | {_fmt(s['torque_limits_nm'])} | "
                    f"{_fmt(s['speed_limits_rad_s'])} | {_fmt(s['coulomb_nm'])} | {_fmt(s['armature_kg_m2'])} |")
    return "\n".join(rows)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(prog="python -m uwmanip_gym.arms", description=__doc__.splitlines()[0])
    parser.add_argument("--figure", metavar="PNG", help="also draw each arm at a pose into this PNG file")
    args = parser.parse_args(argv)
    print(table())
    if args.figure:
        from uwmanip_gym.arms.drawing import figure_of_arms

        panels = []
        for name, build in ARMS.items():
            spec = build()
            panels.append((spec, POSES[name], f"{spec.name}, q = {POSES[name]} rad"))
        figure_of_arms(panels, args.figure)
        print(f"wrote {args.figure}")


if __name__ == "__main__":
    main()

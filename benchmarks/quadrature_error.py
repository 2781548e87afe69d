"""Quadrature error of the hydrodynamic torques: 4-point Gauss-Legendre (the kernel) vs a many-strip reference.

The reference is an independent numpy re-implementation of the strip model of docs/model.md, section 6: it works
in world coordinates, gets each strip's velocity and its generalized-force direction from the geometric Jacobian
(joint axis x lever arm), and integrates with the midpoint rule on N strips per link. The kernel
(ArmModel.damping_torque) uses 4 Gauss points per link and the planar (r, t, z) formulas.

Usage: python benchmarks/quadrature_error.py [--states 2000] [--strips 2000] [--seed 0]
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

try:
    from uwmanip_gym import ArmModel, ArmParams
except ImportError:                                   # run from a checkout without installing
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    from uwmanip_gym import ArmModel, ArmParams


def reference_damping(p: ArmParams, q, qd, v, n_strips: int) -> np.ndarray:
    """D(q, qd, v) [N m] by the midpoint rule on n_strips strips per link (world frame, geometric Jacobian)."""
    d1, L2, L3 = p.lengths
    _, r2, r3 = p.radii
    rho = p.fluid_density
    q1, q2, q3 = q
    ez = np.array([0.0, 0.0, 1.0])
    er = np.array([np.cos(q1), np.sin(q1), 0.0])
    a1 = ez                                           # joint 1 axis
    a23 = -np.cross(ez, er)                           # pitch axis (-t): q2 > 0 lifts the arm
    u2 = np.cos(q2) * er + np.sin(q2) * ez
    u3 = np.cos(q2 + q3) * er + np.sin(q2 + q3) * ez
    shoulder = d1 * ez
    elbow = shoulder + L2 * u2
    Q = np.zeros(3)
    for base, u, L, r, joints in ((shoulder, u2, L2, r2, (0, 1)), (elbow, u3, L3, r3, (0, 1, 2))):
        s = (np.arange(n_strips) + 0.5) * (L / n_strips)
        pts = base + s[:, None] * u                                       # strip centres
        cols = np.zeros((3, n_strips, 3))                                  # dp/dq_i for each strip
        cols[0] = np.cross(a1, pts - shoulder)
        cols[1] = np.cross(a23, pts - shoulder)
        if 2 in joints:
            cols[2] = np.cross(a23, pts - elbow)
        vel = np.einsum("ink,i->nk", cols, qd)
        w = vel - v                                                        # velocity relative to the water
        wa = w @ u
        wn_vec = w - wa[:, None] * u
        wn = np.linalg.norm(wn_vec, axis=1)
        f = -(0.5 * rho * p.drag_coefficient * 2.0 * r * wn[:, None] * wn_vec             # normal drag
              + 0.5 * rho * p.skin_friction_coefficient * 2.0 * np.pi * r * np.abs(wa)[:, None] * wa[:, None] * u
              + rho * p.linear_damping * w)                                # linear damping
        Q += np.einsum("ink,nk->i", cols, f) * (L / n_strips)
    # skin friction of the spinning column: shear 0.5 rho Cf (qd1 r1)^2 on the side wall, lever arm r1
    r1 = p.radii[0]
    Q[0] -= 0.5 * rho * p.skin_friction_coefficient * (r1 * abs(qd[0])) * (r1 * qd[0]) * 2 * np.pi * r1 * d1 * r1
    return -Q                                                              # damping torque D = -Q


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--states", type=int, default=2000)
    ap.add_argument("--strips", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    params = ArmParams()
    model = ArmModel(params)
    rng = np.random.default_rng(args.seed)
    n = args.states
    q = np.column_stack([rng.uniform(-np.pi, np.pi, n), rng.uniform(-np.pi / 2, np.pi / 2, n),
                         rng.uniform(-np.pi, np.pi, n)])
    qd = rng.normal(0.0, 1.0, (n, 3))                  # joint rates, 1 rad/s per joint (std)
    v = rng.normal(0.0, 0.3, (n, 3))                   # water velocity, 0.3 m/s per axis (std)
    v[: n // 4] = 0.0                                  # a quarter in still water
    qd[n // 4: n // 2] *= 0.05                         # a quarter nearly at rest in a current
    D_kernel = model.damping_torque(q, qd, v)
    D_ref = np.array([reference_damping(params, q[i], qd[i], v[i], args.strips) for i in range(n)])
    D_ref2 = np.array([reference_damping(params, q[i], qd[i], v[i], 2 * args.strips) for i in range(n)])
    scale = np.abs(D_ref).max(axis=1)                  # per state: largest joint torque
    rel = np.abs(D_kernel - D_ref).max(axis=1) / scale
    rel_ref = np.abs(D_ref2 - D_ref).max(axis=1) / scale
    print(f"{n} random states, reference: midpoint rule with {args.strips} strips per link")
    print("  relative error of the 4-point Gauss kernel, max_j |D_j - D_ref_j| / max_j |D_ref_j|:")
    print(f"    max {rel.max():.2e}   99th percentile {np.quantile(rel, 0.99):.2e}   median {np.median(rel):.2e}")
    groups = (("still water", slice(0, n // 4)), ("slow arm in a current", slice(n // 4, n // 2)),
              ("moving arm in a current", slice(n // 2, n)))
    for name, sl in groups:
        print(f"    {name:24s} max {rel[sl].max():.2e}   median {np.median(rel[sl]):.2e}")
    print(f"  largest absolute error {np.abs(D_kernel - D_ref).max():.2e} N m "
          f"(largest reference torque {np.abs(D_ref).max():.2f} N m)")
    print(f"  reference self-check ({args.strips} vs {2 * args.strips} strips): max relative change "
          f"{rel_ref.max():.2e}")


if __name__ == "__main__":
    main()

"""Linear (Airy) waves of an irregular sea: the spectrum, its components and the water motion at the arm's depth.

The sea state is a JONSWAP spectrum of significant wave height H_s and peak period T_p (peak enhancement gamma;
gamma = 1 is the Pierson-Moskowitz spectrum), DNV-RP-C205 (2010), section 3.5.5. It is discretised into
:data:`~uwmanip_gym.layouts.N_WAVES` long-crested components of equal frequency spacing over
[0.5, 3] omega_p, with amplitudes a_i = sqrt(2 S(omega_i) d_omega) scaled so that the components' variance is
exactly H_s^2 / 16, random phases and one random heading per episode. In deep water (k = omega^2 / g) each
component moves the water at depth d below the mean surface (z = -d) along circles (Airy theory, DNV-RP-C205
3.2.2):

    u_h = sum_i a_i omega_i e^(k_i z) cos(psi_i),   w = sum_i a_i omega_i e^(k_i z) sin(psi_i),
    psi_i = eps_i - omega_i t   (at the arm, x = 0),

horizontal along the heading and vertical; the accelerations are their time derivatives. The arm is small against
a wavelength (g T^2 / 2 pi = 56 m at T = 6 s), so the motion is taken uniform over it, at the shoulder's depth.
The kernels evaluate these sums with the amplitudes and phase turns computed here (docs/model.md, section 12).
"""

from __future__ import annotations

import math

import numpy as np

from uwmanip_gym import portable as pm

__all__ = ["BAND", "jonswap", "orbital_amplitudes", "wave_components", "wave_kinematics"]

BAND = (0.5, 3.0)           # frequency band of the components, in multiples of the peak frequency


def jonswap(omega, hs: float, tp: float, gamma: float = 3.3) -> np.ndarray:
    """JONSWAP spectral density S(omega) [m^2 s/rad] of a sea of significant height hs [m] and peak period tp [s]
    (DNV-RP-C205 3.5.5.1-2: Pierson-Moskowitz times gamma^exp(-(omega - omega_p)^2 / (2 sigma^2 omega_p^2)) and
    the normalising factor 1 - 0.287 ln gamma; sigma = 0.07 below the peak, 0.09 above)."""
    omega = np.asarray(omega, dtype=float)
    wp = 2.0 * math.pi / tp
    # powers as products and exp/log from uwmanip_gym.portable: the same bits on every CPU (numpy's power and exp
    # loops differ by CPU in their last bits)
    ratio = wp / omega
    ratio4 = (ratio * ratio) * (ratio * ratio)
    wp2 = wp * wp
    pierson_moskowitz = 5.0 / 16.0 * (hs * hs) * (wp2 * wp2) / (omega * (omega * omega) * (omega * omega)) \
        * pm.exp_array(-1.25 * ratio4)
    sigma = np.where(omega <= wp, 0.07, 0.09)
    x = (omega - wp) / (sigma * wp)
    peak = pm.exp_array(pm.log(gamma) * pm.exp_array(-0.5 * (x * x)))
    return (1.0 - 0.287 * pm.log(gamma)) * pierson_moskowitz * peak


def wave_components(hs: float, tp: float, gamma: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Frequencies omega_i [rad/s] and amplitudes a_i [m] of n components: equal spacing over BAND times omega_p,
    a_i = sqrt(2 S(omega_i) d_omega), scaled so that sum a_i^2 / 2 = hs^2 / 16 exactly."""
    wp = 2.0 * math.pi / tp
    d_omega = (BAND[1] - BAND[0]) * wp / n
    omega = wp * BAND[0] + d_omega * (np.arange(n) + 0.5)
    amplitude = np.sqrt(2.0 * jonswap(omega, hs, tp, gamma) * d_omega)
    total = math.fsum(amplitude * amplitude) / 2.0          # correctly rounded: no order of summation to differ
    if total > 0.0:
        amplitude *= math.sqrt(hs * hs / 16.0 / total)
    return omega, amplitude


def orbital_amplitudes(omega, amplitude, depth: float, gravity: float) -> tuple[np.ndarray, np.ndarray]:
    """Orbital velocity a omega e^(k z) [m/s] and acceleration a omega^2 e^(k z) [m/s^2] amplitudes of each
    component at depth ``depth`` below the mean surface (z = -depth), deep water k = omega^2 / g."""
    omega = np.asarray(omega, dtype=float)
    decay = pm.exp_array(-(omega * omega) / gravity * depth)
    return amplitude * omega * decay, amplitude * (omega * omega) * decay


def wave_kinematics(t, omega, amplitude, phase, heading: float, depth: float, gravity: float,
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Water velocity and acceleration (world frame, shape (..., 3)) of the waves at the arm at time(s) t [s]: the
    reference (numpy) form of what the kernels compute, with each component's phase eps_i = ``phase``."""
    u_amp, a_amp = orbital_amplitudes(omega, amplitude, depth, gravity)
    psi = np.asarray(phase) - np.multiply.outer(np.asarray(t, dtype=float), omega)
    cos, sin = np.cos(psi), np.sin(psi)
    uh, w = cos @ u_amp, sin @ u_amp
    ah, aw = sin @ a_amp, -(cos @ a_amp)
    d = np.array([math.cos(heading), math.sin(heading)])
    velocity = np.stack([uh * d[0], uh * d[1], w], axis=-1)
    acceleration = np.stack([ah * d[0], ah * d[1], aw], axis=-1)
    return velocity, acceleration

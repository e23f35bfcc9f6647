"""The shaft model written out by hand from docs/design.md section 3 (the equations) and
section 4 (the default parameters): what the tests of tests/model compare the code with,
never derived from running the code under test."""
from __future__ import annotations

import numpy as np

from maglev_shaft import COILS

G = 9.81
M = 6.0
THETA1, THETA2 = 3.0e-3, 5.5e-2
L_FV, L_FH = 0.11, 0.13
L_MV, L_MH = 0.135, 0.155
K_RADIAL, K_AXIAL = 3.8e-6, 9.5e-6
SIGMA_RADIAL, SIGMA_AXIAL = 0.5e-3, 1.0e-3
R_RADIAL, R_AXIAL = 1.0, 1.2


def hand_displacements(q: np.ndarray) -> dict[str, float]:
    """Eq. (3) of docs/design.md section 3, coil by coil."""
    X, Y, Z, psi, theta = q[:5]
    s = {
        "x_p": X, "x_n": -X,
        "vy_p": Y + L_FV * theta, "vy_n": -(Y + L_FV * theta),
        "hy_p": Y - L_FH * theta, "hy_n": -(Y - L_FH * theta),
        "vz_p": Z - L_FV * psi, "vz_n": -(Z - L_FV * psi),
        "hz_p": Z + L_FH * psi, "hz_n": -(Z + L_FH * psi),
    }
    return s


def hand_k_sigma(c: str) -> tuple[float, float]:
    return (K_AXIAL, SIGMA_AXIAL) if c.startswith("x") else (K_RADIAL, SIGMA_RADIAL)


def hand_accelerations(q: np.ndarray, v: np.ndarray, i: np.ndarray, D_phi: float) -> np.ndarray:
    """Eqs. (1)-(3) written out: coil forces, pair forces, rigid-body equations (1a)-(1f)."""
    s = hand_displacements(q)
    F = {}
    for c, ic in zip(COILS, i, strict=True):
        k, sigma = hand_k_sigma(c)
        F[c] = k * ic ** 2 / (sigma - s[c]) ** 2
    Fx = F["x_p"] - F["x_n"]
    Fvy, Fhy = F["vy_p"] - F["vy_n"], F["hy_p"] - F["hy_n"]
    Fvz, Fhz = F["vz_p"] - F["vz_n"], F["hz_p"] - F["hz_n"]
    X = q[0]
    psi_d, theta_d, omega = v[3], v[4], v[5]
    return np.array([
        Fx / M,
        (Fvy + Fhy) / M - G,
        (Fvz + Fhz) / M,
        (-(L_FV - X) * Fvz + (L_FH + X) * Fhz - THETA1 * omega * theta_d) / THETA2,
        ((L_FV - X) * Fvy - (L_FH + X) * Fhy + THETA1 * omega * psi_d) / THETA2,
        D_phi / THETA1,
    ])


def random_state(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Positions inside the backup clearances, random velocities, spin up to 1000 rad/s."""
    q = np.array([rng.uniform(-2.5e-4, 2.5e-4), rng.uniform(-1e-4, 1e-4), rng.uniform(-1e-4, 1e-4),
                  rng.uniform(-5e-4, 5e-4), rng.uniform(-5e-4, 5e-4), rng.uniform(-10, 10)])
    v = np.array([rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05),
                  rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), rng.uniform(-1000, 1000)])
    return q, v

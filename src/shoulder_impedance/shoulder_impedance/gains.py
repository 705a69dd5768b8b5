"""Target impedance matrices and their design from a natural frequency and damping ratio.

Per axis (seed eqs. 22-23): s^2 + 2 zeta omega_n s + omega_n^2 = 0 with
    zeta = b_D / (2 sqrt(m_D k_D)),  omega_n = sqrt(k_D / m_D),
so for a chosen desired inertia m_D:  k_D = m_D omega_n^2,  b_D = 2 zeta sqrt(m_D k_D).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


class GainError(ValueError):
    """Impedance parameters that do not define a valid target impedance."""


def _spd(name: str, m) -> np.ndarray:
    a = np.array(m, dtype=float)
    if a.shape != (3, 3):
        raise GainError(f'{name}: expected a 3x3 matrix, got shape {a.shape}')
    if not np.all(np.isfinite(a)):
        raise GainError(f'{name}: entries must be finite')
    if not np.allclose(a, a.T, rtol=0.0, atol=1e-12 * max(1.0, float(np.abs(a).max()))):
        raise GainError(f'{name}: must be symmetric')
    if np.linalg.eigvalsh(a).min() <= 0.0:
        raise GainError(f'{name}: must be positive definite')
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class TargetImpedance:
    """M_D, B_D, K_D: constant symmetric positive definite 3x3 matrices (seed eq. 17)."""

    inertia: np.ndarray     # M_D [kg m^2]
    damping: np.ndarray     # B_D [N m s/rad]
    stiffness: np.ndarray   # K_D [N m/rad]

    def __post_init__(self):
        for name in ('inertia', 'damping', 'stiffness'):
            object.__setattr__(self, name, _spd(name, getattr(self, name)))
        inv = np.linalg.inv(self.inertia)
        inv.setflags(write=False)
        object.__setattr__(self, 'inertia_inv', inv)

    @classmethod
    def from_matrices(cls, inertia, damping, stiffness) -> 'TargetImpedance':
        return cls(inertia=inertia, damping=damping, stiffness=stiffness)

    def steady_error(self, tau_e) -> np.ndarray:
        """Steady error of eq. 21 under a constant torque: e = K_D^-1 tau_e [rad]."""
        return np.linalg.solve(self.stiffness, np.asarray(tau_e, float))

    def axis_natural_frequency(self) -> np.ndarray:
        """omega_n per axis for diagonal matrices (eq. 23) [rad/s]."""
        return np.sqrt(np.diag(self.stiffness) / np.diag(self.inertia))

    def axis_damping_ratio(self) -> np.ndarray:
        """zeta per axis for diagonal matrices (eq. 23)."""
        return np.diag(self.damping) / (2.0 * np.sqrt(np.diag(self.inertia) * np.diag(self.stiffness)))


def design_gains(natural_frequency, damping_ratio, desired_inertia) -> TargetImpedance:
    """Diagonal M_D, B_D, K_D from omega_n [rad/s], zeta and m_D [kg m^2] per axis (eqs. 22-23).

    Each argument is a scalar (same for every axis) or three values (theta_x, theta_y, theta_z).
    """
    def per_axis(name, v):
        try:
            a = np.asarray(v, dtype=float)
        except (TypeError, ValueError):
            raise GainError(f'{name}: expected a number or three numbers, got {v!r}') from None
        if a.ndim == 0:
            a = np.full(3, float(a))
        if a.shape != (3,):
            raise GainError(f'{name}: expected a number or three numbers (theta_x, theta_y, '
                            f'theta_z), got {v!r}')
        if not np.all(np.isfinite(a)) or np.any(a <= 0.0):
            raise GainError(f'{name}: must be positive and finite, got {v!r}')
        return a
    wn = per_axis('natural_frequency', natural_frequency)
    zeta = per_axis('damping_ratio', damping_ratio)
    m_d = per_axis('desired_inertia', desired_inertia)
    k_d = m_d * wn ** 2                              # omega_n = sqrt(k_D / m_D)
    b_d = 2.0 * zeta * np.sqrt(m_d * k_d)            # zeta = b_D / (2 sqrt(m_D k_D))
    return TargetImpedance(inertia=np.diag(m_d), damping=np.diag(b_d), stiffness=np.diag(k_d))


def hz_to_rad_s(f_hz: float) -> float:
    """The paper's "omega_n = 4 Hz" read as 2 pi 4 rad/s."""
    return 2.0 * math.pi * float(f_hz)

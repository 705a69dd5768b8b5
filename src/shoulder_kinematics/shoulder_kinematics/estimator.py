"""Platform state from the four LVDT lengths (the FK estimator node's library).

Orientation: forward kinematics (closed form + least-squares refinement) of each sample.
Velocity: the length rates l_dot = (l_k - l_k-1) / (t_k - t_k-1), from the samples' own stamps,
mapped through the Jacobian by least squares, theta_dot = (J^T J)^-1 J^T l_dot with
J = dl/dtheta at the current orientation, then a first-order low-pass filter with cutoff
`velocity_cutoff_hz` (discretised exactly for the actual sample interval; 0 disables it).
The first sample reports zero velocity.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from shoulder_kinematics.dynamics import solve_spd3
from shoulder_kinematics.kinematics import ShoulderKinematics


@dataclass(frozen=True)
class PlatformEstimate:
    stamp: float            # [s] of the source sample
    theta: np.ndarray       # [rad]
    theta_dot: np.ndarray   # [rad/s]
    residual: float         # FK length residual [m]


class EstimatorError(ValueError):
    """A sample the estimator cannot use (e.g. a stamp that does not move forward)."""


class StateEstimator:
    def __init__(self, kinematics: ShoulderKinematics, velocity_cutoff_hz: float = 0.0):
        if velocity_cutoff_hz < 0.0 or not math.isfinite(velocity_cutoff_hz):
            raise ValueError(f'velocity_cutoff_hz must be >= 0, got {velocity_cutoff_hz}')
        self.kin = kinematics
        self.cutoff = float(velocity_cutoff_hz)
        self._last_t: float | None = None
        self._last_l: np.ndarray | None = None
        self._vel = np.zeros(3)

    def reset(self):
        self._last_t = None
        self._last_l = None
        self._vel = np.zeros(3)

    def update(self, stamp: float, lengths) -> PlatformEstimate:
        """Raises shoulder_kinematics.kinematics.KinematicsError for impossible lengths."""
        fk = self.kin.forward(lengths)
        l = np.asarray(lengths, dtype=float)
        if self._last_t is not None:
            dt = stamp - self._last_t
            if not dt > 0.0:
                raise EstimatorError(f'sample stamp {stamp:.9f} s does not follow the previous '
                                     f'one ({self._last_t:.9f} s)')
            l_dot = (l - self._last_l) / dt
            j = self.kin.jacobian_theta(fk.theta)
            raw = solve_spd3(j.T @ j, j.T @ l_dot)
            if self.cutoff > 0.0:
                a = 1.0 - math.exp(-2.0 * math.pi * self.cutoff * dt)
                self._vel = self._vel + a * (raw - self._vel)
            else:
                self._vel = raw
        self._last_t, self._last_l = stamp, l
        return PlatformEstimate(stamp, fk.theta, self._vel.copy(), fk.residual)

"""Platform state from the four LVDT lengths (the FK estimator node's library).

Orientation: forward kinematics (closed form + least-squares refinement) of each sample.
Velocity: the length rates l_dot = (l_k - l_k-1) / (t_k - t_k-1), from the samples' own stamps,
mapped through the Jacobian by least squares, theta_dot = (J^T J)^-1 J^T l_dot with
J = dl/dtheta at the current orientation, then a first-order low-pass filter with cutoff
`velocity_cutoff_hz` (discretised exactly for the actual sample interval; 0 disables it).
The first sample reports zero velocity.

PlausibleEstimator puts the input checks of shoulder_kinematics.plausibility in front: the
stamp guard (far-ahead and backward stamps rejected without becoming the reference; a clock
jump restarts the estimator: velocity filter re-initialised, first sample of the new time line
reports zero velocity), then FK with the angles allowed up to the description's
`estimation_limits` (the workspace `angle_limits` are only flagged: `outside_workspace`), the
stroke, the residual bound, and the raw velocity and implied acceleration bounds. A sample
rejected for its values is not a reference for the velocity (the next one is differenced
against the last accepted sample), but its stamp, if plausible, extends the time line.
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
    outside_workspace: bool = False   # theta beyond the workspace angle_limits (still valid)
    jump: bool = False                # first sample after a detected clock jump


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
        self._last_raw = None

    def reset(self):
        self._last_t = None
        self._last_l = None
        self._vel = np.zeros(3)
        self._last_raw = None

    def update(self, stamp: float, lengths, check=None) -> PlatformEstimate:
        """Raises shoulder_kinematics.kinematics.KinematicsError for impossible lengths.

        check(fk, raw, dt, previous): called before anything is committed (raw: the
        unfiltered rate, None on the first sample; previous: (raw, dt) of the last accepted
        pair or None); an exception from it leaves the estimator unchanged."""
        fk = self.kin.forward(lengths)
        l = np.asarray(lengths, dtype=float)
        raw, dt = None, 0.0
        if self._last_t is not None:
            dt = stamp - self._last_t
            if not dt > 0.0:
                raise EstimatorError(f'sample stamp {stamp:.9f} s does not follow the previous '
                                     f'one ({self._last_t:.9f} s)')
            l_dot = (l - self._last_l) / dt
            j = self.kin.jacobian_theta(fk.theta)
            raw = solve_spd3(j.T @ j, j.T @ l_dot)
        if check is not None:
            check(fk, raw, dt, getattr(self, '_last_raw', None))
        if raw is not None:
            if self.cutoff > 0.0:
                a = 1.0 - math.exp(-2.0 * math.pi * self.cutoff * dt)
                self._vel = self._vel + a * (raw - self._vel)
            else:
                self._vel = raw
            self._last_raw = (raw, dt)
        self._last_t, self._last_l = stamp, l
        return PlatformEstimate(stamp, fk.theta, self._vel.copy(), fk.residual)


class PlausibleEstimator:
    """StateEstimator behind the plausibility checks and the stamp guard (module docstring).

    update() raises contract-free errors: StampError, KinematicsError, ImplausibleError,
    EstimatorError; each leaves the estimator as it was (the sample is not a reference).
    `run` counts consecutive rejections (reject()/accept() by the caller's outcome)."""

    def __init__(self, params, velocity_cutoff_hz: float = 0.0, *,
                 max_ahead_periods: float = 100.0, jump_samples: int = 5):
        import dataclasses
        from shoulder_kinematics.plausibility import PlausibilityChecks, StampGuard
        self.params = params
        self.checks = PlausibilityChecks(params)
        wide = dataclasses.replace(params, angle_limits=params.estimation_limits)
        self.kin = ShoulderKinematics(wide, max_residual=self.checks.bounds.max_residual)
        self.workspace = params.angle_limits
        self.estimator = StateEstimator(self.kin, velocity_cutoff_hz)
        self.guard = StampGuard(max_ahead_periods, jump_samples)

    def _check(self, fk, raw, dt, previous):
        from shoulder_kinematics.plausibility import second_difference_sigma
        c = self.checks
        if raw is None:
            return
        c.velocity(raw)
        if previous is not None:
            raw0, dt0 = previous
            dt_mid = 0.5 * (dt + dt0)
            c.acceleration(fk.theta, raw, (raw - raw0) / dt_mid,
                           second_difference_sigma(self.params.length_noise_rms, dt, dt0))

    def update(self, stamp_ns: int, lengths) -> PlatformEstimate:
        self.checks.lengths(lengths)                  # before the guard: cheap, no state
        verdict = self.guard.check(stamp_ns)          # StampError: rejected, nothing changed
        # a plausible stamp extends the time line even if the values are rejected below (a
        # run of implausible values must not make the next good stamp look far ahead)
        self.guard.accept(stamp_ns)
        if verdict == 'jump':
            self.estimator.reset()
        stamp = stamp_ns // 1_000_000_000 + (stamp_ns % 1_000_000_000) * 1e-9
        est = self.estimator.update(stamp, lengths, self._check)
        lo, hi = self.workspace
        outside = not all(lo <= t <= hi for t in est.theta)
        return PlatformEstimate(est.stamp, est.theta, est.theta_dot, est.residual,
                                outside_workspace=outside, jump=verdict == 'jump')

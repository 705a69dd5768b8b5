"""
Plausibility of sensor samples: physics bounds and stamp checks (ROS-free).

A sample is plausible only if the mechanism could have produced it: `SensorBounds` derives
every bound (stroke, four-length consistency, velocity, implied acceleration, Hall forces,
force loop, external torque, orientation) from the robot description, `StampGuard` checks the
stamps. See docs/safety.md.
"""
from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
from shoulder_kinematics.dynamics import ShoulderDynamics, solve_spd3_floats
from shoulder_kinematics.rotation import AXES, euler_rate_matrix

RESIDUAL_FLOOR = 1e-9        # [m] the FK's numerical floor (its rounding is < 1e-13 m)
GRID_POINTS = 9              # per axis, for the maxima over the estimation box


class ImplausibleError(ValueError):
    """A well-formed sample the mechanism cannot have produced; the text says why."""


class StampError(ValueError):
    """A stamp rejected by the StampGuard (behind, or too far ahead of the time line)."""


@dataclass(frozen=True)
class SensorBounds:
    length_range: tuple[float, float]    # [m]
    max_residual: float                  # [m] FK RMS residual
    max_velocity: np.ndarray             # [rad/s] per generalized rate
    max_acceleration: np.ndarray         # [rad/s^2] alpha_i (for the velocity bound)
    force_range: tuple[float, float]     # [N]
    max_base_torque: np.ndarray          # [N m] per base axis
    estimation_limits: tuple[float, float]  # [rad]
    noise_sigmas: float


def _box(limits, n=GRID_POINTS):
    g = np.linspace(limits[0], limits[1], n)
    return np.array(np.meshgrid(g, g, g, indexing='ij')).reshape(3, -1).T


def sensor_bounds(params, dynamics: ShoulderDynamics | None = None) -> SensorBounds:
    """Every bound of docs/safety.md, from the description."""
    dyn = dynamics or ShoulderDynamics(params)
    kin = dyn.kinematics
    k = params.noise_sigmas
    s_l, s_f = params.length_noise_rms, params.force_noise_rms
    fmax = max(abs(params.force_limits[0]), abs(params.force_limits[1]))
    lo, hi = params.length_limits
    alpha, tau_base = np.zeros(3), np.zeros(3)
    for th in _box(params.angle_limits):
        m, _, g = dyn.model(th, np.zeros(3))
        cap = np.abs(kin.jacobian_theta(th)).sum(axis=0) * fmax
        alpha = np.maximum(alpha, np.abs(np.linalg.inv(m)) @ (cap + np.abs(g)))
    for th in _box(params.estimation_limits):
        tau_base = np.maximum(tau_base, np.abs(kin.jacobian_omega(th)).sum(axis=0) * fmax)
    width = params.angle_limits[1] - params.angle_limits[0]
    return SensorBounds(
        length_range=(lo - k * s_l, hi + k * s_l),
        max_residual=max(k * s_l / 2.0, RESIDUAL_FLOOR),
        max_velocity=np.sqrt(2.0 * alpha * width),
        max_acceleration=alpha,
        force_range=(params.force_limits[0] - k * s_f, params.force_limits[1] + k * s_f),
        max_base_torque=params.torque_margin * tau_base,
        estimation_limits=tuple(params.estimation_limits),
        noise_sigmas=k)


def residual_samples(params, theta, n: int, rng) -> np.ndarray:
    """FK residuals of n noisy copies of the lengths at theta (for the derivation's test)."""
    from shoulder_kinematics.kinematics import ShoulderKinematics
    kin = ShoulderKinematics(params, max_residual=1.0)
    l0 = kin.lengths(theta)
    return np.array([kin.forward(l0 + rng.normal(0.0, params.length_noise_rms, 4)).residual
                     for _ in range(n)])


def second_difference_sigma(sigma: float, dt1: float, dt0: float) -> float:
    """
    Return the sigma of ((l2 - l1)/dt1 - (l1 - l0)/dt0) / ((dt1 + dt0)/2).

    For independent length noise of sigma (sqrt(6) sigma / dt^2 for equal intervals).
    """
    return sigma * math.sqrt(1 / dt1 ** 2 + (1 / dt1 + 1 / dt0) ** 2 + 1 / dt0 ** 2) / (
        0.5 * (dt1 + dt0))


class PlausibilityChecks:
    """The checks of one description: each raises ImplausibleError with the reason."""

    def __init__(self, params, dynamics: ShoulderDynamics | None = None):
        self.params = params
        self.dynamics = dynamics or ShoulderDynamics(params)
        self.kin = self.dynamics.kinematics
        self.bounds = sensor_bounds(params, self.dynamics)
        self.fmax = max(abs(params.force_limits[0]), abs(params.force_limits[1]))
        self._max_base_torque = [float(b) for b in self.bounds.max_base_torque]

    # -- lengths --------------------------------------------------------------------------
    def lengths(self, lengths):
        lo, hi = self.bounds.length_range
        for i, li in enumerate(lengths):
            if not lo <= li <= hi:
                raise ImplausibleError(
                    f'actuator_{i + 1} length {li:.6g} m is outside the stroke '
                    f'[{lo:.6g}, {hi:.6g}] m '
                    f'(length_limits +- {self.bounds.noise_sigmas:g} sigma)')

    def residual(self, residual: float):
        if residual > self.bounds.max_residual:
            raise ImplausibleError(
                f'the four lengths disagree: FK residual {residual:.3g} m > '
                f'{self.bounds.max_residual:.3g} m ({self.bounds.noise_sigmas:g} sigma of '
                f'{self.params.length_noise_rms:.3g} m LVDT noise)')

    # -- orientation and its rates --------------------------------------------------------
    def orientation(self, theta):
        lo, hi = self.bounds.estimation_limits
        for name, t in zip(AXES, theta):
            if not lo <= t <= hi:
                raise ImplausibleError(f'{name} = {t:.4g} rad is outside the estimator range '
                                       f'[{lo:.4g}, {hi:.4g}] rad')

    def velocity(self, theta_dot):
        for name, v, vmax in zip(AXES, theta_dot,
                                 self.bounds.max_velocity):
            if abs(v) > vmax:
                raise ImplausibleError(
                    f'{name} rate {v:.4g} rad/s exceeds {vmax:.4g} rad/s (the fastest the '
                    f'actuators can drive the platform across the workspace)')

    def acceleration(self, theta, theta_dot, theta_ddot, length_accel_sigma: float):
        """
        M theta_ddot + V + G within capacity + external bound + k sigma of the noise.

        length_accel_sigma [m/s^2]: the sigma that the length noise alone puts in the second
        difference of each length (second_difference_sigma).
        """
        th = (float(theta[0]), float(theta[1]), float(theta[2]))
        (m00, m01, m02, m11, m12, m22), v, g = self.dynamics.model_floats(th, theta_dot)
        m = ((m00, m01, m02), (m01, m11, m12), (m02, m12, m22))
        a0, a1, a2 = (float(a) for a in theta_ddot)
        implied = [r0 * a0 + r1 * a1 + r2 * a2 + v[k] + g[k] for k, (r0, r1, r2) in enumerate(m)]
        _, _, jt = self.kin.jacobians_floats(*th)                  # dl/dtheta, 4 rows
        # the actuators' capacity per generalized axis, sum_j |J_ji| F_max [N m]
        cap = [sum(abs(row[k]) for row in jt) * self.fmax for k in range(3)]
        # the external bound, generalized: |E^T tau_base| <= |E|^T |tau_base|
        e = euler_rate_matrix(th).tolist()
        ext = [sum(abs(e[r][k]) * b for r, b in enumerate(self._max_base_torque))
               for k in range(3)]
        # the least-squares map of length noise to theta, X = (J^T J)^-1 J^T (J has full
        # column rank in the workspace; one cofactor solve per length, every sample), and the
        # noise's sigma on each row of M X
        jtj = tuple(sum(row[k] * row[c] for row in jt)
                    for k, c in ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)))
        x = [solve_spd3_floats(jtj, row) for row in jt]     # X's columns
        k_sigma = self.bounds.noise_sigmas * length_accel_sigma
        limit = [c + b + k_sigma * math.sqrt(sum((r0 * c0 + r1 * c1 + r2 * c2) ** 2
                                                 for c0, c1, c2 in x))
                 for c, b, (r0, r1, r2) in zip(cap, ext, m)]
        if any(abs(t) > lim for t, lim in zip(implied, limit)):
            i = max(range(3), key=lambda k: abs(implied[k]) / limit[k])
            raise ImplausibleError(
                f'implied acceleration {np.round(theta_ddot, 1).tolist()} rad/s^2 needs '
                f'{implied[i]:.4g} N m on axis {i} > {limit[i]:.4g} N m (actuators '
                f'{cap[i]:.4g} + external bound {ext[i]:.4g} + noise)')

    # -- forces and torques ----------------------------------------------------------------
    def forces(self, forces):
        lo, hi = self.bounds.force_range
        for i, f in enumerate(forces):
            if not lo <= f <= hi:
                raise ImplausibleError(
                    f'actuator_{i + 1} force {f:.6g} N is outside the actuator range '
                    f'[{lo:.6g}, {hi:.6g}] N (force_limits +- {self.bounds.noise_sigmas:g} sigma)')

    def force_prediction(self, forces, previous_forces, command_lo, command_hi, dt: float):
        """
        Check the measured forces against the first-order loop's answer over dt.

        From previous_forces (measured) to a command held over the period somewhere within
        [command_lo, command_hi] (per actuator; equal: one known command).
        """
        a = math.exp(-dt / self.params.force_time_constant)
        f = np.asarray(forces, float)
        base = a * np.asarray(previous_forces, float)
        p_lo = base + (1.0 - a) * np.asarray(command_lo, float)
        p_hi = base + (1.0 - a) * np.asarray(command_hi, float)
        tol = self.bounds.noise_sigmas * self.params.force_noise_rms * math.sqrt(1.0 + a * a)
        tol += 1e-9 * self.fmax
        dev = np.maximum(p_lo - f, f - p_hi)          # distance outside the predicted interval
        if np.any(dev > tol):
            i = int(np.argmax(dev))
            raise ImplausibleError(
                f'actuator_{i + 1} force {f[i]:.6g} N is not what the force loop delivers: '
                f'predicted [{p_lo[i]:.6g}, {p_hi[i]:.6g}] N from the last commands '
                f'(tolerance {tol:.3g} N, {self.bounds.noise_sigmas:g} sigma)')

    def base_torque(self, tau):
        bound = self.bounds.max_base_torque
        for name, t, b in zip('xyz', tau, bound):
            if abs(t) > b:
                raise ImplausibleError(
                    f'external torque {name} = {t:.6g} N m exceeds {b:.6g} N m ('
                    f'{self.params.torque_margin:g} x what the actuators can resist)')


class TimeLineError(StampError):
    """Two time lines interleave on one input stream: a second source (a fault, not a sample)."""


INTERLEAVINGS = 3      # times a line of rejected stamps is cut by the old line: a second source


class StampGuard:
    """
    One bad stamp never blinds: the time line of one input stream.

    * The period is the median of the last 15 accepted increments (until two are known, any
      forward stamp is accepted).
    * A stamp at or behind the last accepted one, or more than `max_ahead_periods` periods
      ahead of it, is rejected (StampError) and does *not* become the new reference point.
    * A clock jump: `jump_samples` consecutive rejected stamps that follow each other on a
      new time line (each within max_ahead_periods periods after the previous one, no
      accepted sample in between) are a real time jump (clock reset, restarted source). The
      last of them is accepted, the time line restarts there and check() returns 'jump': the
      caller re-initialises what depends on time (velocity filter, control timing) and then
      accept()s the sample as the first of the new line. The old line must have stopped: the
      new one's stamps must span at least (jump_samples - 1) / 2 of the old line's periods,
      with no sample of the old line in between (a restarted source, not a second one).
    * Two interleaved time lines: INTERLEAVINGS times a line of at least two rejected stamps is
      cut by a sample of the old line: a second source publishes on the stream; check() raises
      TimeLineError (the node's fault; one bad stamp, or a flood that stops, is not one).
    check() returns 'ok', 'first' (no time line yet) or 'jump', or raises StampError.
    """

    def __init__(self, max_ahead_periods: float = 100.0, jump_samples: int = 5):
        if not max_ahead_periods > 1.0:
            raise ValueError(f'max_ahead_periods must be > 1, got {max_ahead_periods}')
        if jump_samples < 2:
            raise ValueError(f'jump_samples must be >= 2, got {jump_samples}')
        self.max_ahead = float(max_ahead_periods)
        self.jump_samples = int(jump_samples)
        self.reset()
        self.jumps = 0

    def reset(self):
        self.last: int | None = None
        self._incs: list[int] = []
        self._cand: list[int] = []
        self.interleavings = 0

    @property
    def period_ns(self) -> int | None:
        if len(self._incs) < 2:
            return None
        return int(sorted(self._incs)[len(self._incs) // 2])

    def _far(self, d: int) -> bool:
        p = self.period_ns
        return p is not None and d > self.max_ahead * p

    def check(self, stamp_ns: int) -> str:
        """
        Return the verdict for a stamp.

        'ok' and 'first' are committed only by accept() (a sample rejected later for another reason
        must not become the reference point).
        """
        stamp_ns = int(stamp_ns)
        if self.last is None:
            return 'first'
        d = stamp_ns - self.last
        if 0 < d and not self._far(d):
            if len(self._cand) >= 2:              # a line of rejected stamps, cut by the old one
                self.interleavings += 1
                if self.interleavings >= INTERLEAVINGS:
                    raise TimeLineError(
                        f'two time lines interleave: samples stamped near '
                        f'{self._cand[-1] * 1e-9:.6f} s and near {stamp_ns * 1e-9:.6f} s '
                        f'alternate ({self.interleavings} times): a second source publishes')
            self._cand = []
            return 'ok'
        # rejected: is it the continuation of a new time line?
        step = stamp_ns - self._cand[-1] if self._cand else 0
        if self._cand and 0 < step and not self._far(step):
            self._cand.append(stamp_ns)
        else:
            self._cand = [stamp_ns]
        p = self.period_ns
        span_ok = (p is None or self._cand[-1] - self._cand[0]
                   >= 0.5 * (self.jump_samples - 1) * p)
        if len(self._cand) >= self.jump_samples and span_ok:
            self.jump_from = self.last
            incs = [b - a for a, b in zip(self._cand, self._cand[1:])]
            self.reset()
            self._incs = incs[-15:]
            self.jumps += 1
            return 'jump'
        if d <= 0:
            raise StampError(f'stamp {stamp_ns * 1e-9:.9f} s does not follow the previous one '
                             f'({self.last * 1e-9:.9f} s)')
        raise StampError(f'stamp {stamp_ns * 1e-9:.9f} s is {d / p:.3g} periods ahead of the '
                         f'previous one ({self.last * 1e-9:.9f} s, period {p * 1e-9:.3g} s; '
                         f'limit {self.max_ahead:g} periods)')

    def accept(self, stamp_ns: int):
        """Commit a stamp that check() let through and whose sample was used."""
        stamp_ns = int(stamp_ns)
        if self.last is not None:
            self._incs = (self._incs + [stamp_ns - self.last])[-15:]
        self.last = stamp_ns
        self._cand = []


class RunMonitor:
    """Consecutive implausible samples: a run of `limit` of them is an error."""

    def __init__(self, limit: int):
        if limit < 1:
            raise ValueError(f'the run limit must be >= 1, got {limit}')
        self.limit = int(limit)
        self.run = 0
        self.errors = 0          # runs that reached the limit
        self.in_error = False

    def bad(self) -> bool:
        """Count one; True exactly when the run reaches the limit."""
        self.run += 1
        if self.run == self.limit:
            self.errors += 1
            self.in_error = True
            return True
        return False

    def good(self):
        self.run = 0
        self.in_error = False

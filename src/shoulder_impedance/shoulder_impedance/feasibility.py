"""Can the actuators deliver a reference? Its torque through the dynamics, at the poses it visits.

A reference theta_d(t) (a CubicTrajectory) demands, with no external torque and no error, the
generalized torque of the model (seed eq. 14)
    tau(t) = M(theta_d) theta_d_ddot + V(theta_d, theta_d_dot) + G(theta_d),
which the four actuators must realise: F = the force distribution of tau
(shoulder_impedance.distribution: minimum norm, shifted along the null space if that keeps
every force within the limits). A reference is feasible if at every sample these forces stay
within `margin` times the force limits (default 0.8: the remaining 20 % are for the feedback
terms B_D e_dot + K_D e, the compensation of the measured contact torque and the
force-lag pre-compensation).

Sampling: on each segment [t_k, t_k+1] of length h the cubic's acceleration is linear in t, so
its extremes are at the segment ends, which are always sampled; in between, samples every
`max_step` (20 ms), at least `min_per_segment` (16) and at most `max_per_segment` (200) per
segment (a long segment is slow, its torque changes little between samples). The torque
between two samples differs from theirs by at most the change of M, V, G over the pose change
of one step, which the margin covers.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from shoulder_impedance.distribution import ForceDistribution
from shoulder_impedance.trajectory import CubicTrajectory
from shoulder_kinematics.dynamics import ShoulderDynamics


@dataclass(frozen=True)
class Feasibility:
    feasible: bool
    peak_force: float        # the largest |F_i| of the distributed forces over the samples [N]
    peak_time: float         # when [s]
    peak_actuator: int       # 1..4
    allowed: float           # margin * the force limit on the side of the peak [N]
    samples: int
    reason: str              # '' if feasible


class ReferenceFeasibility:
    def __init__(self, dynamics: ShoulderDynamics, force_limits, *, margin: float = 0.8,
                 max_step: float = 0.02, min_per_segment: int = 16, max_per_segment: int = 200):
        if not 0.0 < margin <= 1.0:
            raise ValueError(f'margin must be in (0, 1], got {margin}')
        self.dynamics = dynamics
        self.f_min, self.f_max = (float(x) for x in force_limits)
        self.margin = float(margin)
        self.max_step = float(max_step)
        self.min_per_segment = int(min_per_segment)
        self.max_per_segment = int(max_per_segment)
        self.distribution = ForceDistribution(dynamics.kinematics,
                                              (margin * self.f_min, margin * self.f_max))

    def sample_times(self, traj: CubicTrajectory, t_from: float | None = None) -> np.ndarray:
        """The sample times: both ends of every segment and the interior points (see above)."""
        times = traj.times
        ts = [times[:1]]
        for t0, t1 in zip(times[:-1], times[1:]):
            n = min(max(math.ceil((t1 - t0) / self.max_step), self.min_per_segment),
                    self.max_per_segment)
            ts.append(np.linspace(t0, t1, n + 1)[1:])      # t0 is the previous segment's end
        out = np.concatenate(ts)
        if t_from is not None:
            out = out[out >= t_from]
        return out

    def torque(self, traj: CubicTrajectory, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(theta_d, tau) at t: tau = M theta_d_ddot + V + G of the reference itself.

        Inside the trajectory (not at its ends, where sample() holds) the one-sided limit at
        a knot is used: the acceleration of the segment that starts (or ends) there.
        """
        times = traj.times
        eps = 1e-9 * max(1.0, abs(t))
        if t >= times[-1]:
            t = times[-1] - eps if times.size > 1 else t
        elif t <= times[0]:
            t = times[0] + eps if times.size > 1 else t
        s = traj.sample(t)
        m, v, g = self.dynamics.model(s.position, s.velocity)
        return s.position, m @ s.acceleration + v + g

    def check(self, traj: CubicTrajectory, t_from: float | None = None) -> Feasibility:
        peak, peak_t, peak_i, allowed = 0.0, float(traj.times[0]), 1, self.margin * self.f_max
        ts = self.sample_times(traj, t_from)
        lo, hi = self.distribution.f_min, self.distribution.f_max
        for t in ts:
            theta, tau = self.torque(traj, float(t))
            f = self.distribution.minimum_norm(theta, tau)
            if f.min() < lo or f.max() > hi:
                # outside the margin: the null-space shift with the smallest peak force
                # within margin x the limits (distribution.minimax_shift), if there is one
                d = self.distribution.distribute(theta, tau)
                if d.saturated:
                    j = int(np.argmax(np.abs(f)))
                    return Feasibility(
                        False, float(abs(f[j])), float(t), j + 1,
                        self.margin * abs(self.f_max if f[j] > 0 else self.f_min), ts.size,
                        f'too fast for the actuators: at t = {t:.4g} s it needs '
                        f'{f[j]:.4g} N on actuator_{j + 1} (minimum-norm forces '
                        f'{np.round(f, 1).tolist()} N; no distribution keeps all four within '
                        f'{self.margin:g} x the force limits [{self.f_min:g}, {self.f_max:g}] '
                        f'N); slow it down')
                f = d.forces
            i = int(np.argmax(np.abs(f)))
            if abs(f[i]) > peak:
                peak, peak_t, peak_i = float(abs(f[i])), float(t), i + 1
                allowed = self.margin * (self.f_max if f[i] > 0 else -self.f_min)
        return Feasibility(True, peak, peak_t, peak_i, allowed, ts.size, '')

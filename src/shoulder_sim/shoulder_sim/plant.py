"""The simulated Hydraulic Shoulder (pure library; the plant node is its ROS adapter).

State: orientation theta, rate theta_dot and the four actuator forces F. Between two control
samples the commanded forces are held (zero-order hold), clipped at the description's force
limits, and reach the platform through a first-order force loop (time constant
1 / (2 pi force_bandwidth); 0 bandwidth disables it). The rigid-body dynamics of
shoulder_kinematics (seed eq. 14) are integrated by fixed-step RK4 with `substeps` steps per
control period. The actuator end stops (length_limits) act as stiff spring-dampers along the
actuator. Sensors: LVDT lengths and Hall-effect forces with seeded Gaussian noise (switchable).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shoulder_description import ShoulderParameters
from shoulder_kinematics.dynamics import ShoulderDynamics, solve_spd3


@dataclass(frozen=True)
class SensorSample:
    lengths: np.ndarray      # LVDT [m]
    forces: np.ndarray       # Hall-effect [N]


class PlantSimulator:
    def __init__(self, params: ShoulderParameters, *, substeps: int = 2,
                 actuator_dynamics: bool = True, noise: bool = False, seed: int = 0,
                 end_stop_stiffness: float = 2.0e6, end_stop_damping: float = 2.0e3,
                 theta0=(0.0, 0.0, 0.0)):
        if substeps < 1:
            raise ValueError(f'substeps must be >= 1, got {substeps}')
        self.params = params
        self.dynamics = ShoulderDynamics(params)
        self.kin = self.dynamics.kinematics
        self.substeps = int(substeps)
        self.tau_f = params.force_time_constant if actuator_dynamics else 0.0
        self.f_min, self.f_max = params.force_limits
        self.l_min, self.l_max = params.length_limits
        self.k_stop, self.c_stop = float(end_stop_stiffness), float(end_stop_damping)
        self.noise = bool(noise)
        self.rng = np.random.default_rng(seed)
        self.theta = np.array(theta0, dtype=float)
        self.theta_dot = np.zeros(3)
        self.forces = np.zeros(4)       # actual actuator forces
        self.time = 0.0
        self.end_stop_active = False
        self.saturated = False

    def reset(self, theta, theta_dot=(0.0, 0.0, 0.0), forces=(0.0, 0.0, 0.0, 0.0), time=0.0):
        self.theta = np.array(theta, dtype=float)
        self.theta_dot = np.array(theta_dot, dtype=float)
        self.forces = np.array(forces, dtype=float)
        self.time = float(time)

    def _derivative(self, theta, theta_dot, forces, f_cmd, tau_e):
        ls, _, jt = self.kin._jacobians(float(theta[0]), float(theta[1]), float(theta[2]))
        j = np.array(jt)
        f_total = forces.copy()
        stop = False
        if self.k_stop > 0.0:
            l_dot = j @ theta_dot
            for i, li in enumerate(ls):
                if li > self.l_max:
                    f_total[i] -= self.k_stop * (li - self.l_max) + self.c_stop * max(l_dot[i], 0.0)
                    stop = True
                elif li < self.l_min:
                    f_total[i] += self.k_stop * (self.l_min - li) - self.c_stop * min(l_dot[i], 0.0)
                    stop = True
        tau = j.T @ f_total                          # (dl/dtheta)^T F, seed eq. 15
        m, v, g = self.dynamics.model(theta, theta_dot)
        theta_ddot = solve_spd3(m, tau - v - g - tau_e)   # seed eq. 14
        f_dot = (f_cmd - forces) / self.tau_f if self.tau_f > 0.0 else np.zeros(4)
        return theta_dot, theta_ddot, f_dot, stop

    def step(self, force_command, tau_e, dt: float) -> None:
        """Advance by dt [s] holding force_command [N] and generalized tau_e [N m]."""
        f_cmd = np.clip(np.asarray(force_command, dtype=float), self.f_min, self.f_max)
        self.saturated = bool(np.any(f_cmd != np.asarray(force_command, dtype=float)))
        tau_e = np.asarray(tau_e, dtype=float)
        if self.tau_f <= 0.0:
            self.forces = f_cmd.copy()
        h = dt / self.substeps
        th, thd, f = self.theta, self.theta_dot, self.forces
        stop_any = False
        for _ in range(self.substeps):
            k1 = self._derivative(th, thd, f, f_cmd, tau_e)
            k2 = self._derivative(th + 0.5 * h * k1[0], thd + 0.5 * h * k1[1],
                                  f + 0.5 * h * k1[2], f_cmd, tau_e)
            k3 = self._derivative(th + 0.5 * h * k2[0], thd + 0.5 * h * k2[1],
                                  f + 0.5 * h * k2[2], f_cmd, tau_e)
            k4 = self._derivative(th + h * k3[0], thd + h * k3[1], f + h * k3[2], f_cmd, tau_e)
            th = th + (h / 6.0) * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            thd = thd + (h / 6.0) * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
            f = f + (h / 6.0) * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2])
            stop_any = stop_any or k1[3]
        if self.tau_f <= 0.0:
            f = f_cmd.copy()
        self.theta, self.theta_dot, self.forces = th, thd, f
        self.end_stop_active = stop_any
        self.time += dt

    def sense(self) -> SensorSample:
        lengths = self.kin.lengths(self.theta)
        forces = self.forces.copy()
        if self.noise:
            lengths = lengths + self.rng.normal(0.0, self.params.length_noise_rms, 4)
            forces = forces + self.rng.normal(0.0, self.params.force_noise_rms, 4)
        return SensorSample(lengths, forces)

    def energy(self) -> float:
        return (self.dynamics.kinetic_energy(self.theta, self.theta_dot)
                + self.dynamics.potential_energy(self.theta))


def hold_force(params: ShoulderParameters, theta) -> np.ndarray:
    """Minimum-norm actuator forces that balance gravity at theta (for a quiet start) [N]."""
    dyn = ShoulderDynamics(params)
    j = dyn.kinematics.jacobian_theta(theta)
    return j @ np.linalg.solve(j.T @ j, dyn.gravity(theta))




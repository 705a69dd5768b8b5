"""
The mock machine behind the driver template's I/O (`fake_hardware: true`).

Simple and deterministic, as ros2_control's mock components: the description's rigid body
under a first-order force loop (RK4, two steps per period) and, in the safe state, rigid oil
columns that hold the platform where it is. No end stops, no noise, no hydraulics (those are
shoulder_sim's plant). See docs/writing_a_driver.md.
"""
from __future__ import annotations

import numpy as np
from shoulder_kinematics.dynamics import hold_force, rk4_step_flat, ShoulderDynamics

SUBSTEPS = 2


class MockMachine:
    def __init__(self, params, theta0, period: float, torque=(0.0, 0.0, 0.0),
                 torque_start: float = 0.0):
        """
        params: the robot description.

        theta0 [rad]; period [s] of one write/safe_state; torque: a generalized external torque [N
        m] acting from torque_start [s] of the mock's time on.
        """
        self.dynamics = ShoulderDynamics(params)
        self.kin = self.dynamics.kinematics
        self.tau_f = params.force_time_constant
        self.f_min, self.f_max = params.force_limits
        self.period = float(period)
        self.theta = np.array(theta0, dtype=float)
        self.theta_dot = np.zeros(3)
        self.forces = hold_force(params, self.theta)
        self.torque = np.array(torque, dtype=float)
        self.torque_start = float(torque_start)
        self.time = 0.0
        self.holding = False
        self.held_forces = self.forces.copy()
        self.hold()

    def tau_e(self) -> np.ndarray:
        return self.torque if self.time >= self.torque_start else np.zeros(3)

    def lengths(self) -> np.ndarray:
        return self.kin.lengths(self.theta)

    # ------------------------------------------------------------------ the I/O
    def hold(self):
        """Centre the valves now: lock the platform where it is."""
        if not self.holding:
            self.holding = True
            self.held_forces = self.forces.copy()
        self.theta_dot = np.zeros(3)
        self._balance()

    def step_hold(self):
        """One period held."""
        self.time += self.period
        self.hold()

    def step(self, force_command):
        """One period driven by the set-points [N] (clipped at the force limits)."""
        f_cmd = np.clip(np.asarray(force_command, dtype=float), self.f_min, self.f_max).tolist()
        self.holding = False
        tau_e = self.tau_e().tolist()
        h = self.period / SUBSTEPS
        tau_f = self.tau_f

        def derivative(y):      # y: theta, theta_dot, forces, as floats (rk4_step_flat)
            th, thd, f = y[:3], y[3:6], y[6:]
            _, _, jt = self.kin.jacobians_floats(*th)
            acc = self.dynamics.forward_dynamics_floats(th, thd, jt, f, tau_e)    # eq. 14
            return [*thd, *acc, *((c - fi) / tau_f for c, fi in zip(f_cmd, f))], False
        y = [*self.theta.tolist(), *self.theta_dot.tolist(), *self.forces.tolist()]
        for _ in range(SUBSTEPS):
            y, _ = rk4_step_flat(derivative, y, h)
        self.theta, self.theta_dot = np.array(y[:3]), np.array(y[3:6])
        self.forces = np.array(y[6:])
        self.time += self.period

    def _balance(self):
        j = self.kin.jacobian_theta(self.theta)
        load = self.dynamics.gravity(self.theta) + self.tau_e()
        f0 = self.held_forces
        self.forces = f0 - j @ np.linalg.solve(j.T @ j, j.T @ f0 - load)

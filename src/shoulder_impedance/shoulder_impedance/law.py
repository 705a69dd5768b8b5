"""The torque-based impedance control law of the seed paper, in one place.

Target impedance (seed eq. 17), with e = theta_d - theta (eq. 18):
    M_D e_ddot + B_D e_dot + K_D e = tau_e
Control law (eqs. 19-20), M, V, G the model of eq. 14:
    tau = u + V(theta, theta_dot) + G(theta) + tau_e                      (19)
    u   = M(theta) M_D^-1 (M_D theta_d_ddot + B_D e_dot + K_D e - tau_e)  (20)
Substituted into eq. 14 this gives the closed loop (eq. 21)
    M_D e_ddot + B_D e_dot + K_D e = tau_e,
whose residual M_D e_ddot + B_D e_dot + K_D e - tau_e is the paper's "impedance variation".

All torques are generalized (conjugate to theta_dot, see shoulder_kinematics.rotation);
tau_e has the sign of eq. 14 (a positive tau_e drives theta negative).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shoulder_kinematics.dynamics import ShoulderDynamics
from shoulder_impedance.distribution import ForceDistribution, Distribution
from shoulder_impedance.gains import TargetImpedance


@dataclass(frozen=True)
class ControlOutput:
    tau: np.ndarray           # generalized torque demanded by eq. 19 [N m]
    forces: np.ndarray        # four actuator forces realising tau [N]
    saturated: bool           # True if the forces had to be clipped at the limits
    error: np.ndarray         # e = theta_d - theta [rad]
    error_rate: np.ndarray    # e_dot [rad/s]


def impedance_residual(target: TargetImpedance, e, e_dot, e_ddot, tau_e) -> np.ndarray:
    """Residual of eq. 21: M_D e_ddot + B_D e_dot + K_D e - tau_e [N m]."""
    return (target.inertia @ np.asarray(e_ddot, float) + target.damping @ np.asarray(e_dot, float)
            + target.stiffness @ np.asarray(e, float) - np.asarray(tau_e, float))


class ImpedanceLaw:
    """Eqs. 19-20 on the model, followed by the force distribution over the four actuators."""

    def __init__(self, dynamics: ShoulderDynamics, target: TargetImpedance,
                 distribution: ForceDistribution | None = None):
        self.dynamics = dynamics
        self.target = target
        self.distribution = distribution or ForceDistribution(
            dynamics.kinematics, dynamics.params.force_limits)

    def torque(self, theta, theta_dot, theta_d, theta_d_dot, theta_d_ddot, tau_e):
        """(tau, e, e_dot) from eqs. 18-20."""
        theta = np.asarray(theta, float)
        theta_dot = np.asarray(theta_dot, float)
        tau_e = np.asarray(tau_e, float)
        e = np.asarray(theta_d, float) - theta                               # eq. 18
        e_dot = np.asarray(theta_d_dot, float) - theta_dot
        m, v, g = self.dynamics.model(theta, theta_dot)
        t = self.target
        u = m @ (t.inertia_inv @ (t.inertia @ np.asarray(theta_d_ddot, float)
                                  + t.damping @ e_dot + t.stiffness @ e - tau_e))  # eq. 20
        tau = u + v + g + tau_e                                              # eq. 19
        return tau, e, e_dot

    def compute(self, theta, theta_dot, theta_d, theta_d_dot, theta_d_ddot, tau_e) -> ControlOutput:
        tau, e, e_dot = self.torque(theta, theta_dot, theta_d, theta_d_dot, theta_d_ddot, tau_e)
        dist: Distribution = self.distribution.distribute(theta, tau)
        return ControlOutput(tau=tau, forces=dist.forces, saturated=dist.saturated,
                             error=e, error_rate=e_dot)

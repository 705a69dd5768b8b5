"""
The driver template's mock machine (no ROS): eq. 14 under a first-order force loop, and its hold.

The reference is a classical RK4 written here, with the mock's step, over eq. 14 through the
library's numpy forms (actuator_torque, forward_dynamics): the mock's float stages, its J^T F,
its signs and its force loop must give the same state to rounding.
"""
from __future__ import annotations

import numpy as np
import pytest
from shoulder_description import load_parameters
from shoulder_hardware.mock_machine import MockMachine, SUBSTEPS
from shoulder_kinematics.dynamics import hold_force, ShoulderDynamics

PERIOD = 0.002                 # [s] 500 Hz
STEPS = 100                    # 0.2 s
TORQUE = (0.3, -0.4, 0.1)      # [N m] generalized, from t = 0
EPS = np.finfo(float).eps


@pytest.fixture(scope='module')
def params():
    return load_parameters()


def test_mock_step_integrates_eq_14_with_the_force_loop(params):
    theta0 = np.array([0.05, -0.03, 0.02])
    mock = MockMachine(params, theta0, PERIOD, torque=TORQUE)
    command = hold_force(params, theta0) + np.array([3.0, -2.0, 1.0, 0.5])
    dyn = ShoulderDynamics(params)
    tau_f = params.force_time_constant

    def rhs(x):
        th, thd, f = x[:3], x[3:6], x[6:]
        acc = dyn.forward_dynamics(th, thd, dyn.actuator_torque(th, f), np.array(TORQUE))
        return np.concatenate([thd, acc, (command - f) / tau_f])

    x = np.concatenate([theta0, np.zeros(3), mock.forces])
    h = PERIOD / SUBSTEPS
    for _ in range(STEPS):
        mock.step(command)
        for _ in range(SUBSTEPS):
            k1 = rhs(x)
            k2 = rhs(x + 0.5 * h * k1)
            k3 = rhs(x + 0.5 * h * k2)
            k4 = rhs(x + h * k3)
            x = x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    moved = np.abs(x[:3] - theta0).max()
    assert moved > 1e-2                             # the commands and the torque move it
    # the same arithmetic in another order: a few ulps per stage, 4 stages per substep
    stages = 4 * SUBSTEPS * STEPS
    np.testing.assert_allclose(mock.theta, x[:3], rtol=0, atol=8 * stages * EPS)
    np.testing.assert_allclose(mock.theta_dot, x[3:6], rtol=0,
                               atol=8 * stages * EPS * np.abs(x[3:6]).max())
    np.testing.assert_allclose(mock.forces, x[6:], rtol=0,
                               atol=8 * stages * EPS * np.abs(x[6:]).max())
    assert mock.time == pytest.approx(STEPS * PERIOD)


def test_hold_keeps_the_platform_and_balances_the_load(params):
    theta0 = np.array([0.05, -0.03, 0.02])
    mock = MockMachine(params, theta0, PERIOD, torque=TORQUE)
    for _ in range(10):
        mock.step(mock.forces + 50.0)
    mock.hold()
    where = mock.theta.copy()
    for _ in range(10):
        mock.step_hold()
    np.testing.assert_array_equal(mock.theta, where)
    assert not mock.theta_dot.any()
    # the held forces balance gravity and the torque: J^T F = G + tau_e
    dyn = ShoulderDynamics(params)
    scale = np.abs(mock.forces).max() * np.abs(dyn.kinematics.jacobian_theta(where)).max()
    np.testing.assert_allclose(dyn.actuator_torque(where, mock.forces),
                               dyn.gravity(where) + np.array(TORQUE), rtol=0,
                               atol=64 * np.finfo(float).eps * scale)

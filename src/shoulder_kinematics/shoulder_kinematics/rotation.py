"""
Orientation conventions of the whole stack, stated once (docs/conventions.md).

* Generalized coordinates theta = (theta_x, theta_y, theta_z) [rad], in that order everywhere
  (arrays, message fields x/y/z, joint names theta_x..theta_z).
* R = Rz(theta_z) Ry(theta_y) Rx(theta_x) (seed eq. 2): rotations about the fixed base axes.
* Angular velocity in the base frame: omega = E(theta) theta_dot.
* Torque coordinates: a *generalized* torque tau_theta is conjugate to theta_dot (power
  tau_theta . theta_dot); a *base-frame* torque tau_base [N m about C, base axes] is conjugate to
  omega. They convert in exactly one place, here: tau_theta = E(theta)^T tau_base.
  The dynamics, the impedance law and the scenarios use generalized torques; the
  `external_torque` topic carries a base-frame torque.
"""
from __future__ import annotations

import math

import numpy as np

from shoulder_contract.contract import JOINT_NAMES

# the order of the generalized coordinates: the topic contract's joint names (one definition)
AXES = JOINT_NAMES


def rotation_entries(cx, sx, cy, sy, cz, sz):
    """
    Return the nine entries of R = Rz(theta_z) Ry(theta_y) Rx(theta_x) (seed eq. 2), row-major.

    From the cosines and sines of the three angles.

    The one definition of the convention: rotation_matrix, the kinematics (IK, batched IK,
    Jacobians, FK's normal equations) and the dynamics' gravity term call it; there is no
    inline copy (calling it costs FK nothing measurable: _normal_equations 3.6-3.9 us against
    3.7-4.1 us with the entries written out, same process, interleaved runs).
    test_rotation_definition checks every user against it. Works on floats and, element-wise,
    on numpy arrays (the batched IK).
    """
    return (cz * cy, cz * sy * sx - sz * cx, cz * sy * cx + sz * sx,
            sz * cy, sz * sy * sx + cz * cx, sz * sy * cx - cz * sx,
            -sy, cy * sx, cy * cx)


def rotation_matrix(theta) -> np.ndarray:
    """R = Rz(theta_z) Ry(theta_y) Rx(theta_x) (seed eq. 2), 3x3."""
    tx, ty, tz = float(theta[0]), float(theta[1]), float(theta[2])
    return np.array(rotation_entries(math.cos(tx), math.sin(tx), math.cos(ty), math.sin(ty),
                                     math.cos(tz), math.sin(tz))).reshape(3, 3)


def angles_from_rotation(r) -> np.ndarray:
    """Inverse of rotation_matrix for |theta_y| < pi/2: (theta_x, theta_y, theta_z)."""
    r = np.asarray(r, dtype=float)
    ty = math.asin(max(-1.0, min(1.0, -r[2, 0])))
    tx = math.atan2(r[2, 1], r[2, 2])
    tz = math.atan2(r[1, 0], r[0, 0])
    return np.array([tx, ty, tz])


def euler_rate_matrix(theta) -> np.ndarray:
    """
    E(theta) with omega (base frame) = E(theta) theta_dot, for R = Rz Ry Rx.

    omega = theta_z_dot z0 + theta_y_dot Rz y0 + theta_x_dot Rz Ry x0.
    """
    ty, tz = float(theta[1]), float(theta[2])
    cy, sy = math.cos(ty), math.sin(ty)
    cz, sz = math.cos(tz), math.sin(tz)
    return np.array([
        [cz * cy, -sz, 0.0],
        [sz * cy, cz, 0.0],
        [-sy, 0.0, 1.0],
    ])


def euler_rate_matrix_dot(theta, theta_dot) -> np.ndarray:
    """dE/dt along (theta, theta_dot)."""
    ty, tz = float(theta[1]), float(theta[2])
    dy, dz = float(theta_dot[1]), float(theta_dot[2])
    cy, sy = math.cos(ty), math.sin(ty)
    cz, sz = math.cos(tz), math.sin(tz)
    return np.array([
        [-sz * cy * dz - cz * sy * dy, -cz * dz, 0.0],
        [cz * cy * dz - sz * sy * dy, -sz * dz, 0.0],
        [-cy * dy, 0.0, 0.0],
    ])


def body_rate_matrix(theta) -> np.ndarray:
    """E_b(theta) = R^T E: body-frame angular velocity omega_b = E_b theta_dot."""
    tx, ty = float(theta[0]), float(theta[1])
    cx, sx = math.cos(tx), math.sin(tx)
    cy, sy = math.cos(ty), math.sin(ty)
    return np.array([
        [1.0, 0.0, -sy],
        [0.0, cx, sx * cy],
        [0.0, -sx, cx * cy],
    ])


def body_rate_matrix_dot(theta, theta_dot) -> np.ndarray:
    """dE_b/dt along (theta, theta_dot)."""
    tx, ty = float(theta[0]), float(theta[1])
    dx, dy = float(theta_dot[0]), float(theta_dot[1])
    cx, sx = math.cos(tx), math.sin(tx)
    cy, sy = math.cos(ty), math.sin(ty)
    return np.array([
        [0.0, 0.0, -cy * dy],
        [0.0, -sx * dx, cx * cy * dx - sx * sy * dy],
        [0.0, -cx * dx, -sx * cy * dx - cx * sy * dy],
    ])


def generalized_from_base_torque(theta, tau_base) -> np.ndarray:
    """tau_theta = E(theta)^T tau_base: the one conversion between torque coordinates."""
    return euler_rate_matrix(theta).T @ np.asarray(tau_base, dtype=float)


def base_from_generalized_torque(theta, tau_theta) -> np.ndarray:
    """
    tau_base = E(theta)^-T tau_theta (E is invertible for |theta_y| < pi/2).

    Solved in closed form (every sample of the hardware side converts a torque): with E of
    euler_rate_matrix, the third row of E^T x = t gives x_z = t_z; the first two rows are a
    rotation by theta_z of (cz x_x + sz x_y, -sz x_x + cz x_y) = ((t_x + sy x_z) / cy, t_y).
    """
    ty, tz = float(theta[1]), float(theta[2])
    cy, sy = math.cos(ty), math.sin(ty)
    cz, sz = math.cos(tz), math.sin(tz)
    tx_, ty_, tz_ = (float(v) for v in tau_theta)
    a = (tx_ + sy * tz_) / cy
    return np.array([cz * a - sz * ty_, sz * a + cz * ty_, tz_])


def quaternion_from_angles(theta) -> np.ndarray:
    """Return the unit quaternion (x, y, z, w) of R(theta) = Rz Ry Rx (ROS field order)."""
    hx, hy, hz = 0.5 * float(theta[0]), 0.5 * float(theta[1]), 0.5 * float(theta[2])
    cx, sx = math.cos(hx), math.sin(hx)
    cy, sy = math.cos(hy), math.sin(hy)
    cz, sz = math.cos(hz), math.sin(hz)
    # q = qz * qy * qx
    w = cz * cy * cx + sz * sy * sx
    x = cz * cy * sx - sz * sy * cx
    y = cz * sy * cx + sz * cy * sx
    z = sz * cy * cx - cz * sy * sx
    return np.array([x, y, z, w])


def rotation_from_quaternion(q) -> np.ndarray:
    """Rotation matrix of a unit quaternion (x, y, z, w)."""
    x, y, z, w = (float(v) for v in q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def _swing_twist(theta):
    """Return cos(tilt), the half angles' cosines and sines and R's quaternion (w, z)."""
    tx, ty, tz = float(theta[0]), float(theta[1]), float(theta[2])
    hx, hy, hz = 0.5 * tx, 0.5 * ty, 0.5 * tz
    cx, sx, cy, sy, cz, sz = (math.cos(hx), math.sin(hx), math.cos(hy), math.sin(hy),
                              math.cos(hz), math.sin(hz))
    w = cz * cy * cx + sz * sy * sx
    z = sz * cy * cx - cz * sy * sx
    return math.cos(tx) * math.cos(ty), (cx, sx, cy, sy, cz, sz), w, z


def _angles(c, w, z) -> tuple[float, float]:
    """Return (tilt, twist) from cos(tilt) and the quaternion's (w, z) (_swing_twist)."""
    if w < 0.0:                      # q and -q are one rotation: the twist in (-pi, pi]
        w, z = -w, -z
    return math.acos(max(-1.0, min(1.0, c))), 2.0 * math.atan2(z, w)


def tilt_twist_angles(theta) -> tuple[float, float]:
    """Return the tilt and the twist of R(theta) [rad] (tilt_twist without the gradients)."""
    c, _, w, z = _swing_twist(theta)
    return _angles(c, w, z)


def tilt_twist(theta) -> tuple[float, float, np.ndarray, np.ndarray]:
    """
    Return the tilt and the twist of R(theta), and their gradients in theta.

    The tilt is the angle between the body z axis and the base z axis, acos(R33) =
    acos(cos theta_x cos theta_y); the twist is the rotation about the body z axis in the
    swing-twist decomposition R = R_swing R_twist (R_swing tilts z about a horizontal axis,
    R_twist turns about body z): 2 atan2(q_z, q_w) of R's quaternion. The passive joint's
    range is a cone of the tilt and a band of the twist (shoulder_description passive_joint).
    Gradients: d tilt / d theta and d twist / d theta (3 each); the tilt's is zero at tilt 0.
    """
    c, (cx, sx, cy, sy, cz, sz), w, z = _swing_twist(theta)
    tilt, twist = _angles(c, w, z)
    tx, ty = float(theta[0]), float(theta[1])
    st = math.sin(tilt)
    d_tilt = (np.zeros(3) if st < 1e-12 else
              np.array([math.sin(tx) * math.cos(ty), math.cos(tx) * math.sin(ty), 0.0]) / st)
    dw = 0.5 * np.array([-cz * cy * sx + sz * sy * cx, -cz * sy * cx + sz * cy * sx,
                         -sz * cy * cx + cz * sy * sx])
    dz = 0.5 * np.array([-sz * cy * sx - cz * sy * cx, -sz * sy * cx - cz * cy * sx,
                         cz * cy * cx + sz * sy * sx])
    if w < 0.0:
        w, z, dw, dz = -w, -z, -dw, -dz
    d_twist = 2.0 * (w * dz - z * dw) / (w * w + z * z)
    return tilt, twist, d_tilt, d_twist

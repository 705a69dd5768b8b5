"""
Rigid-body dynamics of the moving body in the generalized coordinates theta (seed eqs. 10-16).

M(theta) theta_ddot + V(theta, theta_dot) + G(theta) = tau - tau_e (eq. 14), with the
description's mass, centre of mass and inertia about C plus an optional rigid payload
(shoulder_kinematics.payload); tau = (dl/dtheta)^T F. All torques are generalized
(shoulder_kinematics.rotation); tau_e is the torque the platform exerts on its environment.
See docs/conventions.md and docs/controller.md (payload).
"""
from __future__ import annotations

import math

import numpy as np

from shoulder_description import ShoulderParameters
from shoulder_kinematics.kinematics import ShoulderKinematics
from shoulder_kinematics.payload import Inertial, Payload
from shoulder_kinematics.rotation import (body_rate_matrix, body_rate_matrix_dot,
                                          rotation_entries, rotation_matrix)


class ShoulderDynamics:

    def __init__(self, params: ShoulderParameters, kinematics: ShoulderKinematics | None = None,
                 payload: Payload | Inertial | None = None):
        """
        Model the moving body of `params`, plus `payload` (None: none).

        payload: a Payload on the platform, or its Inertial parameters about C; set_payload
        changes it later.
        """
        self.params = params
        self.kinematics = kinematics if kinematics is not None else ShoulderKinematics(params)
        self.body = Inertial.of_body(params.mass, np.array(params.com_body),
                                     np.asarray(params.inertia_com, float))
        self._g = np.array(params.gravity)
        self._g_list = [float(x) for x in self._g]
        self.set_payload(payload)

    def set_payload(self, payload: Payload | Inertial | None):
        """Model the body with `payload` from now on (a Payload, its Inertial, or None)."""
        if isinstance(payload, Payload):
            payload = payload.inertial(self.params.passive_limb_length)
        self.payload = payload if payload is not None else Inertial.zero()
        total = self.body + self.payload
        self.total = total
        self._i_c = np.array(total.inertia_c, float)
        self._mc = np.array(total.first_moment, float)      # m c, body frame
        self._i_list = [[float(x) for x in row] for row in self._i_c]
        self._mc_list = [float(x) for x in self._mc]

    # ------------------------------------------------------------------ model terms
    def model(self, theta, theta_dot):
        """Return (M, V, G) at (theta, theta_dot) as numpy arrays (model_floats)."""
        (m00, m01, m02, m11, m12, m22), v, g = self.model_floats(theta, theta_dot)
        return (np.array([[m00, m01, m02], [m01, m11, m12], [m02, m12, m22]]), np.array(v),
                np.array(g))

    def model_floats(self, theta, theta_dot):
        """
        (M, V, G) at (theta, theta_dot) as floats: M's upper triangle row by row, V, G.

        Written out in floats (the numpy form of the same formulas is mass_matrix and coriolis
        below; G is _gravity_entries, which gravity shares): this runs every control period
        and in every integrator stage.
        """
        tx, ty, tz = float(theta[0]), float(theta[1]), float(theta[2])
        dx, dy, dz = float(theta_dot[0]), float(theta_dot[1]), float(theta_dot[2])
        cx, sx = math.cos(tx), math.sin(tx)
        cy, sy = math.cos(ty), math.sin(ty)
        cz, sz = math.cos(tz), math.sin(tz)
        (i00, i01, i02), (_, i11, i12), (_, _, i22) = self._i_list
        # E_b columns: e1 = (1, 0, 0), e2 = (0, cx, -sx), e3 = (-sy, sx cy, cx cy)
        e3x, e3y, e3z = -sy, sx * cy, cx * cy
        # I e1, I e2, I e3 (of I e1 = (i00, i01, i02) only the first component is needed)
        a0 = i00
        b0, b1, b2 = i01 * cx - i02 * sx, i11 * cx - i12 * sx, i12 * cx - i22 * sx
        c0 = i00 * e3x + i01 * e3y + i02 * e3z
        c1 = i01 * e3x + i11 * e3y + i12 * e3z
        c2 = i02 * e3x + i12 * e3y + i22 * e3z
        m00 = a0
        m01 = b0
        m02 = c0
        m11 = cx * b1 - sx * b2
        m12 = cx * c1 - sx * c2
        m22 = e3x * c0 + e3y * c1 + e3z * c2
        wx, wy, wz, jx, jy, jz = self._body_rate_and_momentum(cx, sx, cy, sy, dx, dy, dz)
        # E_b_dot theta_dot (see rotation.body_rate_matrix_dot)
        px = -cy * dy * dz
        py = -sx * dx * dy + (cx * cy * dx - sx * sy * dy) * dz
        pz = -cx * dx * dy + (-sx * cy * dx - cx * sy * dy) * dz
        # h = I p + omega_b x (I omega_b)
        hx = i00 * px + i01 * py + i02 * pz + wy * jz - wz * jy
        hy = i01 * px + i11 * py + i12 * pz + wz * jx - wx * jz
        hz = i02 * px + i12 * py + i22 * pz + wx * jy - wy * jx
        v = (hx, cx * hy - sx * hz, e3x * hx + e3y * hy + e3z * hz)
        return ((m00, m01, m02, m11, m12, m22), v,
                self._gravity_entries(cx, sx, cy, sy, cz, sz))

    def _body_rate_and_momentum(self, cx, sx, cy, sy, dx, dy, dz):
        """omega_b = E_b theta_dot and I_C omega_b, in floats (model and the observer's term)."""
        (i00, i01, i02), (_, i11, i12), (_, _, i22) = self._i_list
        wx = dx - sy * dz
        wy = cx * dy + sx * cy * dz
        wz = -sx * dy + cx * cy * dz
        return (wx, wy, wz, i00 * wx + i01 * wy + i02 * wz, i01 * wx + i11 * wy + i12 * wz,
                i02 * wx + i12 * wy + i22 * wz)

    def _gravity_entries(self, cx, sx, cy, sy, cz, sz) -> tuple[float, float, float]:
        """G from the angles' cosines and sines, in floats (gravity and model call it)."""
        # g_body = R^T g, tau_body = (m c) x g_body, G = -E_b^T tau_body
        gx, gy, gz = self._g_list
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = rotation_entries(cx, sx, cy, sy, cz, sz)
        gbx = r00 * gx + r10 * gy + r20 * gz
        gby = r01 * gx + r11 * gy + r21 * gz
        gbz = r02 * gx + r12 * gy + r22 * gz
        mcx, mcy, mcz = self._mc_list
        tbx = mcy * gbz - mcz * gby
        tby = mcz * gbx - mcx * gbz
        tbz = mcx * gby - mcy * gbx
        return -tbx, -(cx * tby - sx * tbz), -(-sy * tbx + sx * cy * tby + cx * cy * tbz)

    def mass_matrix(self, theta) -> np.ndarray:
        """M(theta), 3x3 symmetric positive definite [kg m^2]."""
        eb = body_rate_matrix(theta)
        return eb.T @ self._i_c @ eb

    def coriolis(self, theta, theta_dot) -> np.ndarray:
        """V(theta, theta_dot): Coriolis and centrifugal generalized torques [N m]."""
        eb = body_rate_matrix(theta)
        td = np.asarray(theta_dot, dtype=float)
        wb = eb @ td
        return eb.T @ (self._i_c @ (body_rate_matrix_dot(theta, td) @ td)
                       + np.cross(wb, self._i_c @ wb))

    def mass_matrix_dot(self, theta, theta_dot) -> np.ndarray:
        """dM/dt along (theta, theta_dot): E_b_dot^T I_C E_b + E_b^T I_C E_b_dot [kg m^2/s]."""
        eb = body_rate_matrix(theta)
        ebd = body_rate_matrix_dot(theta, theta_dot)
        a = ebd.T @ self._i_c @ eb
        return a + a.T

    def coriolis_transpose_term(self, theta, theta_dot) -> np.ndarray:
        """
        C^T theta_dot = M_dot theta_dot - V [N m], for the momentum observer.

        Any factorisation V = C theta_dot with M_dot = C + C^T (the skew-symmetry property)
        gives the same C^T theta_dot = M_dot theta_dot - C theta_dot; with eq. 11 and V above
        it is E_b_dot^T I_C omega_b - E_b^T (omega_b x I_C omega_b). It lets the momentum
        p = M theta_dot be propagated without the acceleration:
        p_dot = tau + C^T theta_dot - G - tau_e (from eq. 14). Written out in floats, like
        model (it runs every estimator sample).
        """
        tx, ty = float(theta[0]), float(theta[1])
        cx, sx, cy, sy = math.cos(tx), math.sin(tx), math.cos(ty), math.sin(ty)
        dx, dy, dz = float(theta_dot[0]), float(theta_dot[1]), float(theta_dot[2])
        wx, wy, wz, jx, jy, jz = self._body_rate_and_momentum(cx, sx, cy, sy, dx, dy, dz)
        # u = omega_b x j; E_b_dot^T j - E_b^T u, E_b_dot's rows as in model's p = E_b_dot td
        ux, uy, uz = wy * jz - wz * jy, wz * jx - wx * jz, wx * jy - wy * jx
        return np.array([
            -ux,
            -sx * dx * jy - cx * dx * jz - (cx * uy - sx * uz),
            (-cy * dy * jx + (cx * cy * dx - sx * sy * dy) * jy
             + (-sx * cy * dx - cx * sy * dy) * jz)
            - (-sy * ux + sx * cy * uy + cx * cy * uz)])

    def gravity(self, theta) -> np.ndarray:
        """G(theta) = dU/dtheta [N m]."""
        tx, ty, tz = float(theta[0]), float(theta[1]), float(theta[2])
        return np.array(self._gravity_entries(math.cos(tx), math.sin(tx), math.cos(ty),
                                              math.sin(ty), math.cos(tz), math.sin(tz)))

    # ------------------------------------------------------------------ energy
    def kinetic_energy(self, theta, theta_dot) -> float:
        td = np.asarray(theta_dot, dtype=float)
        return 0.5 * float(td @ self.mass_matrix(theta) @ td)

    def potential_energy(self, theta) -> float:
        """U = -m g . (R c), zero with the centre of mass at C's height [J]."""
        return -float(self._g @ (rotation_matrix(theta) @ self._mc))

    # ------------------------------------------------------------------ actuation
    def actuator_torque(self, theta, forces) -> np.ndarray:
        """Generalized torque of the four actuator forces: tau = (dl/dtheta)^T F [N m]."""
        return self.kinematics.jacobian_theta(theta).T @ np.asarray(forces, dtype=float)

    def forward_dynamics_floats(self, theta, theta_dot, jt, forces, tau_e):
        """
        theta_ddot of eq. 14 in floats: M^-1 ((dl/dtheta)^T F - V - G - tau_e).

        jt: dl/dtheta's four rows (jacobians_floats at theta), forces: the four actuator
        forces [N], tau_e: the generalized torque on the environment [N m]; all sequences of
        floats. forward_dynamics is the numpy form.
        """
        m6, v, g = self.model_floats(theta, theta_dot)
        (a0, a1, a2), (b0, b1, b2), (c0, c1, c2), (d0, d1, d2) = jt
        f0, f1, f2, f3 = forces
        return solve_spd3_floats(m6, (
            a0 * f0 + b0 * f1 + c0 * f2 + d0 * f3 - v[0] - g[0] - tau_e[0],
            a1 * f0 + b1 * f1 + c1 * f2 + d1 * f3 - v[1] - g[1] - tau_e[1],
            a2 * f0 + b2 * f1 + c2 * f2 + d2 * f3 - v[2] - g[2] - tau_e[2]))

    def forward_dynamics(self, theta, theta_dot, tau, tau_e=None) -> np.ndarray:
        """theta_ddot = M^-1 (tau - V - G - tau_e) (seed eq. 14), all generalized torques."""
        m, v, g = self.model(theta, theta_dot)
        rhs = np.asarray(tau, dtype=float) - v - g
        if tau_e is not None:
            rhs = rhs - np.asarray(tau_e, dtype=float)
        return solve_spd3(m, rhs)


def hold_force(params: ShoulderParameters, theta, payload: Payload | None = None) -> np.ndarray:
    """Minimum-norm actuator forces that balance gravity at theta (for a quiet start) [N]."""
    dyn = ShoulderDynamics(params, payload=payload)
    j = dyn.kinematics.jacobian_theta(theta)
    return j @ np.linalg.solve(j.T @ j, dyn.gravity(theta))


def rk4_step(derivative, th, thd, x, h):
    """
    One classical RK4 step of (theta, theta_dot, x) over h.

    derivative(th, thd, x) returns (theta_dot, theta_ddot, x_dot, end_stop). Returns the new state
    and the first stage's end-stop flag.
    """
    k1 = derivative(th, thd, x)
    k2 = derivative(th + 0.5 * h * k1[0], thd + 0.5 * h * k1[1], x + 0.5 * h * k1[2])
    k3 = derivative(th + 0.5 * h * k2[0], thd + 0.5 * h * k2[1], x + 0.5 * h * k2[2])
    k4 = derivative(th + h * k3[0], thd + h * k3[1], x + h * k3[2])
    return (th + (h / 6.0) * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]),
            thd + (h / 6.0) * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1]),
            x + (h / 6.0) * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2]),
            k1[3])


def rk4_step_flat(derivative, y, h):
    """
    One classical RK4 step, as rk4_step, of a state held as a flat list of floats.

    derivative(y) returns (dy/dt as a list, end_stop). Returns the new state (a list) and the
    first stage's end-stop flag. For a hot path whose state is a few floats (the first-order
    plant), where numpy's per-call cost would exceed the arithmetic.
    """
    k1, stop = derivative(y)
    k2, _ = derivative([a + 0.5 * h * b for a, b in zip(y, k1)])
    k3, _ = derivative([a + 0.5 * h * b for a, b in zip(y, k2)])
    k4, _ = derivative([a + h * b for a, b in zip(y, k3)])
    h6 = h / 6.0
    return [a + h6 * (b1 + 2 * b2 + 2 * b3 + b4)
            for a, b1, b2, b3, b4 in zip(y, k1, k2, k3, k4)], stop


def solve_spd3(m, b) -> np.ndarray:
    """Solve m x = b for a symmetric 3x3 m by cofactors (no LAPACK call for 3 unknowns)."""
    (a11, a12, a13), (_, a22, a23), (_, _, a33) = m.tolist()
    return np.array(solve_spd3_floats((a11, a12, a13, a22, a23, a33), b))


def solve_spd3_floats(m6, b) -> tuple[float, float, float]:
    """solve_spd3 with m as its upper triangle row by row (model_floats' M); returns floats."""
    a11, a12, a13, a22, a23, a33 = m6
    b1, b2, b3 = float(b[0]), float(b[1]), float(b[2])
    c11 = a22 * a33 - a23 * a23
    c12 = a13 * a23 - a12 * a33
    c13 = a12 * a23 - a13 * a22
    det = a11 * c11 + a12 * c12 + a13 * c13
    # Sylvester's criterion: all leading principal minors positive
    if not (a11 > 0.0 and a11 * a22 - a12 * a12 > 0.0 and det > 0.0):
        raise np.linalg.LinAlgError(f'matrix is not positive definite (det = {det})')
    c22 = a11 * a33 - a13 * a13
    c23 = a12 * a13 - a11 * a23
    c33 = a11 * a22 - a12 * a12
    return ((c11 * b1 + c12 * b2 + c13 * b3) / det,
            (c12 * b1 + c22 * b2 + c23 * b3) / det,
            (c13 * b1 + c23 * b2 + c33 * b3) / det)

"""
Inverse and forward kinematics and Jacobians of the Hydraulic Shoulder (seed eqs. 4-7).

Lengths l_i = |R u_i - a_i|, the Jacobians dl/domega and dl/dtheta, a closed-form forward
kinematics refined by least squares over the four lengths (its residual measures how
inconsistent they are). Scalar paths use plain floats for speed; the batched IK uses numpy.
See docs/conventions.md.
"""
from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
from shoulder_description import ShoulderParameters
from shoulder_kinematics.rotation import AXES, rotation_entries


class KinematicsError(ValueError):
    """Base class: the input cannot be mapped to a valid answer."""


class InvalidLengthsError(KinematicsError):
    """Lengths that are not four finite positive numbers."""


class UnreachableLengthsError(KinematicsError):
    """Lengths that no orientation of the mechanism produces."""


class OutsideWorkspaceError(KinematicsError):
    """An orientation outside the workspace (each angle within the description's limits)."""


@dataclass(frozen=True)
class FKResult:
    theta: np.ndarray       # (theta_x, theta_y, theta_z) [rad]
    residual: float         # RMS of l(theta) - l_measured over the four actuators [m]
    iterations: int         # Gauss-Newton iterations used (0: closed form only)


def left_null_direction(jacobian) -> np.ndarray:
    """
    Return the unit 4-vector n with n^T J = 0 for a 4x3 J.

    (-1)^i det(J without row i), normalised, sign n[0] >= 0
    (ShoulderKinematics.redundant_direction).
    """
    j = np.asarray(jacobian, dtype=float)
    n = np.array([(-1.0) ** i * np.linalg.det(np.delete(j, i, axis=0)) for i in range(4)])
    n /= np.linalg.norm(n)
    return -n if n[0] < 0.0 else n


class ShoulderKinematics:
    """Kinematics of one mechanism, built from its ShoulderParameters."""

    def __init__(self, params: ShoulderParameters, *, workspace_tolerance: float = 1e-9,
                 max_residual: float = 1e-3):
        """
        workspace_tolerance [rad]: slack on the angle limits for FK results.

        max_residual [m]: FK raises UnreachableLengthsError when the refined fit leaves a larger
        RMS length mismatch (the four lengths disagree by far more than sensor noise).
        """
        self.params = params
        a = params.base_points
        u = params.platform_points
        self._a = [tuple(float(x) for x in row) for row in a]
        self._u = [tuple(float(x) for x in row) for row in u]
        if any(abs(row[2]) > 0.0 for row in self._a) or any(abs(row[0]) > 0.0 for row in self._u):
            raise ValueError('the kinematics assume base points in z = 0 and moving points with '
                             'no x part (seed eqs. 5-6)')
        self._au = [((ax, ay), (uy, uz)) for (ax, ay, _), (_, uy, uz) in zip(self._a, self._u)]
        self._a_np = np.array(a)
        self._u_np = np.array(u)
        self._ld = params.attachment_half_distance
        self._h = params.passive_limb_length - params.attachment_offset
        self._s = params.base_radius * math.sin(params.base_half_angle)
        self._c = params.base_radius * math.cos(params.base_half_angle)
        # |b_i|^2 + |a_i|^2 is the same for all four actuators by symmetry; keep it general.
        self._k = [sum(x * x for x in self._u[i]) + sum(x * x for x in self._a[i])
                   for i in range(4)]
        self.angle_limits = params.angle_limits
        self.workspace_tolerance = float(workspace_tolerance)
        self.max_residual = float(max_residual)
        self.length_limits = params.length_limits

    # ------------------------------------------------------------------ inverse kinematics
    @staticmethod
    def _rot(tx: float, ty: float, tz: float):
        """R (row-major tuple), rotation.rotation_entries."""
        return rotation_entries(math.cos(tx), math.sin(tx), math.cos(ty), math.sin(ty),
                                math.cos(tz), math.sin(tz))

    def _limbs(self, tx: float, ty: float, tz: float):
        """b_i and L_i as float tuples, plus R (row-major)."""
        r = self._rot(tx, ty, tz)
        out = []
        for (ax, ay, az), (ux, uy, uz) in zip(self._a, self._u):
            bx = r[0] * ux + r[1] * uy + r[2] * uz
            by = r[3] * ux + r[4] * uy + r[5] * uz
            bz = r[6] * ux + r[7] * uy + r[8] * uz
            out.append((bx, by, bz, bx - ax, by - ay, bz - az))
        return r, out

    def joint_positions(self, theta) -> tuple[np.ndarray, np.ndarray]:
        """
        Return the actuators' base joints a_i and platform joints b_i = R(theta) u_i [m].

        Both (4, 3), rows in actuator order, in the base frame from C (seed eqs. 4-6); row i of
        b - a is the limb vector L_i, its norm the length `lengths` returns.
        """
        _, limbs = self._limbs(float(theta[0]), float(theta[1]), float(theta[2]))
        return self._a_np.copy(), np.array([(bx, by, bz) for bx, by, bz, *_ in limbs])

    def lengths(self, theta) -> np.ndarray:
        """Actuator lengths l_1..l_4 [m] for orientation theta (seed eqs. 4-7)."""
        _, limbs = self._limbs(float(theta[0]), float(theta[1]), float(theta[2]))
        return np.array([math.sqrt(lx * lx + ly * ly + lz * lz) for _, _, _, lx, ly, lz in limbs])

    def lengths_batch(self, thetas) -> np.ndarray:
        """Lengths for many orientations: thetas (N, 3) -> (N, 4) [m]."""
        th = np.atleast_2d(np.asarray(thetas, dtype=float))
        if th.shape[-1] != 3:
            raise ValueError(f'thetas must have shape (N, 3), got {th.shape}')
        c, s = np.cos(th), np.sin(th)
        r = np.stack(rotation_entries(c[:, 0], s[:, 0], c[:, 1], s[:, 1], c[:, 2], s[:, 2]),
                     axis=-1).reshape(-1, 3, 3)
        b = np.einsum('njk,ik->nij', r, self._u_np)          # (N, 4, 3)
        return np.linalg.norm(b - self._a_np[None, :, :], axis=2)

    # ------------------------------------------------------------------ Jacobians
    def jacobians_floats(self, tx: float, ty: float, tz: float):
        """
        (lengths, dl/domega rows, dl/dtheta rows) as float lists, at (tx, ty, tz) [rad].

        The hot path of FK, the plant's RK4 stages and the plausibility checks (no numpy per
        call; jacobian_omega and jacobian_theta are its numpy form). Uses the structure of
        seed eqs. 5-6: base points lie in z = 0 (so b x s = (a x b) / l) and the moving
        points have no x part.
        """
        cz, sz = math.cos(tz), math.sin(tz)
        # columns 2 and 3 of R; the first column of R is also the first column of E(theta)
        e0, r01, r02, e1, r11, r12, e2, r21, r22 = rotation_entries(
            math.cos(tx), math.sin(tx), math.cos(ty), math.sin(ty), cz, sz)
        ls, jw, jt = [], [], []
        for (ax, ay), (uy, uz) in self._au:
            bx = r01 * uy + r02 * uz
            by = r11 * uy + r12 * uz
            bz = r21 * uy + r22 * uz
            lx, ly = bx - ax, by - ay
            li = math.sqrt(lx * lx + ly * ly + bz * bz)
            inv = 1.0 / li
            wx = ay * bz * inv                  # (a x b) / l  ==  b x s
            wy = -ax * bz * inv
            wz = (ax * by - ay * bx) * inv
            ls.append(li)
            jw.append((wx, wy, wz))
            # times E = [col1(R), (-sz, cz, 0), (0, 0, 1)]
            jt.append((wx * e0 + wy * e1 + wz * e2, cz * wy - sz * wx, wz))
        return ls, jw, jt

    def jacobian_omega(self, theta) -> np.ndarray:
        """dl/domega (4x3) [m/rad]: l_dot = J omega, omega in the base frame (seed eq. 8)."""
        tx, ty, tz = float(theta[0]), float(theta[1]), float(theta[2])
        return np.array(self.jacobians_floats(tx, ty, tz)[1])

    def jacobian_theta(self, theta) -> np.ndarray:
        """dl/dtheta = (dl/domega) E(theta) (4x3) [m/rad]: l_dot = J_theta theta_dot."""
        tx, ty, tz = float(theta[0]), float(theta[1]), float(theta[2])
        return np.array(self.jacobians_floats(tx, ty, tz)[2])

    def conditioning(self, theta) -> float:
        """
        Return the inverse condition number sigma_min / sigma_max of dl/domega.

        0 = singular, 1 = ideal.
        """
        s = np.linalg.svd(self.jacobian_omega(theta), compute_uv=False)
        return float(s[-1] / s[0])

    # ------------------------------------------------------------------ forward kinematics
    def _check_lengths(self, lengths):
        try:
            l1, l2, l3, l4 = (float(x) for x in lengths)
        except (TypeError, ValueError) as exc:
            raise InvalidLengthsError(f'expected four actuator lengths, got {lengths!r}') from exc
        for i, li in enumerate((l1, l2, l3, l4)):
            if not math.isfinite(li):
                raise InvalidLengthsError(f'actuator_{i + 1} length is not finite ({li})')
            if li <= 0.0:
                raise InvalidLengthsError(f'actuator_{i + 1} length must be positive, got {li} m')
        return l1, l2, l3, l4

    def _closed_form(self, l1: float, l2: float, l3: float, l4: float):
        k = self._k
        q1 = 0.5 * (k[0] - l1 * l1)
        q2 = 0.5 * (k[1] - l2 * l2)
        q3 = 0.5 * (k[2] - l3 * l3)
        q4 = 0.5 * (k[3] - l4 * l4)
        s, c, ld, h = self._s, self._c, self._ld, self._h
        # q1 = s A - c B, q2 = -s A - c B, q3 = -s C + c D, q4 = s C + c D with
        # A = -ld R12 + h R13, B = -ld R22 + h R23, C = ld R12 + h R13, D = ld R22 + h R23.
        A = (q1 - q2) / (2.0 * s)
        B = -(q1 + q2) / (2.0 * c)
        C = (q4 - q3) / (2.0 * s)
        D = (q4 + q3) / (2.0 * c)
        r12 = (C - A) / (2.0 * ld)
        r13 = (A + C) / (2.0 * h)
        r22 = (D - B) / (2.0 * ld)
        r23 = (B + D) / (2.0 * h)
        n3 = 1.0 - r13 * r13 - r23 * r23
        if not n3 > 0.0:
            raise UnreachableLengthsError(
                f'lengths ({l1:.6g}, {l2:.6g}, {l3:.6g}, {l4:.6g}) m are unreachable: they imply '
                f'a third rotation column of norm > 1 (R13^2 + R23^2 = {1.0 - n3:.6g})')
        r33 = math.sqrt(n3)            # cos(theta_y) cos(theta_x) > 0 inside the workspace
        r32 = -(r12 * r13 + r22 * r23) / r33   # column 2 orthogonal to column 3
        n2 = math.sqrt(r12 * r12 + r22 * r22 + r32 * r32)
        if not 0.5 < n2 < 1.5:
            raise UnreachableLengthsError(
                f'lengths ({l1:.6g}, {l2:.6g}, {l3:.6g}, {l4:.6g}) m are unreachable: they imply '
                f'a second rotation column of norm {n2:.6g} instead of 1')
        r12, r22, r32 = r12 / n2, r22 / n2, r32 / n2
        # column 1 = column 2 x column 3
        r11 = r22 * r33 - r32 * r23
        r21 = r32 * r13 - r12 * r33
        r31 = r12 * r23 - r22 * r13
        ty = math.asin(max(-1.0, min(1.0, -r31)))
        tx = math.atan2(r32, r33)
        tz = math.atan2(r21, r11)
        return tx, ty, tz

    def _check_workspace(self, theta, what: str):
        lo, hi = self.angle_limits
        tol = self.workspace_tolerance
        for name, t in zip(AXES, theta):
            if not (lo - tol <= t <= hi + tol):
                raise OutsideWorkspaceError(
                    f'{what}: {name} = {t:.6g} rad is outside the workspace '
                    f'[{lo:.6g}, {hi:.6g}] rad')

    def forward_closed_form(self, lengths) -> np.ndarray:
        """Orientation from four lengths by the closed form alone (no refinement)."""
        ls = self._check_lengths(lengths)
        th = self._closed_form(*ls)
        self._check_workspace(th, 'forward kinematics')
        return np.array(th)

    def _normal_equations(self, tx: float, ty: float, tz: float, ls):
        """
        J^T J, -J^T r and the rows (J_i, r_i) at theta, r_i = l_i(theta) - ls_i.

        The limb loop is jacobians_floats' fused with the normal-equation sums: FK's hot path, a
        third faster than calling jacobians_floats and summing its lists (the FK tests cover this
        copy, the Jacobian tests the other).
        """
        cz, sz = math.cos(tz), math.sin(tz)
        e0, r01, r02, e1, r11, r12, e2, r21, r22 = rotation_entries(
            math.cos(tx), math.sin(tx), math.cos(ty), math.sin(ty), cz, sz)
        a11 = a12 = a13 = a22 = a23 = a33 = g1 = g2 = g3 = 0.0
        rows = []
        for ((ax, ay), (uy, uz)), lm in zip(self._au, ls):
            bx = r01 * uy + r02 * uz
            by = r11 * uy + r12 * uz
            bz = r21 * uy + r22 * uz
            lx, ly = bx - ax, by - ay
            li = math.sqrt(lx * lx + ly * ly + bz * bz)
            inv = 1.0 / li
            wx = ay * bz * inv
            wy = -ax * bz * inv
            wz = (ax * by - ay * bx) * inv
            j1 = wx * e0 + wy * e1 + wz * e2
            j2 = cz * wy - sz * wx
            ri = li - lm
            a11 += j1 * j1
            a12 += j1 * j2
            a13 += j1 * wz
            a22 += j2 * j2
            a23 += j2 * wz
            a33 += wz * wz
            g1 -= j1 * ri
            g2 -= j2 * ri
            g3 -= wz * ri
            rows.append((j1, j2, wz, ri))
        return a11, a12, a13, a22, a23, a33, g1, g2, g3, rows

    def forward(self, lengths, *, refine: bool = True, max_iterations: int = 5,
                step_tolerance: float = 1e-8) -> FKResult:
        """
        Orientation from four lengths: closed form, then Gauss-Newton over all four lengths.

        The closed form is exact for consistent lengths, so noise-free input stops after one
        (vanishing) step. Iteration stops after a step whose 1-norm is below ``step_tolerance``
        [rad]: near the optimum Gauss-Newton contracts by about 1e-3 per step at sensor-noise
        residuals, so the result is then within ~1e-11 rad of the least-squares optimum (two or
        three steps with 10 um noise). The residual at the final point is taken from the
        linearisation r + J d, whose error is O(|d|^2) (< 1e-13 m).

        Raises InvalidLengthsError (NaN, inf, non-positive), UnreachableLengthsError (no
        orientation fits, or the fit leaves an RMS mismatch above max_residual) or
        OutsideWorkspaceError (the orientation found is outside the angle limits).
        """
        ls = self._check_lengths(lengths)
        tx, ty, tz = self._closed_form(*ls)
        it = 0
        while True:
            a11, a12, a13, a22, a23, a33, g1, g2, g3, rows = self._normal_equations(tx, ty, tz, ls)
            if not refine or it >= max_iterations:
                ss = sum(r[3] * r[3] for r in rows)
                break
            # (J^T J) d = -J^T r, 3x3 solved by cofactors
            c11 = a22 * a33 - a23 * a23
            c12 = a13 * a23 - a12 * a33
            c13 = a12 * a23 - a13 * a22
            det = a11 * c11 + a12 * c12 + a13 * c13
            if not det > 0.0:
                raise UnreachableLengthsError('forward kinematics: singular Jacobian')
            c22 = a11 * a33 - a13 * a13
            c23 = a12 * a13 - a11 * a23
            c33 = a11 * a22 - a12 * a12
            d1 = (c11 * g1 + c12 * g2 + c13 * g3) / det
            d2 = (c12 * g1 + c22 * g2 + c23 * g3) / det
            d3 = (c13 * g1 + c23 * g2 + c33 * g3) / det
            tx += d1
            ty += d2
            tz += d3
            it += 1
            if abs(d1) + abs(d2) + abs(d3) < step_tolerance:
                ss = 0.0
                for j1, j2, j3, ri in rows:
                    rn = ri + j1 * d1 + j2 * d2 + j3 * d3
                    ss += rn * rn
                break
        residual = math.sqrt(0.25 * ss)
        if residual > self.max_residual:
            raise UnreachableLengthsError(
                f'lengths ({ls[0]:.6g}, {ls[1]:.6g}, {ls[2]:.6g}, {ls[3]:.6g}) m '
                f'are inconsistent: '
                f'the best orientation leaves an RMS mismatch of {residual:.3g} m '
                f'(limit {self.max_residual:.3g} m)')
        self._check_workspace((tx, ty, tz), 'forward kinematics')
        return FKResult(theta=np.array([tx, ty, tz]), residual=residual, iterations=it)

    def in_workspace(self, theta) -> bool:
        lo, hi = self.angle_limits
        return all(lo <= float(t) <= hi for t in theta)

    # ------------------------------------------------------------------ redundancy (LVDT faults)
    def redundant_direction(self, theta) -> np.ndarray:
        """
        Return the unit 4-vector n with n^T (dl/dtheta) = 0 at theta: the one left-null direction.

        Component i is (-1)^i det(J without row i) (cofactor expansion of the 4x4 matrix
        [J | e], which vanishes for every column of J), normalised; sign: n[0] >= 0.
        Near the least-squares optimum the FK residual l(theta) - l_measured is -(n . e) n for
        a length error e: every single-sensor error e_i moves it along the same n, scaled by
        n_i (shoulder_kinematics.lvdt_monitor).
        """
        return left_null_direction(self.jacobian_theta(theta))

    def forward_three(self, lengths, exclude: int, theta0, *, max_iterations: int = 20,
                      step_tolerance: float = 1e-11) -> FKResult:
        """
        Orientation from the three lengths other than actuator `exclude` (0-based).

        Newton's method on l_j(theta) = l_j,measured for the three used actuators, started at
        theta0 (the last estimate: three lengths may admit other orientations, and starting
        next to the current one keeps the solution on the platform's branch). The excluded
        value is ignored (it may be anything). No redundancy is left: the residual is 0.
        Converges quadratically from a start within the basin; stops when the step's 1-norm
        is below step_tolerance [rad]. Raises InvalidLengthsError, UnreachableLengthsError (no
        convergence within max_iterations, or a singular 3x3 Jacobian) or
        OutsideWorkspaceError.
        """
        if exclude not in (0, 1, 2, 3):
            raise ValueError(f'exclude must be an actuator index 0..3, got {exclude!r}')
        vals = [float(x) for x in lengths]
        if len(vals) != 4:
            raise InvalidLengthsError(f'expected four actuator lengths, got {lengths!r}')
        use = [i for i in range(4) if i != exclude]
        for i in use:
            if not math.isfinite(vals[i]) or vals[i] <= 0.0:
                raise InvalidLengthsError(f'actuator_{i + 1} length must be finite and positive, '
                                          f'got {vals[i]}')
        th = np.array([float(x) for x in theta0])
        for it in range(1, max_iterations + 1):
            ls, _, jt = self.jacobians_floats(float(th[0]), float(th[1]), float(th[2]))
            j = np.array([jt[i] for i in use])
            r = np.array([ls[i] - vals[i] for i in use])
            try:
                cond = np.linalg.cond(j)
                if not cond < 1e8:
                    raise np.linalg.LinAlgError(f'condition number {cond:.3g}')
                d = -np.linalg.solve(j, r)
            except np.linalg.LinAlgError as exc:
                raise UnreachableLengthsError(
                    f'three-length FK without actuator_{exclude + 1}: singular Jacobian at '
                    f'theta = {th.tolist()} ({exc})') from exc
            th = th + d
            if float(np.abs(d).sum()) < step_tolerance:
                break
        else:
            raise UnreachableLengthsError(
                f'three-length FK without actuator_{exclude + 1}: no convergence in '
                f'{max_iterations} Newton steps from theta0 = {list(theta0)}')
        self._check_workspace(th, 'three-length forward kinematics')
        return FKResult(theta=th, residual=0.0, iterations=it)

"""
The simulated Hydraulic Shoulder (pure library; the plant node is its ROS adapter).

Rigid-body dynamics (seed eq. 14) by fixed-step RK4, actuator models `first_order`, `ideal` or
`hydraulic` (shoulder_sim.hydraulics), end stops, noisy LVDT and Hall sensors, the safe state
(`hold()` / `step_hold()`), optional model mismatch and a virtual wall. A step it cannot
integrate raises PlantStateError and leaves the state as it was. See docs/simulation.md.
"""
from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
from shoulder_description import ShoulderParameters
from shoulder_kinematics.dynamics import rk4_step, rk4_step_flat, ShoulderDynamics, solve_spd3
from shoulder_kinematics.rotation import tilt_twist, tilt_twist_angles
from shoulder_sim import hydraulics as hyd


LENGTH_STOP, JOINT_STOP = 1, 2      # the end stops that acted in a step (bit flags)
HOLD_STEP_BOUND = 1.0     # RK4 step x the largest |eigenvalue| of the held platform
JOINT_NEAR = 0.02         # [rad]: closer to a joint limit than this, steps resolve the contact
ACTUATOR_MODELS = hyd.ACTUATOR_MODELS


class PlantStateError(RuntimeError):
    """The simulated state cannot be integrated further (the state is left unchanged)."""


@dataclass(frozen=True)
class SensorSample:
    lengths: np.ndarray      # LVDT [m]
    forces: np.ndarray       # Hall-effect [N]


class PlantSimulator:
    def __init__(self, params: ShoulderParameters, *, substeps: int = 2,
                 actuator_dynamics: bool = True, noise: bool = False, seed: int = 0,
                 end_stop_stiffness: float = 2.0e6, end_stop_damping: float = 2.0e3,
                 theta0=(0.0, 0.0, 0.0), actuator_model: str | None = None,
                 force_loop_crossover_hz: float = 0.0, force_loop_integral_ratio=None,
                 force_loop_rate_hz=None, physical: ShoulderParameters | None = None,
                 wall=None, payload=None, rod_speed_filter_hz: float | None = None):
        """
        Set up the plant at theta0.

        physical: the plant's own physical parameters (mass, centre of mass, inertia,
        friction: shoulder_sim.mismatch.deviated_parameters); None: the description `params`
        (an exact model). wall: a shoulder_sim.wall.VirtualWall acting as environment, or None.
        payload: a shoulder_kinematics.payload.Payload the platform carries (None: none).
        rod_speed_filter_hz (hydraulic): the drive's force loop takes the rod length and speed
        from its own LVDT samples through hydraulics.RodSpeedFilter of this bandwidth; None:
        the simulator's true length and speed (an ideal drive).
        """
        if substeps < 1:
            raise ValueError(f'substeps must be >= 1, got {substeps}')
        if actuator_model is None:
            actuator_model = 'first_order' if actuator_dynamics else 'ideal'
        if actuator_model not in ACTUATOR_MODELS:
            raise ValueError(f'actuator_model must be one of {", ".join(ACTUATOR_MODELS)}, '
                             f'got {actuator_model!r}')
        self.actuator_model = actuator_model
        self.hydraulic = actuator_model == 'hydraulic'
        actuator_dynamics = actuator_model == 'first_order'
        self.params = params
        self.physical = physical if physical is not None else params
        self.payload = payload
        # the plant's physics (eq. 14), with the payload it carries
        self.dynamics = ShoulderDynamics(self.physical, payload=payload)
        self.friction = np.asarray(getattr(self.physical, 'axis_friction', (0.0,) * 3), float)
        self.wall = wall
        self._environment = wall is not None or bool(np.any(self.friction != 0.0))
        self.kin = self.dynamics.kinematics
        self.substeps = int(substeps)
        self.tau_f = params.force_time_constant if actuator_dynamics else 0.0
        self.f_min, self.f_max = params.force_limits
        self.l_min, self.l_max = params.length_limits
        self.k_stop, self.c_stop = float(end_stop_stiffness), float(end_stop_damping)
        self.tilt_limit, self.twist_limit = params.tilt_limit, params.twist_limit
        self.k_joint, self.c_joint = params.stop_stiffness, params.stop_damping
        self.noise = bool(noise)
        self.rng = np.random.default_rng(seed)
        self.theta = np.array(theta0, dtype=float)
        self.theta_dot = np.zeros(3)
        self._forces = np.zeros(4)      # actual actuator forces
        self.time = 0.0
        self.end_stop_active = False       # an actuator's length end stop acted
        self.joint_stop_active = False     # the passive joint's end stop acted
        self.saturated = False
        self.k_hold, self.c_hold = params.hold_stiffness, params.hold_damping
        self.holding = False
        self.hold_lengths = None      # l0 [m]
        self.hold_forces = None       # F0 [N]
        self.hold_substeps = self.substeps
        self.hold_lambda = 0.0
        self.valve_saturated = False
        self.hyd_substeps = 0          # RK4 steps of the last hydraulic control period
        if self.hydraulic:
            self._init_hydraulics(force_loop_crossover_hz, force_loop_integral_ratio,
                                  force_loop_rate_hz, seed, rod_speed_filter_hz)

    # ------------------------------------------------------------------ hydraulic model
    def _init_hydraulics(self, crossover_hz, integral_ratio, rate_hz, seed, speed_filter_hz):
        p = self.params
        self.act = hyd.ActuatorHydraulics.from_parameters(p)
        rate = float(p.force_loop_rate if rate_hz is None else rate_hz)
        ratio = float(p.force_loop_integral_ratio if integral_ratio is None else integral_ratio)
        if not rate > 0.0 or ratio < 0.0 or crossover_hz < 0.0:
            raise ValueError('force loop: rate must be positive, integral ratio and crossover '
                             'must not be negative')
        if crossover_hz > 0.0:
            wc = 2.0 * math.pi * float(crossover_hz)
        else:       # the closed loop's lag equals the description's force-loop time constant
            wc = hyd.crossover_for_lag(p.force_time_constant)
        self.loop = hyd.ForceLoop(self.act, wc, rate, ratio, n=4)
        self.drive_rng = np.random.default_rng([int(seed), 1])   # the drive's own Hall samples
        # the drive's own LVDT samples and their rod speed filter (None: the true rod motion)
        self.speed_filter = (None if speed_filter_hz is None
                             else hyd.RodSpeedFilter(float(speed_filter_hz), rate, n=4))
        self.drive_lvdt_rng = np.random.default_rng([int(seed), 2])
        self.hyd_state = self.act.rest_state(self._forces)
        self.valve_command = np.zeros(4)

    def set_hydraulic_forces(self, forces) -> None:
        """Hydraulic state at rest delivering `forces` (centred spools, drive reset)."""
        self.hyd_state = self.act.rest_state(np.asarray(forces, dtype=float))
        self.loop.reset()
        if self.speed_filter is not None:
            self.speed_filter.reset()      # restarts at rest at the next LVDT sample
        self.valve_command = np.zeros(4)

    @property
    def forces(self) -> np.ndarray:
        """Return the actual actuator forces: the delivered rod forces [N]."""
        return self._forces

    @forces.setter
    def forces(self, value) -> None:
        self._forces = np.array(value, dtype=float)
        if self.hydraulic and hasattr(self, 'loop'):
            self.set_hydraulic_forces(self._forces)

    # ------------------------------------------------------------------ safe state
    def hold(self) -> None:
        """Centre the valves: lock every actuator at its current length with its current force."""
        if self.holding:
            return
        self.hold_lengths = self.kin.lengths(self.theta)
        self.hold_forces = self.forces.copy()
        self.holding = True

    def hold_eigenvalue(self) -> float:
        if self.hydraulic:
            return self._hydraulic_mech_eigenvalue(self.kin.lengths(self.theta))
        return self._locked_eigenvalue(self.k_hold, self.c_hold)

    def _locked_eigenvalue(self, k_hold, c_hold) -> float:
        """Largest |eigenvalue| of the held platform linearised at the current state [1/s]."""
        j = np.array(self.kin.jacobian_theta(self.theta))
        m, _, _ = self.dynamics.model(self.theta, self.theta_dot)
        kq = j.T @ (np.atleast_1d(k_hold)[:, None] * j) if np.ndim(k_hold) else k_hold * j.T @ j
        cq = c_hold * j.T @ j
        a = np.block([[np.zeros((3, 3)), np.eye(3)],
                      [-np.linalg.solve(m, kq), -np.linalg.solve(m, cq)]])
        return float(np.abs(np.linalg.eigvals(a)).max())

    def hold_force_now(self, theta, theta_dot) -> np.ndarray:
        """Return the locked actuators' forces at (theta, theta_dot) [N]."""
        ls, _, jt = self.kin.jacobians_floats(float(theta[0]), float(theta[1]), float(theta[2]))
        l_dot = np.array(jt) @ theta_dot
        return (self.hold_forces - self.k_hold * (np.array(ls) - self.hold_lengths)
                - self.c_hold * l_dot)

    def reset(self, theta, theta_dot=(0.0, 0.0, 0.0), forces=(0.0, 0.0, 0.0, 0.0), time=0.0):
        self.theta = np.array(theta, dtype=float)
        self.theta_dot = np.array(theta_dot, dtype=float)
        self.forces = np.array(forces, dtype=float)
        self.time = float(time)

    def _end_stops(self, f_total, lengths, l_dot) -> bool:
        """Add the end stops' spring-damper forces to f_total (in place); True if one acts."""
        stop = False
        for i, li in enumerate(lengths):
            if li > self.l_max:
                f_total[i] -= self.k_stop * (li - self.l_max) + self.c_stop * max(l_dot[i], 0.0)
                stop = True
            elif li < self.l_min:
                f_total[i] += self.k_stop * (self.l_min - li) - self.c_stop * min(l_dot[i], 0.0)
                stop = True
        return stop

    def _derivative(self, y, f_cmd, tau_e, held):
        """
        d/dt of the state y = theta (3), theta_dot (3), forces (4), all floats; and the stops.

        Written out in floats (rk4_step_flat): it runs in every RK4 stage of every period.
        held: (hold_forces, hold_lengths) as float lists while the valves are centred, else None.
        """
        tx, ty, tz, dx, dy, dz = y[:6]
        theta, theta_dot = (tx, ty, tz), (dx, dy, dz)
        ls, _, jt = self.kin.jacobians_floats(tx, ty, tz)
        l_dot = [a * dx + b * dy + c * dz for a, b, c in jt]
        if held is not None:   # valves centred: the oil column's force, no force loop
            forces = [f0 - self.k_hold * (li - l0) - self.c_hold * ld
                      for f0, li, l0, ld in zip(held[0], ls, held[1], l_dot)]
        else:
            forces = y[6:]
        f_total = list(forces)
        stop = (LENGTH_STOP if self.k_stop > 0.0 and self._end_stops(f_total, ls, l_dot)
                else 0)
        # what acts besides the actuators, in the tau_e convention of eq. 14
        tau_out = tau_e
        if self._environment:                      # the wall and the friction
            env = self.environment_torque(np.array(theta), np.array(theta_dot))
            tau_out = [t + float(e) for t, e in zip(tau_out, env)]
        joint = self.joint_stop_torque(theta, theta_dot)
        if joint is not None:                      # the passive joint's end stop
            tau_out = [t - float(j) for t, j in zip(tau_out, joint)]
            stop |= JOINT_STOP
        # seed eqs. 14-15: M theta_ddot = (dl/dtheta)^T F - V - G - tau_e
        theta_ddot = self.dynamics.forward_dynamics_floats(theta, theta_dot, jt, f_total,
                                                           tau_out)
        if held is not None or self.tau_f <= 0.0:
            f_dot = [0.0] * 4
        else:
            f_dot = [(c - f) / self.tau_f for c, f in zip(f_cmd, forces)]
        return [dx, dy, dz, *theta_ddot, *f_dot], stop

    def joint_stop_torque(self, theta, theta_dot):
        """
        Return the passive joint's end-stop torque at (theta, theta_dot), or None when free.

        Beyond the description's tilt or twist limit (rotation.tilt_twist) a stiff spring
        pushes back, k (g - g_max) along -dg/dtheta, and a damper c dg/dt acts while the
        platform moves further in (none on the way out: the stop gives back at most what its
        spring stored); a generalized torque [N m], acting like the actuators' J^T F.
        """
        tilt, twist = tilt_twist_angles(theta)      # the gradients only at the stop
        over_tilt = tilt - self.tilt_limit
        over_twist = abs(twist) - self.twist_limit
        if over_tilt <= 0.0 and over_twist <= 0.0:
            return None
        _, _, d_tilt, d_twist = tilt_twist(theta)
        tau = np.zeros(3)
        for over, grad in ((over_tilt, d_tilt),
                           (over_twist, math.copysign(1.0, twist) * d_twist)):
            if over > 0.0:
                rate = float(grad @ theta_dot)
                tau -= (self.k_joint * over + self.c_joint * max(rate, 0.0)) * grad
        return tau

    def _joint_eigenvalue(self, dt: float) -> float:
        """
        Return the end stop's contact frequency sqrt(k / m_min) [1/s] near the stop, else 0.

        Near: within the distance the platform can travel in dt (at its rate, plus a margin)
        of the tilt or twist limit. m_min: the smallest eigenvalue of M(theta).
        """
        tilt, twist = tilt_twist_angles(self.theta)
        reach = 2.0 * float(np.abs(self.theta_dot).sum()) * dt + JOINT_NEAR
        if tilt < self.tilt_limit - reach and abs(twist) < self.twist_limit - reach:
            return 0.0
        m_min = float(np.linalg.eigvalsh(self.dynamics.mass_matrix(self.theta)).min())
        return math.sqrt(self.k_joint / m_min)

    def joint_substeps(self, dt: float) -> int:
        """RK4 steps a period needs near the joint's end stop (h lambda <= HOLD_STEP_BOUND)."""
        return int(math.ceil(dt * self._joint_eigenvalue(dt) / HOLD_STEP_BOUND))

    def joint_angles(self) -> tuple[float, float]:
        """Return (tilt, twist) of the current orientation [rad] (rotation.tilt_twist)."""
        return tilt_twist_angles(self.theta)

    def environment_torque(self, theta, theta_dot) -> np.ndarray:
        """
        Return the torque of the plant's own environment, in the tau_e convention of eq. 14.

        What the platform exerts on it: the virtual wall's contact torque plus the viscous
        friction b theta_dot [N m], generalized.
        """
        out = self.friction * theta_dot
        if self.wall is not None:
            out = out + self.wall.torque(theta, theta_dot)
        return out

    def contact_torque(self) -> np.ndarray:
        """
        Return the wall's contact torque at the current state, generalized, tau_e convention [N m].

        What a torque sensor between the platform and the wall measures.
        """
        if self.wall is None:
            return np.zeros(3)
        return self.wall.torque(self.theta, self.theta_dot)

    def step(self, force_command, tau_e, dt: float) -> None:
        """
        Advance by dt [s] holding force_command [N] and generalized tau_e [N m].

        Leaves the safe state (hold) if it was held: the force loop starts from the held force.
        """
        f_cmd = np.clip(np.asarray(force_command, dtype=float), self.f_min, self.f_max)
        saturated = bool(np.any(f_cmd != np.asarray(force_command, dtype=float)))
        if not np.all(np.isfinite(f_cmd)):
            raise PlantStateError(f'force command not finite: {force_command!r}')
        if self.hydraulic:
            self._step_hydraulic(f_cmd, tau_e, dt, holding=False)
            self.saturated = saturated
            return
        f0 = f_cmd.copy() if self.tau_f <= 0.0 else self.forces
        n = max(self.substeps, self.joint_substeps(dt))
        self._integrate(f0, f_cmd, tau_e, dt, n, holding=False)
        self.saturated = saturated

    def step_hold(self, tau_e, dt: float) -> None:
        """Advance by dt [s] in the safe state (valves centred; hold() if not yet held)."""
        if self.hydraulic:
            self.hold()
            self._step_hydraulic(None, tau_e, dt, holding=True)
            self.saturated = False
            return
        try:
            if not self.holding:
                self.hold()
                # the held platform's fastest mode, linearised where it was locked (it barely
                # moves while held)
                self.hold_lambda = self.hold_eigenvalue()
            lam = self.hold_lambda
        except (np.linalg.LinAlgError, ValueError) as exc:
            raise PlantStateError(f'cannot linearise the held platform at theta = '
                                  f'{self.theta.tolist()}: {exc}') from exc
        if not np.isfinite(lam):
            raise PlantStateError(f'held platform at theta = {self.theta.tolist()}: '
                                  f'non-finite eigenvalue')
        n = max(self.substeps, int(np.ceil(dt * lam / HOLD_STEP_BOUND)),
                self.joint_substeps(dt))
        self.hold_substeps = n
        self._integrate(self.forces, self.forces, tau_e, dt, n, holding=True)
        self.saturated = False

    def _integrate(self, f0, f_cmd, tau_e, dt, substeps, holding):
        tau_e = np.asarray(tau_e, dtype=float)
        was_holding = self.holding
        self.holding = holding
        try:
            th, thd, f, stop_any = self._rk4(f0, f_cmd, tau_e, dt, substeps)
        except (np.linalg.LinAlgError, ValueError, FloatingPointError, ZeroDivisionError) as exc:
            self.holding = was_holding
            raise PlantStateError(
                f'cannot integrate from theta = {self.theta.tolist()}, theta_dot = '
                f'{self.theta_dot.tolist()}: {type(exc).__name__}: {exc}') from exc
        if holding:
            f = self.hold_force_now(th, thd)
        if not (np.all(np.isfinite(th)) and np.all(np.isfinite(thd)) and np.all(np.isfinite(f))):
            self.holding = was_holding
            raise PlantStateError(
                f'the step from theta = {self.theta.tolist()}, theta_dot = '
                f'{self.theta_dot.tolist()} gives a non-finite state')
        self.theta, self.theta_dot, self.forces = th, thd, f
        self.end_stop_active = bool(stop_any & LENGTH_STOP)
        self.joint_stop_active = bool(stop_any & JOINT_STOP)
        self.time += dt

    def _rk4(self, f0, f_cmd, tau_e, dt, substeps):
        h = dt / substeps
        y = [*self.theta.tolist(), *self.theta_dot.tolist(), *np.asarray(f0, float).tolist()]
        f_cmd_list, tau_e_list = np.asarray(f_cmd, float).tolist(), tau_e.tolist()
        held = ((self.hold_forces.tolist(), np.asarray(self.hold_lengths, float).tolist())
                if self.holding else None)
        stop_any = 0
        for _ in range(substeps):
            y, stop = rk4_step_flat(
                lambda a: self._derivative(a, f_cmd_list, tau_e_list, held), y, h)
            stop_any |= stop
        th, thd, f = np.array(y[:3]), np.array(y[3:6]), np.array(y[6:])
        if self.tau_f <= 0.0 and not self.holding:
            f = f_cmd.copy()
        return th, thd, f, stop_any

    # ------------------------------------------------------------------ hydraulic integration
    def _hydraulic_mech_eigenvalue(self, lengths) -> float:
        """|lambda|_max of the platform on the locked actuators' oil springs and friction."""
        return self._locked_eigenvalue(self.act.oil_stiffness(lengths),
                                       self.act.damping_coefficient())

    def _hyd_derivative(self, th, thd, hs, u, tau_e):
        ls, _, jt = self.kin.jacobians_floats(float(th[0]), float(th[1]), float(th[2]))
        j = np.array(jt)
        ls = np.array(ls)
        l_dot = j @ thd
        h_dot = self.act.derivative(hs, u, ls, l_dot)
        f_total = self.act.rod_force(hs[2], hs[3], l_dot)
        stop = LENGTH_STOP if self.k_stop > 0.0 and self._end_stops(f_total, ls, l_dot) else 0
        m, v, g = self.dynamics.model(th, thd)
        rhs = j.T @ f_total - v - g - tau_e
        if self._environment:                      # the wall and the friction, as above
            rhs = rhs - self.environment_torque(th, thd)
        joint = self.joint_stop_torque(th, thd)
        if joint is not None:                      # the passive joint's end stop, as above
            rhs = rhs + joint
            stop |= JOINT_STOP
        theta_ddot = solve_spd3(m, rhs)
        return thd, theta_ddot, h_dot, stop

    def _step_hydraulic(self, f_cmd, tau_e, dt, holding):
        tau_e = np.asarray(tau_e, dtype=float)
        was_holding = self.holding
        self.holding = holding
        loop = self.loop
        n_drive = max(1, int(round(dt / loop.dt)))
        h_d = dt / n_drive
        th, thd, hs = self.theta, self.theta_dot, self.hyd_state
        stop_any, valve_sat, total = 0, False, 0
        try:
            lam_mech = max(self._hydraulic_mech_eigenvalue(self.kin.lengths(th)),
                           self._joint_eigenvalue(dt))
            for _ in range(n_drive):
                ls, _, jt = self.kin.jacobians_floats(float(th[0]), float(th[1]), float(th[2]))
                ls, l_dot = np.array(ls), np.array(jt) @ thd
                drive = self._drive_rod_motion(ls, l_dot)
                if holding:
                    u = np.zeros(4)           # valves centred
                else:
                    f_meas = self.act.rod_force(hs[2], hs[3], l_dot)
                    if self.noise:
                        f_meas = f_meas + self.drive_rng.normal(
                            0.0, self.params.force_noise_rms, 4)
                    u = loop.update(f_cmd, f_meas, *drive)
                    valve_sat = valve_sat or bool(np.any(loop.saturated))
                x_max = 1.2 * np.maximum(np.abs(hs[0]), np.abs(u))
                lam = max(self.act.pressure_eigenvalue_bound(ls, x_max),
                          self.act.spool_eigenvalue(), lam_mech)
                n = max(1, int(math.ceil(h_d * lam / hyd.STEP_BOUND)))
                h = h_d / n
                total += n
                for _ in range(n):
                    th, thd, hs, stop = rk4_step(
                        lambda a, b, c: self._hyd_derivative(a, b, c, u, tau_e), th, thd, hs, h)
                    stop_any |= stop
            l_dot = np.array(self.kin.jacobian_theta(th)) @ thd
            f = self.act.rod_force(hs[2], hs[3], l_dot)
        except (np.linalg.LinAlgError, ValueError, FloatingPointError, ZeroDivisionError) as exc:
            self.holding = was_holding
            raise PlantStateError(
                f'cannot integrate from theta = {self.theta.tolist()}, theta_dot = '
                f'{self.theta_dot.tolist()}: {type(exc).__name__}: {exc}') from exc
        if not (np.all(np.isfinite(th)) and np.all(np.isfinite(thd)) and np.all(np.isfinite(hs))
                and np.all(np.isfinite(f))):
            self.holding = was_holding
            raise PlantStateError(
                f'the step from theta = {self.theta.tolist()}, theta_dot = '
                f'{self.theta_dot.tolist()} gives a non-finite state')
        self.theta, self.theta_dot, self.hyd_state, self._forces = th, thd, hs, f
        self.valve_command = u
        self.valve_saturated = valve_sat
        self.hyd_substeps = total
        self.hold_substeps = total
        self.end_stop_active = bool(stop_any & LENGTH_STOP)
        self.joint_stop_active = bool(stop_any & JOINT_STOP)
        self.time += dt

    def _drive_rod_motion(self, lengths, l_dot):
        """
        Return (length, speed, acceleration or None) as the drive knows them.

        Its LVDT samples (with the description's noise when the sensors are noisy) through the
        rod speed filter, every drive period (also in the safe state, as a drive's sensing
        goes on); without the filter the true length and speed (acceleration: the loop's own
        backward difference).
        """
        if self.speed_filter is None:
            return lengths, l_dot, None
        meas = lengths
        if self.noise:
            meas = lengths + self.drive_lvdt_rng.normal(0.0, self.params.length_noise_rms, 4)
        return self.speed_filter.update(meas)

    @property
    def pressures(self) -> tuple[np.ndarray, np.ndarray]:
        """(p_A, p_B) of the hydraulic model [Pa]."""
        return self.hyd_state[2].copy(), self.hyd_state[3].copy()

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

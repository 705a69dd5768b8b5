"""The impedance controller's control step, ROS-free: one call per sample.

`ImpedanceController.step(stamp_ns, theta, theta_dot, tau_base, measured_forces)` does, for the
sample stamped `stamp_ns` (integer nanoseconds; t = stamp in seconds):
1. the desired motion: the active reference sampled at t, or, until a reference is installed,
   a hold of the first orientation seen (zero rate and acceleration);
2. tau_e: the measured external torque is given in the *base frame* (as the external_torque
   topic carries it) and converted here to the generalized torque of eq. 14,
   tau_e = E(theta)^T tau_base (shoulder_kinematics.rotation);
3. the law, eqs. 18-20 (shoulder_impedance.law), and the distribution of tau over the four
   actuators (minimum norm, shoulder_impedance.distribution);
4. optionally the pre-compensation of the first-order force loop with the measured forces of
   the sample (ForceLagCompensation; not applied on the first sample, dt = 0, nor when the
   measured forces are missing);
5. the eq. 21 residual (ResidualMonitor).
It returns the forces to command, e, the residual and flags (saturated, torque_missing,
forces_missing, holding), and keeps counts of them.

`ControlLoop` puts the exact-stamp matching of the inputs (shoulder_impedance.sync) in front
of it, with the fallbacks for a missing input:
* external_torque of sample k missing: the newest older torque received is used (zero if none
  was ever received), the sample is flagged and counted `torque_missing`;
* actuator_states of sample k missing: no force-lag compensation for that sample (the law's
  forces are commanded), flagged and counted `forces_missing`.
Which inputs are required (waited for) is a set given to the loop (`required_inputs`); an
input that is not required is not used.

Input checks (shoulder_impedance.input_checks): an input of sample k found implausible is
fed to the loop as `Implausible`; the sample is then skipped (not computed, not commanded,
counted `skipped_implausible`), no fallback. A clock jump restarts the timing
(ControlLoop.restart_timing: new matching, the reference dropped, hold of the first
orientation of the new time line). The workspace edge (`ImpedanceController.edge`, a
WorkspaceEdge or None) limits the desired orientation and ramps the compliance to tau_e.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np

from shoulder_impedance.distribution import ForceDistribution, ForceLagCompensation
from shoulder_impedance.input_checks import Implausible, Unusable, WorkspaceEdge
from shoulder_impedance.gains import GainError, TargetImpedance, design_gains, hz_to_rad_s
from shoulder_impedance.law import ImpedanceLaw, ResidualMonitor
from shoulder_impedance.sync import ExactTimeSync
from shoulder_impedance.trajectory import CubicTrajectory, TrajectoryError
from shoulder_kinematics import contract
from shoulder_kinematics.dynamics import ShoulderDynamics
from shoulder_kinematics.rotation import generalized_from_base_torque

# the input streams of the loop (the contract's topic names)
STATE = contract.PLATFORM_STATE
TORQUE = contract.EXTERNAL_TORQUE
FORCES = contract.ACTUATOR_STATES


def stamp_seconds(stamp_ns: int) -> float:
    """A stamp in seconds, computed as contract.stamp_to_sec does (sec + nanosec 1e-9)."""
    return stamp_ns // 1_000_000_000 + (stamp_ns % 1_000_000_000) * 1e-9


def target_from_parameters(natural_frequency_hz, damping_ratio, desired_inertia,
                           inertia_matrix=(), damping_matrix=(), stiffness_matrix=()
                           ) -> TargetImpedance:
    """M_D, B_D, K_D: given as three 9-value row-major matrices, or designed (eqs. 22-23).

    A matrix argument of fewer than 9 values (the node's default [0.0]) means "not given";
    give all three or none. Raises GainError.
    """
    given = [len(m) == 9 for m in (inertia_matrix, damping_matrix, stiffness_matrix)]
    if any(given):
        if not all(given):
            raise GainError('inertia_matrix, damping_matrix and stiffness_matrix must all '
                            'have 9 values')
        return TargetImpedance(np.reshape(np.asarray(inertia_matrix, float), (3, 3)),
                               np.reshape(np.asarray(damping_matrix, float), (3, 3)),
                               np.reshape(np.asarray(stiffness_matrix, float), (3, 3)))
    return design_gains(hz_to_rad_s(natural_frequency_hz), damping_ratio, desired_inertia)


def trajectory_from_points(joint_names: Sequence[str], points, start: float, current,
                           angle_limits=None) -> CubicTrajectory:
    """A CubicTrajectory in absolute time from plain JointTrajectory data.

    points: (time_from_start_ns, positions, velocities) per point, in the order of
    joint_names (velocities may be empty: zero). The waypoint times are start +
    time_from_start; if the first is after start, the trajectory starts at `current` (zero
    velocity) at `start`. Raises TrajectoryError.
    """
    names = list(joint_names)
    if sorted(names) != sorted(contract.JOINT_NAMES) or len(names) != 3:
        raise TrajectoryError(f'joint_names must be {list(contract.JOINT_NAMES)} (any order), '
                              f'got {names}')
    if not points:
        raise TrajectoryError('no points')
    times, pos, vel = [], [], []
    for i, (t_ns, p, v) in enumerate(points):
        try:
            q = contract.ordered_values(names, p, contract.JOINT_NAMES, f'points[{i}].positions')
            qd = (contract.ordered_values(names, v, contract.JOINT_NAMES,
                                          f'points[{i}].velocities') if len(v) else [0.0] * 3)
        except contract.MessageError as exc:
            raise TrajectoryError(str(exc)) from exc
        t_ns = int(t_ns)
        times.append(start + t_ns // 1_000_000_000 + (t_ns % 1_000_000_000) * 1e-9)
        pos.append(q)
        vel.append(qd)
    if times[0] > start:
        times.insert(0, start)
        pos.insert(0, list(current))
        vel.insert(0, [0.0, 0.0, 0.0])
    return CubicTrajectory(times, pos, vel, angle_limits=angle_limits)


@dataclass(frozen=True)
class StepResult:
    stamp_ns: int
    forces: np.ndarray        # the command [N], actuators 1..4
    error: np.ndarray         # e = theta_d - theta [rad] (eq. 18)
    residual: np.ndarray      # eq. 21 residual [N m], generalized
    tau_e: np.ndarray         # the generalized external torque used [N m]
    theta_d: np.ndarray       # the desired orientation [rad]
    saturated: bool           # forces clipped at the limits (distribution or compensation)
    torque_missing: bool      # tau_base was not this sample's (fallback)
    forces_missing: bool      # compensation on, but no measured forces of this sample
    holding: bool             # no reference yet: holding the first orientation
    lag_compensated: bool     # the force-lag compensation was applied
    inputs: str = 'complete'  # how the inputs were matched (ControlLoop: sync reason)
    edge_zone: str = 'inside'     # WorkspaceEdge.zone: 'inside' | 'margin' | 'outside'
    edge_axes: tuple = ()         # the axes in the margin or outside
    reference_limited: bool = False   # the desired orientation was clipped to the workspace


class ImpedanceController:
    COUNT_KEYS = ('samples', 'holding', 'saturated', 'torque_missing', 'forces_missing',
                  'references_accepted', 'references_refused')

    def __init__(self, params, target: TargetImpedance, *, force_lag_compensation: bool = True,
                 residual_filter_hz: float = 20.0):
        """params: the robot description (shoulder_description.load_parameters)."""
        self.params = params
        self.target = target
        self.dynamics = ShoulderDynamics(params)
        self.law = ImpedanceLaw(self.dynamics, target,
                                ForceDistribution(self.dynamics.kinematics, params.force_limits))
        self.lag_compensation = bool(force_lag_compensation)
        self.lag = ForceLagCompensation(params.force_time_constant, params.force_limits)
        self.residual = ResidualMonitor(target, residual_filter_hz)
        self._residual_filter_hz = residual_filter_hz
        self.edge: WorkspaceEdge | None = None
        self.trajectory: CubicTrajectory | None = None
        self.hold: np.ndarray | None = None
        self.last_stamp_ns: int | None = None
        self._last_t: float | None = None
        self._pending_reference = None
        self.counts = {k: 0 for k in self.COUNT_KEYS}
        self.events: list[tuple[str, str]] = []   # (level 'info'|'error', text): for the log
        self.last_error = ''

    # ------------------------------------------------------------------ reference
    @property
    def reference_active(self) -> bool:
        return self.trajectory is not None

    def _current_desired(self, t: float) -> np.ndarray:
        if self.trajectory is not None:
            return self.trajectory.sample(t).position
        return self.hold if self.hold is not None else np.zeros(3)

    def set_reference(self, joint_names, points, stamp_ns: int = 0) -> str:
        """Install a reference (points as for trajectory_from_points); returns what happened.

        stamp_ns > 0: the waypoint times count from that stamp; 0: from the latest sample, or,
        before the first sample, from the first sample (kept pending until then). A refused
        reference (TrajectoryError, counted) leaves the active one in force.
        """
        if self.last_stamp_ns is None and stamp_ns == 0:
            self._pending_reference = (list(joint_names), list(points))
            return self._event('info', 'reference received; starts with the first '
                                       'platform_state sample')
        now = self._last_t if self._last_t is not None else 0.0
        start = stamp_seconds(stamp_ns) if stamp_ns > 0 else now
        return self._install(joint_names, points, start, now)

    def _install(self, joint_names, points, start: float, now: float) -> str:
        try:
            traj = trajectory_from_points(joint_names, points, start, self._current_desired(now),
                                          self.params.angle_limits)
        except TrajectoryError as exc:
            self.counts['references_refused'] += 1
            self.last_error = f'reference refused: {exc}'
            self.events.append(('error', self.last_error))
            raise TrajectoryError(self.last_error) from exc
        self.trajectory = traj
        self.counts['references_accepted'] += 1
        return self._event('info', f'reference accepted: {len(points)} points from t = '
                                   f'{start:.3f} s to {traj.end_time:.3f} s')

    def _event(self, level: str, text: str) -> str:
        self.events.append((level, text))
        return text

    def take_events(self) -> list[tuple[str, str]]:
        out, self.events = self.events, []
        return out

    def restart_timing(self):
        """A clock jump: forget the time line (the next sample is a first one: hold of its
        orientation; the active reference, timed on the old line, is dropped)."""
        self.last_stamp_ns, self._last_t = None, None
        self.trajectory = None
        self._pending_reference = None
        self.residual = ResidualMonitor(self.target, self._residual_filter_hz)

    # ------------------------------------------------------------------ the control step
    def step(self, stamp_ns: int, theta, theta_dot, tau_base, measured_forces, *,
             torque_missing: bool = False, inputs: str = 'complete') -> StepResult:
        """One sample. tau_base: base-frame external torque [N m] (None: zero);
        torque_missing: tau_base is a fallback, not this sample's; measured_forces: [N] of
        this sample or None; inputs: how they were matched (only passed through to the
        result). Stamps must increase (ValueError)."""
        stamp_ns = int(stamp_ns)
        if self.last_stamp_ns is not None and stamp_ns <= self.last_stamp_ns:
            raise ValueError(f'stamp {stamp_ns} ns does not follow {self.last_stamp_ns} ns')
        theta = np.asarray(theta, float)
        theta_dot = np.asarray(theta_dot, float)
        t = stamp_seconds(stamp_ns)
        if self.last_stamp_ns is None:
            self.hold = theta.copy()
            if self._pending_reference is not None:
                names, points = self._pending_reference
                self._pending_reference = None
                try:
                    self._install(names, points, t, t)
                except TrajectoryError:
                    pass                      # counted and in self.events
        holding = self.trajectory is None
        if holding:
            th_d, th_d_dot, th_d_ddot = self.hold, np.zeros(3), np.zeros(3)
        else:
            ref = self.trajectory.sample(t)
            th_d, th_d_dot, th_d_ddot = ref.position, ref.velocity, ref.acceleration
        tau_b = np.zeros(3) if tau_base is None else np.asarray(tau_base, float)
        tau_e = generalized_from_base_torque(theta, tau_b)         # tau_e = E^T tau_base
        compliance, zone, axes, limited = None, 'inside', (), False
        if self.edge is not None:
            th_d, th_d_dot, th_d_ddot, clipped = self.edge.limit_reference(th_d, th_d_dot,
                                                                           th_d_ddot)
            limited = bool(clipped.any())
            compliance = self.edge.compliance(theta)
            zone, axes = self.edge.zone(theta)
        out = self.law.compute(theta, theta_dot, th_d, th_d_dot, th_d_ddot, tau_e,
                               compliance)                       # eqs. 18-20
        forces, saturated = out.forces, out.saturated
        dt = t - self._last_t if self._last_t is not None else 0.0
        forces_missing = False
        compensated = False
        if self.lag_compensation:
            if measured_forces is None:
                forces_missing = True
            else:
                # U = (F_d - a F_meas) / (1 - a), a = exp(-dt / T_f); dt = 0: clip only
                forces, clipped = self.lag.command(forces, measured_forces, dt)
                saturated = saturated or clipped
                compensated = dt > 0.0
        residual = self.residual.update(t, out.error, out.error_rate, tau_e)   # eq. 21
        self.last_stamp_ns, self._last_t = stamp_ns, t
        c = self.counts
        c['samples'] += 1
        c['holding'] += holding
        c['saturated'] += bool(saturated)
        c['torque_missing'] += bool(torque_missing)
        c['forces_missing'] += forces_missing
        return StepResult(stamp_ns=stamp_ns, forces=np.asarray(forces, float), error=out.error,
                          residual=residual, tau_e=tau_e, theta_d=np.asarray(th_d, float),
                          saturated=bool(saturated), torque_missing=bool(torque_missing),
                          forces_missing=forces_missing, holding=holding,
                          lag_compensated=compensated, inputs=inputs, edge_zone=zone,
                          edge_axes=tuple(axes), reference_limited=limited)


def required_inputs(*, torque: bool = True, forces: bool = True) -> frozenset:
    """The input streams to wait for: platform_state always; external_torque when the
    measured torque is used; actuator_states when the force-lag compensation needs them."""
    return frozenset({STATE} | ({TORQUE} if torque else set()) | ({FORCES} if forces else set()))


class ControlLoop:
    """ExactTimeSync in front of an ImpedanceController: feed messages, get StepResults.

    Values: STATE (theta, theta_dot), TORQUE tau_base (base frame), FORCES measured forces.
    A stream that is not in `required` is not used (add() of it is ignored).
    """

    def __init__(self, controller: ImpedanceController, required: Iterable[str],
                 timeout: float, *, max_pending: int = 1000):
        required = frozenset(required)
        unknown = required - {STATE, TORQUE, FORCES}
        if unknown or STATE not in required:
            raise ValueError(f'required inputs must include {STATE!r} and be among '
                             f'{[STATE, TORQUE, FORCES]}, got {sorted(required)}')
        self.controller = controller
        self.required = required
        self._sync_args = (timeout, max_pending)
        self.sync = ExactTimeSync(STATE, required, timeout, max_pending=max_pending)
        self.skipped_implausible = 0
        self.restarts = 0

    def add(self, stream: str, stamp_ns: int, value, now: float) -> list[StepResult]:
        """One message (now: steady-clock seconds); raises sync.SyncError for a state whose
        stamp does not increase."""
        if stream not in self.required:
            return []
        return self._steps(self.sync.add(stream, stamp_ns, value, now))

    def poll(self, now: float) -> list[StepResult]:
        return self._steps(self.sync.poll(now))

    def _steps(self, released) -> list[StepResult]:
        out = []
        for r in released:
            if any(isinstance(v, Implausible) for v in r.values.values()):
                self.skipped_implausible += 1      # not computed, not commanded
                continue
            out.append(self._step(r))
        return out

    def restart_timing(self):
        """A clock jump (input_checks): new matching, the controller's timing restarted."""
        timeout, max_pending = self._sync_args
        self.sync = ExactTimeSync(STATE, self.required, timeout, max_pending=max_pending)
        self.controller.restart_timing()
        self.restarts += 1

    def _step(self, r) -> StepResult:
        theta, theta_dot = r.values[STATE]
        tau_base, torque_missing = None, False
        if TORQUE in self.required:
            torque_missing = TORQUE in r.missing
            tau_base = r.fallback[TORQUE] if torque_missing else r.values[TORQUE]
        forces = r.values.get(FORCES)                 # None if missing or not required
        if isinstance(forces, Unusable):
            forces = None                             # off the force loop: not used
        return self.controller.step(r.stamp_ns, theta, theta_dot, tau_base, forces,
                                    torque_missing=torque_missing, inputs=r.reason)

    def counts(self) -> dict:
        out = dict(self.controller.counts)
        out.update({f'inputs_{k}': v for k, v in self.sync.counts.items()})
        out['inputs_pending'] = self.sync.pending
        out['skipped_implausible'] = self.skipped_implausible
        out['timing_restarts'] = self.restarts
        return out


def gains_json(target: TargetImpedance) -> dict:
    """The gains in force as JSON lists of 9 row-major floats (full precision)."""
    return {f'target_{name}': json.dumps([float(x) for x in np.ravel(getattr(target, name))])
            for name in ('inertia', 'damping', 'stiffness')}


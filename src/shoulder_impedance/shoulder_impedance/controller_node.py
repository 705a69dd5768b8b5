"""impedance_controller: the seed's impedance law -> four actuator forces (thin ROS adapter).

For every platform_state sample (stamp t) it computes eqs. 19-20 (shoulder_impedance.law) with
the reference sampled at t, the external torque received for t (the latest one not newer than
t), distributes the torque over the four actuators (minimum norm), optionally pre-compensates
the force loop with the measured forces of sample t, and publishes actuator_commands stamped t,
then impedance_error and impedance_residual (eq. 21). Until a reference arrives it holds the
orientation of the first sample it saw.
"""
from __future__ import annotations

import sys

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Vector3Stamped, WrenchStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from shoulder_impedance.distribution import ForceDistribution, ForceLagCompensation
from shoulder_impedance.gains import GainError, TargetImpedance, design_gains, hz_to_rad_s
from shoulder_impedance.law import ImpedanceLaw, ResidualMonitor
from shoulder_impedance.trajectory import CubicTrajectory, TrajectoryError
from shoulder_kinematics import contract
from shoulder_kinematics import ros_interface as ri
from shoulder_kinematics.dynamics import ShoulderDynamics
from shoulder_kinematics.rotation import generalized_from_base_torque


def trajectory_from_msg(msg: JointTrajectory, start: float, current, angle_limits) -> CubicTrajectory:
    """A CubicTrajectory in absolute time from a JointTrajectory; raises TrajectoryError."""
    names = list(msg.joint_names)
    if sorted(names) != sorted(contract.JOINT_NAMES) or len(names) != 3:
        raise TrajectoryError(f'joint_names must be {list(contract.JOINT_NAMES)} (any order), got {names}')
    if not msg.points:
        raise TrajectoryError('no points')
    times, pos, vel = [], [], []
    for i, p in enumerate(msg.points):
        try:
            q = contract.ordered_values(names, p.positions, contract.JOINT_NAMES, f'points[{i}].positions')
            v = (contract.ordered_values(names, p.velocities, contract.JOINT_NAMES, f'points[{i}].velocities')
                 if len(p.velocities) else [0.0, 0.0, 0.0])
        except contract.MessageError as exc:
            raise TrajectoryError(str(exc)) from exc
        times.append(start + p.time_from_start.sec + p.time_from_start.nanosec * 1e-9)
        pos.append(q)
        vel.append(v)
    if times[0] > start:
        times.insert(0, start)
        pos.insert(0, list(current))
        vel.insert(0, [0.0, 0.0, 0.0])
    return CubicTrajectory(times, pos, vel, angle_limits=angle_limits)


class ImpedanceControllerNode(Node):
    def __init__(self):
        super().__init__('impedance_controller')
        d = ri.declare
        params_file = d(self, 'params_file', '', 'robot description YAML; empty: the installed default')
        wn_hz = d(self, 'natural_frequency_hz', 4.0,
                  'target natural frequency omega_n / (2 pi) [Hz] (seed eqs. 22-23)',
                  float_range_=(0.01, 100.0))
        zeta = d(self, 'damping_ratio', 0.5, 'target damping ratio zeta (seed eqs. 22-23)',
                 float_range_=(0.01, 10.0))
        m_d = d(self, 'desired_inertia', [0.5, 0.5, 0.1],
                'diagonal of the desired inertia M_D [kg m^2] (theta_x, theta_y, theta_z)')
        m_full = d(self, 'inertia_matrix', [0.0],
                   'M_D as 9 row-major values [kg m^2]; [0.0]: design from omega_n, zeta, '
                   'desired_inertia. Give all three matrices or none')
        b_full = d(self, 'damping_matrix', [0.0], 'B_D as 9 row-major values [N m s/rad]')
        k_full = d(self, 'stiffness_matrix', [0.0], 'K_D as 9 row-major values [N m/rad]')
        self.lag_comp_on = d(self, 'force_lag_compensation', True,
                             'pre-compensate the first-order force loop with the measured forces')
        residual_cutoff = d(self, 'residual_filter_hz', 20.0,
                            'cutoff of the critically damped low-pass applied to e and tau_e '
                            'before the eq. 21 residual [Hz]; 0: raw finite differences',
                            float_range_=(0.0, 1000.0))
        self.params = ri.load_description(params_file)
        try:
            if len(m_full) == 9 or len(b_full) == 9 or len(k_full) == 9:
                if not (len(m_full) == len(b_full) == len(k_full) == 9):
                    raise GainError('inertia_matrix, damping_matrix and stiffness_matrix must '
                                    'all have 9 values')
                target = TargetImpedance(np.reshape(m_full, (3, 3)), np.reshape(b_full, (3, 3)),
                                         np.reshape(k_full, (3, 3)))
            else:
                target = design_gains(hz_to_rad_s(wn_hz), zeta, m_d)
        except GainError as exc:
            raise ri.fatal(self, f'invalid target impedance: {exc}')
        self.target = target
        self.dynamics = ShoulderDynamics(self.params)
        self.law = ImpedanceLaw(self.dynamics, target,
                                ForceDistribution(self.dynamics.kinematics, self.params.force_limits))
        self.lag = ForceLagCompensation(self.params.force_time_constant, self.params.force_limits)
        self.residual = ResidualMonitor(target, residual_cutoff)

        self.pub_cmd = self.create_publisher(JointState, contract.ACTUATOR_COMMANDS, ri.PUBLISH_QOS)
        self.pub_err = self.create_publisher(Vector3Stamped, contract.IMPEDANCE_ERROR, ri.PUBLISH_QOS)
        self.pub_res = self.create_publisher(Vector3Stamped, contract.IMPEDANCE_RESIDUAL, ri.PUBLISH_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS, ri.DIAGNOSTICS_QOS)
        # torque and forces first: an executor that serves subscriptions in creation order then
        # takes the inputs of sample k before the state of sample k
        self.create_subscription(WrenchStamped, contract.EXTERNAL_TORQUE, self.on_torque, ri.LOOP_QOS)
        self.create_subscription(JointState, contract.ACTUATOR_STATES, self.on_actuators, ri.LOOP_QOS)
        self.create_subscription(JointState, contract.PLATFORM_STATE, self.on_state, ri.LOOP_QOS)
        self.create_subscription(JointTrajectory, contract.REFERENCE, self.on_reference, ri.REFERENCE_QOS)

        self.trajectory: CubicTrajectory | None = None
        self.hold: np.ndarray | None = None
        self.pending_reference: JointTrajectory | None = None
        self.torques: dict[int, np.ndarray] = {}       # stamp ns -> base-frame torque
        self.forces: dict[int, np.ndarray] = {}        # stamp ns -> measured forces
        self.last_t = None
        self.counts = {'samples': 0, 'rejected_states': 0, 'rejected_torques': 0,
                       'rejected_actuator_states': 0, 'references_accepted': 0,
                       'references_refused': 0, 'torque_missing': 0, 'force_missing': 0,
                       'saturated': 0}
        self.last_error = ''
        self.create_timer(1.0, self.publish_diagnostics)
        w = target.axis_natural_frequency() / (2 * np.pi)
        self.get_logger().info(
            f'impedance_controller: omega_n {np.round(w, 3).tolist()} Hz, zeta '
            f'{np.round(target.axis_damping_ratio(), 3).tolist()}, M_D diag '
            f'{np.diag(target.inertia).tolist()} kg m^2, K_D diag '
            f'{np.round(np.diag(target.stiffness), 3).tolist()} N m/rad, force-lag compensation '
            f'{"on" if self.lag_comp_on else "off"}; holding the current orientation until a '
            f'reference arrives on {self.resolve_topic_name(contract.REFERENCE)}')

    # ------------------------------------------------------------------ inputs
    def _count_reject(self, key: str, why: str):
        self.counts[key] += 1
        self.last_error = why
        self.get_logger().warn(f'{why}', throttle_duration_sec=1.0)

    def on_torque(self, msg: WrenchStamped):
        t = msg.wrench.torque
        v = np.array([t.x, t.y, t.z], dtype=float)
        if not np.all(np.isfinite(v)):
            self._count_reject('rejected_torques', f'external_torque rejected: non-finite {v.tolist()}')
            return
        self.torques[contract.stamp_to_ns(msg.header.stamp)] = v
        if len(self.torques) > 64:
            for k in sorted(self.torques)[:-32]:
                del self.torques[k]

    def on_actuators(self, msg: JointState):
        try:
            f = contract.ordered_values(msg.name, msg.effort, contract.ACTUATOR_NAMES, 'actuator_states.effort')
        except contract.MessageError as exc:
            self._count_reject('rejected_actuator_states', f'actuator_states rejected: {exc}')
            return
        self.forces[contract.stamp_to_ns(msg.header.stamp)] = np.array(f)
        if len(self.forces) > 64:
            for k in sorted(self.forces)[:-32]:
                del self.forces[k]

    def on_reference(self, msg: JointTrajectory):
        if self.last_t is None and (msg.header.stamp.sec == 0 and msg.header.stamp.nanosec == 0):
            # no state yet: start the reference with the first sample
            self.pending_reference = msg
            self._accept_diag('reference received; starts with the first platform_state sample')
            return
        self._install_reference(msg, self.last_t if self.last_t is not None else 0.0)

    def _current_desired(self, t):
        if self.trajectory is not None:
            return self.trajectory.sample(t).position
        return self.hold if self.hold is not None else np.zeros(3)

    def _install_reference(self, msg: JointTrajectory, now: float):
        stamp = contract.stamp_to_sec(msg.header.stamp)
        start = stamp if stamp > 0.0 else now
        try:
            self.trajectory = trajectory_from_msg(msg, start, self._current_desired(now),
                                                  self.params.angle_limits)
        except TrajectoryError as exc:
            self.counts['references_refused'] += 1
            self.last_error = f'reference refused: {exc}'
            self.get_logger().error(self.last_error)
            self.publish_diagnostics()
            return
        self.counts['references_accepted'] += 1
        self._accept_diag(f'reference accepted: {len(msg.points)} points from t = {start:.3f} s '
                          f'to {self.trajectory.end_time:.3f} s')

    def _accept_diag(self, text: str):
        self.get_logger().info(text)
        self.publish_diagnostics(text)

    # ------------------------------------------------------------------ the control step
    def on_state(self, msg: JointState):
        try:
            theta = np.array(contract.ordered_values(msg.name, msg.position, contract.JOINT_NAMES,
                                               'platform_state.position'))
            theta_dot = np.array(contract.ordered_values(msg.name, msg.velocity, contract.JOINT_NAMES,
                                                   'platform_state.velocity'))
        except contract.MessageError as exc:
            self._count_reject('rejected_states', f'platform_state rejected: {exc}')
            return
        t = contract.stamp_to_sec(msg.header.stamp)
        t_ns = contract.stamp_to_ns(msg.header.stamp)
        if self.last_t is not None and t <= self.last_t:
            self._count_reject('rejected_states', f'platform_state rejected: stamp {t:.6f} s does '
                               f'not follow {self.last_t:.6f} s')
            return
        if self.last_t is None:
            self.hold = theta.copy()
            if self.pending_reference is not None:
                self._install_reference(self.pending_reference, t)
                self.pending_reference = None
        if self.trajectory is not None:
            ref = self.trajectory.sample(t)
            th_d, th_d_dot, th_d_ddot = ref.position, ref.velocity, ref.acceleration
        else:
            th_d, th_d_dot, th_d_ddot = self.hold, np.zeros(3), np.zeros(3)
        tau_base = self._latest(self.torques, t_ns)
        if tau_base is None:
            tau_base = np.zeros(3)
            if self.torques:
                self.counts['torque_missing'] += 1
        tau_e = generalized_from_base_torque(theta, tau_base)
        out = self.law.compute(theta, theta_dot, th_d, th_d_dot, th_d_ddot, tau_e)
        forces = out.forces
        dt = t - self.last_t if self.last_t is not None else 0.0
        saturated = out.saturated
        if self.lag_comp_on:
            f_meas = self.forces.get(t_ns)
            if f_meas is None:
                self.counts['force_missing'] += 1
            else:
                forces, clipped = self.lag.command(forces, f_meas, dt)
                saturated = saturated or clipped
        if saturated:
            self.counts['saturated'] += 1
        cmd = JointState()
        cmd.header.stamp = msg.header.stamp
        cmd.name = list(contract.ACTUATOR_NAMES)
        cmd.effort = [float(f) for f in forces]
        self.pub_cmd.publish(cmd)

        res = self.residual.update(t, out.error, out.error_rate, tau_e)   # eq. 21
        self.last_t = t
        self.counts['samples'] += 1
        for pub, v in ((self.pub_err, out.error), (self.pub_res, res)):
            m = Vector3Stamped()
            m.header.stamp = msg.header.stamp
            m.header.frame_id = contract.BASE_FRAME
            m.vector.x, m.vector.y, m.vector.z = (float(x) for x in v)
            pub.publish(m)

    @staticmethod
    def _latest(store: dict, t_ns: int):
        if t_ns in store:
            return store[t_ns]
        older = [k for k in store if k <= t_ns]
        return store[max(older)] if older else None

    def publish_diagnostics(self, message: str = ''):
        bad = (self.counts['rejected_states'] + self.counts['rejected_torques']
               + self.counts['rejected_actuator_states'] + self.counts['references_refused'])
        level = DiagnosticStatus.OK if not bad else DiagnosticStatus.WARN
        values = dict(self.counts)
        values['reference_active'] = self.trajectory is not None
        values['last_stamp'] = self.last_t
        values['last_error'] = self.last_error
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [ri.diagnostic_status(
            f'{self.get_namespace().rstrip("/")}/impedance_controller', level,
            message or (self.last_error if bad else 'ok'), values)]
        self.pub_diag.publish(arr)


def main(argv=None):
    sys.exit(ri.run_node(ImpedanceControllerNode, argv if argv is not None else sys.argv))


if __name__ == '__main__':
    main()

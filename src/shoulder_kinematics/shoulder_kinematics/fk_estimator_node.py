"""fk_estimator: actuator lengths -> platform orientation and velocity (thin ROS adapter).

Subscribes actuator_states (LVDT lengths), publishes platform_state and platform_pose for every
valid sample, stamped with the sample's stamp. The math is shoulder_kinematics.estimator
(PlausibleEstimator), the checks shoulder_kinematics.plausibility.

A rejected sample (malformed, implausible, bad stamp) is not published, counted and logged
(WARN, throttled). `max_rejected_run` consecutive rejections are an ERROR (log and
/diagnostics): with no platform_state the controller commands nothing and the hardware side
goes to its safe state on its command timeout. A detected clock jump re-initialises the
velocity filter (WARN). Orientations beyond the workspace angle_limits (up to the
description's estimation_limits) are still published and flagged (`outside_workspace`).

External torque estimate (`torque_observer`, on by default): for every published sample the
external torque tau_e is estimated from the sample's Hall-effect forces (actuator_states
effort) and the estimated motion by the momentum observer of
shoulder_kinematics.external_torque, and published on external_torque_estimate (base frame,
the sample's stamp), after platform_state. The observer restarts (INFO log, counted
`torque_observer_resets`) whenever the estimator restarts or a sample is refused.
"""
from __future__ import annotations

import sys

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState

from shoulder_kinematics import contract
from shoulder_kinematics import ros_interface as ri
from shoulder_kinematics.estimator import EstimatorError, PlausibleEstimator
from shoulder_kinematics.external_torque import ExternalTorqueEstimator
from shoulder_kinematics.kinematics import KinematicsError
from shoulder_kinematics.plausibility import ImplausibleError, RunMonitor, StampError
from shoulder_kinematics.rotation import quaternion_from_angles


class FkEstimatorNode(Node):
    def __init__(self):
        super().__init__('fk_estimator')
        params_file = ri.declare(self, 'params_file', '',
                                 'robot description YAML; empty: the installed default')
        cutoff = ri.declare(self, 'velocity_cutoff_hz', 250.0,
                            'first-order low-pass cutoff on the velocity estimate [Hz]; 0: off',
                            float_range_=(0.0, 5000.0))
        ahead = ri.declare(self, 'max_ahead_periods', 100.0,
                           'a stamp more than this many sample periods after the last accepted '
                           'one is rejected (and does not become the reference)',
                           float_range_=(2.0, 1e9))
        jump = ri.declare(self, 'jump_samples', 5,
                          'this many consecutive rejected stamps on one new time line are a '
                          'clock jump: the estimator restarts there (WARN)', int_range_=(2, 100000))
        run = ri.declare(self, 'max_rejected_run', 20,
                         'this many consecutive rejected samples raise ERROR',
                         int_range_=(1, 1000000))
        self.publish_pose = ri.declare(self, 'publish_pose', True, 'publish platform_pose')
        self.params = ri.load_description(params_file)
        self._declare_torque_observer()
        self.estimator = PlausibleEstimator(self.params, cutoff, max_ahead_periods=ahead,
                                            jump_samples=jump)
        self.run = RunMonitor(run)
        self.error_latched = ''
        self.counts = {'implausible': 0, 'bad_stamp': 0, 'malformed': 0, 'clock_jumps': 0,
                       'outside_workspace': 0}
        b = self.estimator.checks.bounds
        self.pub_state = self.create_publisher(JointState, contract.PLATFORM_STATE, ri.PUBLISH_QOS)
        self.pub_pose = self.create_publisher(PoseStamped, contract.PLATFORM_POSE, ri.PUBLISH_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS, ri.DIAGNOSTICS_QOS)
        self.create_subscription(JointState, contract.ACTUATOR_STATES, self.on_sample, ri.LOOP_QOS)
        self.samples = 0
        self.rejected = 0
        self.last_error = ''
        self.last_residual = 0.0
        self.max_residual_seen = 0.0
        self.last_stamp = None
        self.outside = False
        ri.heartbeat_timer(self, self.publish_diagnostics)
        self._log_torque_observer()
        self.get_logger().info(
            f'fk_estimator: {self.resolve_topic_name(contract.ACTUATOR_STATES)} -> '
            f'{self.resolve_topic_name(contract.PLATFORM_STATE)}, velocity cutoff {cutoff:g} Hz, '
            f'parameters {self.params.source_file}; plausible: lengths '
            f'[{b.length_range[0]:.5g}, {b.length_range[1]:.5g}] m, FK residual <= '
            f'{b.max_residual:.3g} m, |rate| <= {[round(float(v), 1) for v in b.max_velocity]} '
            f'rad/s, angles within [{b.estimation_limits[0]:.4g}, '
            f'{b.estimation_limits[1]:.4g}] rad')

    # ------------------------------------------------------------------ external torque
    def _declare_torque_observer(self):
        self.torque_on = ri.declare(
            self, 'torque_observer', True,
            'estimate the external torque from the Hall-effect forces (momentum observer) and '
            'publish it on external_torque_estimate; read-only')
        gain = ri.declare(
            self, 'torque_observer_gain', 600.0,
            'bandwidth K_O of the momentum observer [1/s]: the estimate follows tau_e as a '
            'first-order low-pass 1 / (1 + s / K_O); its noise grows as K_O (velocity noise '
            'times K_O M); read-only', float_range_=(0.1, 5000.0))
        cutoff = ri.declare(
            self, 'torque_observer_input_cutoff_hz', 64.0,
            'first-order low-pass applied alike to theta_dot and to the actuator torque before '
            'the observer (keeps them time-aligned, cuts the velocity noise of the estimate); '
            '0: off; read-only', float_range_=(0.0, 5000.0))
        self.torque = None
        self.torque_resets = 0
        self.torque_published = 0
        if self.torque_on:
            from shoulder_kinematics.dynamics import ShoulderDynamics
            self.torque = ExternalTorqueEstimator(ShoulderDynamics(self.params), gain, cutoff)
            self.pub_torque = self.create_publisher(
                WrenchStamped, contract.EXTERNAL_TORQUE_ESTIMATE, ri.PUBLISH_QOS)

    def _log_torque_observer(self):
        if self.torque is None:
            self.get_logger().info('external torque observer off (torque_observer false): '
                                   'no external_torque_estimate')
            return
        self.get_logger().info(
            f'external torque observer: momentum observer, gain '
            f'{float(self.torque.gain[0]):g} 1/s (time constant '
            f'{1e3 / float(self.torque.gain[0]):.3g} ms), input low-pass '
            f'{self.torque.input_cutoff_hz:g} Hz, from the actuator_states forces -> '
            f'{self.resolve_topic_name(contract.EXTERNAL_TORQUE_ESTIMATE)} (base frame)')

    def _torque_reset(self, why: str):
        """Restart the observer (its history no longer describes the motion)."""
        if self.torque is None or not self.torque.observer.started:
            return
        self.torque.reset()
        self.torque_resets += 1
        self.get_logger().info(f'external torque observer restarted: {why}',
                               throttle_duration_sec=1.0)

    def _torque_update(self, msg, est):
        """tau_e of one published sample -> external_torque_estimate (same stamp)."""
        if self.torque is None:
            return
        try:
            forces = contract.ordered_values(msg.name, msg.effort, contract.ACTUATOR_NAMES,
                                             'actuator_states.effort')
        except contract.MessageError as exc:
            self.last_error = f'no external torque estimate for this sample: {exc}'
            self.get_logger().warn(self.last_error, throttle_duration_sec=1.0)
            self.counts['torque_unusable'] = self.counts.get('torque_unusable', 0) + 1
            self._torque_reset('the sample\'s forces are unusable')
            return
        try:
            t = self.torque.update(est.stamp, est.theta, est.theta_dot, forces)
        except (ValueError, np.linalg.LinAlgError) as exc:
            self._torque_reset(f'observer update failed: {exc}')
            return
        out = WrenchStamped()
        out.header.stamp = msg.header.stamp
        out.header.frame_id = contract.BASE_FRAME
        q = out.wrench.torque
        q.x, q.y, q.z = (float(v) for v in t.base)
        self.pub_torque.publish(out)
        self.torque_published += 1

    def _torque_diag_values(self) -> dict:
        if self.torque is None:
            return {'torque_observer': False}
        return {'torque_observer': True,
                'torque_observer_gain': float(self.torque.gain[0]),
                'torque_observer_input_cutoff_hz': self.torque.input_cutoff_hz,
                'torque_estimates': self.torque_published,
                'torque_observer_resets': self.torque_resets}

    # ------------------------------------------------------------------ samples
    def reject(self, why: str, kind: str):
        self._torque_reset(f'sample refused ({kind})')
        self.rejected += 1
        self.counts[kind] += 1
        self.last_error = why
        self.get_logger().warn(f'rejected actuator_states sample ({kind}): {why}',
                               throttle_duration_sec=1.0)
        if self.run.bad():
            self.error_latched = (f'{self.run.limit} consecutive actuator_states samples '
                                  f'rejected, last: {why}; platform_state not published')
            self.get_logger().error(self.error_latched)
            self.publish_diagnostics()

    def on_sample(self, msg: JointState):
        try:
            lengths = contract.ordered_values(msg.name, msg.position, contract.ACTUATOR_NAMES,
                                        'actuator_states.position')
            est = self.estimator.update(contract.stamp_to_ns(msg.header.stamp), lengths)
        except contract.MessageError as exc:
            self.reject(str(exc), 'malformed')
            return
        except StampError as exc:
            self.reject(str(exc), 'bad_stamp')
            return
        except (KinematicsError, ImplausibleError, EstimatorError) as exc:
            self.reject(str(exc), 'implausible')
            return
        t = contract.stamp_to_sec(msg.header.stamp)
        self.run.good()
        if est.jump:
            self._torque_reset('clock jump: the estimator restarted')
            self.counts['clock_jumps'] += 1
            self.get_logger().warn(
                f'clock jump: stamps moved from {self.estimator.guard.jump_from * 1e-9:.6f} s '
                f'to {t:.6f} s; velocity filter re-initialised')
        if est.outside_workspace:
            self.counts['outside_workspace'] += 1
            self.get_logger().warn(f'platform outside the workspace: theta '
                                   f'{[round(float(x), 4) for x in est.theta]} rad (still '
                                   f'estimated)', throttle_duration_sec=1.0)
        self.outside = est.outside_workspace
        self.samples += 1
        self.last_residual = est.residual
        self.max_residual_seen = max(self.max_residual_seen, est.residual)
        self.last_stamp = t
        out = JointState()
        out.header.stamp = msg.header.stamp
        out.header.frame_id = contract.BASE_FRAME
        out.name = list(contract.JOINT_NAMES)
        out.position = est.theta.tolist()
        out.velocity = est.theta_dot.tolist()
        self.pub_state.publish(out)
        if self.publish_pose:
            pose = PoseStamped()
            pose.header = out.header
            q = quaternion_from_angles(est.theta)
            o = pose.pose.orientation
            o.x, o.y, o.z, o.w = (float(v) for v in q)
            self.pub_pose.publish(pose)
        self._torque_update(msg, est)

    def publish_diagnostics(self):
        """ERROR while a run of rejections lasts, and once for a run that ended since the last
        publication; WARN for any rejection, clock jump or orientation outside the workspace."""
        warn = self.rejected or self.counts['clock_jumps'] or self.counts['outside_workspace']
        if self.error_latched:
            level, text = DiagnosticStatus.ERROR, self.error_latched
            if not self.run.in_error:
                self.error_latched = ''
        elif warn:
            level = DiagnosticStatus.WARN
            text = (f'{self.rejected} samples rejected: {self.last_error}' if self.rejected
                    else f'{self.counts["outside_workspace"]} samples outside the workspace, '
                         f'{self.counts["clock_jumps"]} clock jumps')
        else:
            level, text = DiagnosticStatus.OK, 'ok'
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [ri.diagnostic_status(
            f'{self.get_namespace().rstrip("/")}/fk_estimator', level, text,
            {'samples': self.samples, 'rejected': self.rejected, **self.counts,
             'rejected_run': self.run.run, 'outside_workspace_now': self.outside,
             'last_residual_m': f'{self.last_residual:.3e}',
             'max_residual_m': f'{self.max_residual_seen:.3e}',
             'last_stamp': self.last_stamp, **self._torque_diag_values()})]
        self.pub_diag.publish(arr)


def main(argv=None):
    sys.exit(ri.run_node(FkEstimatorNode, argv if argv is not None else sys.argv))


if __name__ == '__main__':
    main()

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

`lvdt_fault_isolation` (default false): the LVDT monitor (shoulder_kinematics.lvdt_monitor).
An isolated sensor is excluded for the rest of the run (WARN naming the actuator, published
at once, and on every heartbeat); a fault detected but not isolated within
`lvdt_isolation_window` stops the estimate for good (ERROR, every later sample rejected as
`lvdt_fault`): the controller then has nothing to command and the hardware side goes to its
safe state on its command timeout, the path of any estimator fault.
"""
from __future__ import annotations

import sys

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState

from shoulder_kinematics import contract
from shoulder_kinematics import ros_interface as ri
from shoulder_kinematics.estimator import EstimatorError, LvdtFaultError, PlausibleEstimator
from shoulder_kinematics.kinematics import KinematicsError
from shoulder_kinematics.plausibility import ImplausibleError, RunMonitor, StampError
from shoulder_kinematics.rotation import quaternion_from_angles


class FkEstimatorNode(Node):
    def __init__(self):
        super().__init__('fk_estimator')
        self.throttled = ri.Throttled(self)   # hot-path warnings: 1 s per call site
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
        isolation = ri.declare(self, 'lvdt_fault_isolation', False,
                               'monitor the four LVDT lengths for one faulty sensor '
                               '(shoulder_kinematics.lvdt_monitor): detect at k sigma of the '
                               'description, isolate and continue on three lengths (WARN), or '
                               'stop estimating if it cannot isolate (ERROR); false: an '
                               'inconsistent set is rejected sample by sample')
        iso_window = ri.declare(self, 'lvdt_isolation_window', 0.1,
                                'seconds of sample time after a detection within which the '
                                'faulty LVDT must be isolated (meanwhile: the four-length '
                                'estimate); after it: not isolated, ERROR',
                                float_range_=(0.005, 1.0))
        fit_window = ri.declare(self, 'lvdt_fit_window', 0.2,
                                'seconds of sample history the isolation judges the motion on',
                                float_range_=(0.02, 2.0))
        torque_rate = ri.declare(self, 'lvdt_filter_torque_rate', 1.0,
                                 'after an LVDT exclusion: the three-length filter '
                                 '(shoulder_kinematics.three_length_filter; predicts with the '
                                 'model and the measured forces of actuator_states effort, '
                                 'corrects with the three lengths), random-walk intensity of its '
                                 'unmodelled torque [N m/sqrt(s)]; 0: the plain three-length FK',
                                 float_range_=(0.0, 1e6))
        torque_step = ri.declare(self, 'lvdt_filter_torque_step', 10.0,
                                 'the three-length filter: size of an external-torque step to '
                                 'expect [N m]; its covariance is inflated by it when the '
                                 'innovations say a step came (chi2 test); 0: never',
                                 float_range_=(0.0, 1e6))
        self.params = ri.load_description(params_file)
        self.estimator = PlausibleEstimator(self.params, cutoff, max_ahead_periods=ahead,
                                            jump_samples=jump, lvdt_fault_isolation=isolation,
                                            lvdt_isolation_window=iso_window,
                                            lvdt_fit_window=fit_window,
                                            lvdt_filter_torque_rate=torque_rate,
                                            lvdt_filter_torque_step=torque_step)
        self.lvdt_text = ''           # WARN: the excluded sensor; ERROR: not isolated
        self.lvdt_level = DiagnosticStatus.OK
        self.run = RunMonitor(run)
        self.error_latched = ''
        self.counts = {'implausible': 0, 'bad_stamp': 0, 'malformed': 0, 'clock_jumps': 0,
                       'outside_workspace': 0, 'lvdt_fault': 0, 'lvdt_suspect': 0}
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
        self.get_logger().info(
            f'fk_estimator: {self.resolve_topic_name(contract.ACTUATOR_STATES)} -> '
            f'{self.resolve_topic_name(contract.PLATFORM_STATE)}, velocity cutoff {cutoff:g} Hz, '
            f'parameters {self.params.source_file}; plausible: lengths '
            f'[{b.length_range[0]:.5g}, {b.length_range[1]:.5g}] m, FK residual <= '
            f'{b.max_residual:.3g} m, |rate| <= {[round(float(v), 1) for v in b.max_velocity]} '
            f'rad/s, angles within [{b.estimation_limits[0]:.4g}, '
            f'{b.estimation_limits[1]:.4g}] rad')

    def reject(self, why: str, kind: str):
        self.rejected += 1
        self.counts[kind] += 1
        self.last_error = why
        self.throttled.warn(f'rejected actuator_states sample ({kind}): {why}')
        if self.run.bad():
            self.error_latched = (f'{self.run.limit} consecutive actuator_states samples '
                                  f'rejected, last: {why}; platform_state not published')
            self.get_logger().error(self.error_latched)
            self.publish_diagnostics()

    def on_sample(self, msg: JointState):
        try:
            lengths = contract.ordered_values(msg.name, msg.position, contract.ACTUATOR_NAMES,
                                        'actuator_states.position')
            forces = (contract.ordered_values(msg.name, msg.effort, contract.ACTUATOR_NAMES,
                                              'actuator_states.effort')
                      if self.estimator.needs_forces else None)
            est = self.estimator.update(contract.stamp_to_ns(msg.header.stamp), lengths, forces)
        except contract.MessageError as exc:
            self.reject(str(exc), 'malformed')
            return
        except StampError as exc:
            self.reject(str(exc), 'bad_stamp')
            return
        except LvdtFaultError as exc:
            if self.lvdt_level != DiagnosticStatus.ERROR:
                self.lvdt_level, self.lvdt_text = DiagnosticStatus.ERROR, (
                    f'{exc}; platform_state no longer published (safe state on the hardware '
                    f'side\'s command timeout)')
                self.get_logger().error(self.lvdt_text)
            self.reject(str(exc), 'lvdt_fault')
            self.publish_diagnostics()
            return
        except (KinematicsError, ImplausibleError, EstimatorError) as exc:
            self.reject(str(exc), 'implausible')
            return
        self.lvdt_event()
        t = contract.stamp_to_sec(msg.header.stamp)
        self.run.good()
        if est.jump:
            self.counts['clock_jumps'] += 1
            self.get_logger().warn(
                f'clock jump: stamps moved from {self.estimator.guard.jump_from * 1e-9:.6f} s '
                f'to {t:.6f} s; velocity filter re-initialised')
        if est.outside_workspace:
            self.counts['outside_workspace'] += 1
            self.throttled.warn(f'platform outside the workspace: theta '
                                f'{[round(float(x), 4) for x in est.theta]} rad (still '
                                f'estimated)')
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

    def lvdt_event(self):
        """Log and publish the LVDT monitor's news of the last accepted sample."""
        v = self.estimator.verdict
        if v is None:
            return
        if v.state == 'suspect':
            self.counts['lvdt_suspect'] += 1
        if not v.newly:
            return
        if v.state == 'suspect':
            self.get_logger().warn(v.message)
        elif v.state == 'isolated':
            self.lvdt_level, self.lvdt_text = DiagnosticStatus.WARN, (
                f'{v.message}; estimating on the other three')
            self.get_logger().warn(self.lvdt_text)
            self.publish_diagnostics()
        elif v.message:
            self.get_logger().info(v.message)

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
        if self.lvdt_level > level or (self.lvdt_level == level and self.lvdt_text
                                       and level != DiagnosticStatus.OK):
            level, text = self.lvdt_level, self.lvdt_text
        mon = self.estimator.monitor
        if mon is not None and mon.state == 'suspect' and level == DiagnosticStatus.OK:
            level, text = DiagnosticStatus.WARN, (
                f'LVDT inconsistency detected at t = {mon.detected_at:.3f} s, isolating '
                f'(four-length estimate meanwhile)')
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [ri.diagnostic_status(
            f'{self.get_namespace().rstrip("/")}/fk_estimator', level, text,
            {'samples': self.samples, 'rejected': self.rejected, **self.counts,
             'rejected_run': self.run.run, 'outside_workspace_now': self.outside,
             'last_residual_m': f'{self.last_residual:.3e}',
             'max_residual_m': f'{self.max_residual_seen:.3e}',
             'last_stamp': self.last_stamp,
             **({'lvdt_excluded': contract.ACTUATOR_NAMES[self.estimator.excluded()]
                 if self.estimator.excluded() is not None else '',
                 'lvdt_state': self.estimator.monitor.state}
                if self.estimator.monitor is not None else {})})]
        self.pub_diag.publish(arr)


def main(argv=None):
    sys.exit(ri.run_node(FkEstimatorNode, argv if argv is not None else sys.argv))


if __name__ == '__main__':
    main()

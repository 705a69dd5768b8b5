"""fk_estimator: actuator lengths -> platform orientation and velocity (thin ROS adapter).

Subscribes actuator_states (LVDT lengths), publishes platform_state and platform_pose for every
valid sample, stamped with the sample's stamp. The math is shoulder_kinematics.estimator.
"""
from __future__ import annotations

import sys

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState

from shoulder_kinematics import contract
from shoulder_kinematics import ros_interface as ri
from shoulder_kinematics.estimator import EstimatorError, StateEstimator
from shoulder_kinematics.kinematics import KinematicsError, ShoulderKinematics
from shoulder_kinematics.rotation import quaternion_from_angles


class FkEstimatorNode(Node):
    def __init__(self):
        super().__init__('fk_estimator')
        params_file = ri.declare(self, 'params_file', '',
                                 'robot description YAML; empty: the installed default')
        cutoff = ri.declare(self, 'velocity_cutoff_hz', 250.0,
                            'first-order low-pass cutoff on the velocity estimate [Hz]; 0: off',
                            float_range_=(0.0, 5000.0))
        max_res = ri.declare(self, 'max_residual', 1e-3,
                             'largest RMS length mismatch [m] accepted from FK; above it the '
                             'sample is rejected as inconsistent', float_range_=(1e-9, 0.1))
        self.publish_pose = ri.declare(self, 'publish_pose', True, 'publish platform_pose')
        self.params = ri.load_description(params_file)
        self.kin = ShoulderKinematics(self.params, max_residual=max_res)
        self.estimator = StateEstimator(self.kin, cutoff)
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
        ri.heartbeat_timer(self, self.publish_diagnostics)
        self.get_logger().info(
            f'fk_estimator: {self.resolve_topic_name(contract.ACTUATOR_STATES)} -> '
            f'{self.resolve_topic_name(contract.PLATFORM_STATE)}, velocity cutoff {cutoff:g} Hz, '
            f'parameters {self.params.source_file}')

    def reject(self, why: str):
        self.rejected += 1
        self.last_error = why
        self.get_logger().warn(f'rejected actuator_states sample: {why}',
                               throttle_duration_sec=1.0)

    def on_sample(self, msg: JointState):
        try:
            lengths = contract.ordered_values(msg.name, msg.position, contract.ACTUATOR_NAMES,
                                        'actuator_states.position')
            t = contract.stamp_to_sec(msg.header.stamp)
            est = self.estimator.update(t, lengths)
        except (contract.MessageError, KinematicsError, EstimatorError) as exc:
            self.reject(str(exc))
            return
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

    def publish_diagnostics(self):
        level = DiagnosticStatus.OK if not self.rejected else DiagnosticStatus.WARN
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [ri.diagnostic_status(
            f'{self.get_namespace().rstrip("/")}/fk_estimator', level,
            'ok' if not self.rejected else f'{self.rejected} samples rejected: {self.last_error}',
            {'samples': self.samples, 'rejected': self.rejected,
             'last_residual_m': f'{self.last_residual:.3e}',
             'max_residual_m': f'{self.max_residual_seen:.3e}',
             'last_stamp': self.last_stamp})]
        self.pub_diag.publish(arr)


def main(argv=None):
    sys.exit(ri.run_node(FkEstimatorNode, argv if argv is not None else sys.argv))


if __name__ == '__main__':
    main()

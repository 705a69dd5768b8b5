"""driver_template: the skeleton of a real Hydraulic Shoulder hardware driver.

A driver speaks the plant's side of the topic contract, so the estimator and the controller
run unchanged against the real machine (start them with `bringup --no-plant`):

* publish `actuator_states` (sensor_msgs/JointState; names actuator_1..4; position = LVDT
  length [m]; effort = Hall-effect force [N]; header.stamp = the sample time) at the control
  rate;
* publish `external_torque` (geometry_msgs/WrenchStamped; torque about C in the base frame
  [N m]; same stamp) if a torque sensor is fitted, else zeros;
* subscribe `actuator_commands` (sensor_msgs/JointState; effort = force command [N]; stamp =
  the sample it answers) and send the forces to the servo valves;
* publish `/diagnostics`.

In this repository it reads from and writes to nothing but its topics: the places where real
I/O belongs are marked `REAL I/O`. As shipped it publishes a fixed set of lengths (the
platform at rest at theta = 0) so that a test can feed it, and it logs that it is a template.
"""
from __future__ import annotations

import math
import sys

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState

from shoulder_kinematics import contract
from shoulder_kinematics import ros_interface as ri
from shoulder_kinematics.kinematics import ShoulderKinematics


class DriverTemplate(Node):
    def __init__(self):
        super().__init__('driver')
        self.rate = ri.declare(self, 'rate_hz', 1000.0, 'sample rate [Hz]',
                               float_range_=(1.0, 10000.0))
        params_file = ri.declare(self, 'params_file', '',
                                 'robot description YAML; empty: the installed default')
        self.params = ri.load_description(params_file)
        self.kin = ShoulderKinematics(self.params)
        self.f_min, self.f_max = self.params.force_limits
        self.pub_states = self.create_publisher(JointState, contract.ACTUATOR_STATES, ri.PUBLISH_QOS)
        self.pub_torque = self.create_publisher(WrenchStamped, contract.EXTERNAL_TORQUE, ri.PUBLISH_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS, ri.DIAGNOSTICS_QOS)
        self.create_subscription(JointState, contract.ACTUATOR_COMMANDS, self.on_command, ri.LOOP_QOS)
        self.commands = 0
        self.rejected = 0
        self.last_forces = [0.0] * 4
        self.create_timer(1.0 / self.rate, self.sample)
        self.create_timer(1.0, self.publish_diagnostics)
        self.get_logger().warn(
            'driver_template: this is a TEMPLATE, not a driver: it talks to no hardware and '
            'publishes the lengths of the platform at rest (theta = 0). Replace the REAL I/O '
            'sections to drive the machine.')

    def read_sensors(self):
        """REAL I/O: read the four LVDT lengths [m] and Hall-effect forces [N] here."""
        return self.kin.lengths((0.0, 0.0, 0.0)).tolist(), list(self.last_forces)

    def read_torque_sensor(self):
        """REAL I/O: read the external torque about C, base frame [N m], if a sensor is fitted."""
        return (0.0, 0.0, 0.0)

    def write_forces(self, forces):
        """REAL I/O: send the force set-points [N] to the four servo-valve force loops here."""
        self.last_forces = list(forces)

    def sample(self):
        stamp = self.get_clock().now().to_msg()
        lengths, forces = self.read_sensors()
        w = WrenchStamped()
        w.header.stamp = stamp
        w.header.frame_id = contract.BASE_FRAME
        w.wrench.torque.x, w.wrench.torque.y, w.wrench.torque.z = self.read_torque_sensor()
        self.pub_torque.publish(w)
        js = JointState()
        js.header.stamp = stamp
        js.name = list(contract.ACTUATOR_NAMES)
        js.position = [float(x) for x in lengths]
        js.effort = [float(x) for x in forces]
        self.pub_states.publish(js)

    def on_command(self, msg: JointState):
        try:
            f = contract.ordered_values(msg.name, msg.effort, contract.ACTUATOR_NAMES, 'actuator_commands.effort')
        except contract.MessageError as exc:
            self.rejected += 1
            self.get_logger().warn(f'command rejected, holding zero force: {exc}',
                                   throttle_duration_sec=1.0)
            self.write_forces([0.0] * 4)
            return
        self.commands += 1
        self.write_forces([min(self.f_max, max(self.f_min, x)) for x in f])

    def publish_diagnostics(self):
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [ri.diagnostic_status(
            f'{self.get_namespace().rstrip("/")}/driver',
            DiagnosticStatus.WARN, 'template driver: no hardware',
            {'commands': self.commands, 'rejected': self.rejected,
             'last_forces': [round(x, 3) for x in self.last_forces if math.isfinite(x)]})]
        self.pub_diag.publish(arr)


def main(argv=None):
    sys.exit(ri.run_node(DriverTemplate, argv if argv is not None else sys.argv))


if __name__ == '__main__':
    main()

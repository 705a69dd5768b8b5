"""driver_template: the skeleton of a real Hydraulic Shoulder hardware driver.

A driver is a concrete class of `shoulder_sim.hardware_interface.HardwareInterface`, like the
simulated plant: the base speaks the plant's side of the topic contract (actuator_states,
external_torque, actuator_commands, /diagnostics), so the estimator and the controller run
unchanged against the real machine (start them with `bringup --no-plant`), and every safety
behaviour is inherited: command validation, force and rate limits, the command watchdog,
stale/future refusal, command ownership, the safe state (valves centred) on every fault,
diagnostics and the lifecycle. A driver writes only the three methods below, where the real
I/O belongs (marked `REAL I/O`):

* `read()`: the four LVDT lengths [m], the four Hall-effect forces [N] and, if a torque
  sensor is fitted, the torque about C in the base frame [N m], stamped with the sample time;
  raise (or return NaN) if the sensors cannot be read: the base goes to the safe state;
* `write(forces)`: send four force set-points [N] to the servo-valve force loops;
* `safe_state()`: centre the servo valves (zero spool opening): the oil columns lock the
  actuators at their lengths. It must work whatever state the driver is in.
and, if needed, `configure_hardware()` (open the I/O, check it; raise to refuse) and
`cleanup_hardware()`.

As shipped it talks to no hardware: `read()` returns the lengths of the platform at rest
(theta = 0) and the last force set-points, and it logs that it is a template. With
`fake_hardware: true` its I/O is a simulated machine instead (shoulder_sim.plant's physics,
stepped in real time), so that the contract and fault tests, and a user, can exercise the
inherited safety behaviour without a machine.
"""
from __future__ import annotations

import sys

import numpy as np

from shoulder_kinematics import ros_interface as ri
from shoulder_kinematics.kinematics import ShoulderKinematics
from shoulder_sim.hardware_interface import HardwareInterface, HardwareSample


class TemplateIO:
    """REAL I/O placeholders: replace the bodies with the machine's I/O."""

    def __init__(self, params):
        self.rest_lengths = ShoulderKinematics(params).lengths((0.0, 0.0, 0.0))
        self.forces = np.zeros(4)
        self.valves_centred = True

    def read(self, stamp_ns: int) -> HardwareSample:
        # REAL I/O: read the four LVDT lengths [m], Hall-effect forces [N], torque sensor [N m]
        return HardwareSample(stamp_ns, self.rest_lengths.copy(), self.forces.copy(), np.zeros(3))

    def write(self, forces) -> None:
        # REAL I/O: send the force set-points [N] to the four servo-valve force loops
        self.forces = np.array(forces, dtype=float)
        self.valves_centred = False

    def safe_state(self) -> None:
        # REAL I/O: centre the four servo valves (zero spool opening)
        self.valves_centred = True


class FakeHardwareIO:
    """A simulated machine behind the driver's I/O (fake_hardware: true): the plant's physics,
    advanced by the wall time between two samples (actuator dynamics on, no noise)."""

    def __init__(self, params, theta0, period: float, torque=(0.0, 0.0, 0.0),
                 torque_start: float = 0.0):
        from shoulder_sim.plant import PlantSimulator, hold_force
        self.sim = PlantSimulator(params, substeps=2, actuator_dynamics=True, noise=False,
                                  theta0=theta0)
        self.sim.forces = hold_force(params, theta0)
        self.period = period
        self.torque = np.array(torque, dtype=float)     # generalized [N m]
        self.torque_start = float(torque_start)         # sim time [s]
        self.sim.hold()

    def tau(self) -> np.ndarray:
        return self.torque if self.sim.time >= self.torque_start else np.zeros(3)

    def read(self, stamp_ns: int) -> HardwareSample:
        from shoulder_kinematics.rotation import base_from_generalized_torque
        s = self.sim.sense()
        return HardwareSample(stamp_ns, s.lengths, s.forces,
                              base_from_generalized_torque(self.sim.theta, self.tau()))

    def write(self, forces) -> None:
        self.sim.step(forces, self.tau(), self.period)

    def safe_state(self) -> None:
        self.sim.step_hold(self.tau(), self.period)


class DriverTemplate(HardwareInterface):
    status_name = 'driver'

    def __init__(self):
        super().__init__('driver', default_rate=1000.0)
        self.fake = ri.declare(self, 'fake_hardware', False,
                               'simulate the machine behind read/write/safe_state (tests, '
                               'validation) instead of the REAL I/O placeholders')
        self.theta0 = ri.declare(self, 'fake_initial_theta', [0.0, 0.0, 0.0],
                                 'fake_hardware: initial orientation [rad]')
        self.fake_torque = ri.declare(self, 'fake_torque', [0.0, 0.0, 0.0],
                                      'fake_hardware: a generalized external torque [N m] ...')
        self.fake_torque_start = ri.declare(self, 'fake_torque_start', 0.0,
                                            '... applied from this time of the simulated '
                                            'machine on (periods x 1/rate_hz) [s]',
                                            float_range_=(0.0, 1e9))
        self.io = None
        if not self.fake:
            self.get_logger().warn(
                'driver_template: this is a TEMPLATE, not a driver: it talks to no hardware and '
                'publishes the lengths of the platform at rest (theta = 0). Replace the REAL I/O '
                'sections to drive the machine.')
        self.start()

    def configure_hardware(self):
        if self.fake:
            if len(self.theta0) != 3 or len(self.fake_torque) != 3:
                raise ValueError('fake_initial_theta and fake_torque need 3 values each')
            self.io = FakeHardwareIO(self.params, self.theta0, self.dt, self.fake_torque,
                                     self.fake_torque_start)
        else:
            self.io = TemplateIO(self.params)

    def cleanup_hardware(self):
        self.io = None

    # the three methods a real driver writes (here delegated to the I/O object)
    def read(self) -> HardwareSample:
        return self.io.read(self.get_clock().now().nanoseconds)

    def write(self, forces) -> None:
        self.io.write(forces)

    def safe_state(self) -> None:
        self.io.safe_state()

    def safe_state_now(self):
        if self.fake:
            self.io.sim.hold()
        else:
            self.io.safe_state()

    def hardware_values(self) -> dict:
        v = {'fake_hardware': self.fake}
        if self.fake and self.io is not None:
            v['theta'] = ','.join(f'{x:.6f}' for x in self.io.sim.theta)
            v['holding'] = self.io.sim.holding
            v['fake_time'] = f'{self.io.sim.time:.6f}'
        elif self.io is not None:
            v['valves_centred'] = self.io.valves_centred
            v['last_forces'] = ','.join(f'{x:.3f}' for x in self.io.forces)
        return v


def main(argv=None):
    sys.exit(ri.run_node(DriverTemplate, argv if argv is not None else sys.argv))


if __name__ == '__main__':
    main()

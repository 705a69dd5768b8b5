"""plant: the hardware-simulating node (thin ROS adapter around shoulder_sim.plant).

Publishes, per control sample k (sim time t_k = k / rate_hz): /clock, external_torque (base
frame), actuator_states (LVDT lengths, Hall-effect forces) and sim/true_state. Takes
actuator_commands (force per actuator, stamped with the sample they answer).

Timing modes (parameter `mode`):
* lockstep: the plant advances one period only once the command answering its latest sample
  has arrived. A command that has not arrived after `command_timeout` wall seconds is counted
  as late and the plant steps with the last valid command.
* realtime: a wall-clock timer steps the plant at rate_hz with the latest command; a command
  answering a sample more than `stale_periods` periods old counts as stale.
A rejected command (NaN/inf, wrong count, unknown names) is logged and counted, and the plant
then holds zero force until a valid command arrives.
"""
from __future__ import annotations

import statistics
import sys
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from shoulder_kinematics import contract
from shoulder_kinematics import ros_interface as ri
from shoulder_kinematics.rotation import base_from_generalized_torque
from shoulder_sim.plant import PlantSimulator, hold_force
from shoulder_sim.scenario import TorquePulse, pulses_torque


class PlantNode(Node):
    def __init__(self):
        super().__init__('plant')
        d = ri.declare
        params_file = d(self, 'params_file', '', 'robot description YAML; empty: the installed default')
        self.mode = d(self, 'mode', 'lockstep', 'timing mode: lockstep | realtime',
                      additional='one of: lockstep, realtime')
        self.rate = d(self, 'rate_hz', 1000.0, 'control rate [Hz]', float_range_=(10.0, 10000.0))
        substeps = d(self, 'substeps', 2, 'RK4 steps per control period', int_range_=(1, 100))
        act = d(self, 'actuator_dynamics', True,
                'model the first-order force loop (bandwidth from the description)')
        noise = d(self, 'sensor_noise', False, 'add seeded Gaussian noise to lengths and forces')
        seed = d(self, 'noise_seed', 0, 'seed of the sensor noise', int_range_=(0, 2**31 - 1))
        self.duration = d(self, 'duration', 0.0, 'stop stepping at this sim time [s]; 0: never',
                          float_range_=(0.0, 1e9))
        self.command_timeout = d(self, 'command_timeout', 0.5,
                                 'lockstep: wall seconds to wait for a command before stepping '
                                 'with the last one (counted as late)', float_range_=(0.001, 60.0))
        self.stale_periods = d(self, 'stale_periods', 5,
                               'realtime: a command answering a sample older than this many '
                               'periods is stale', int_range_=(1, 100000))
        self.autostart = d(self, 'autostart', True,
                           'start as soon as a command publisher is matched; false: wait for '
                           'the sim/start service (bringup uses this)')
        theta0 = d(self, 'initial_theta', [0.0, 0.0, 0.0], 'initial orientation [rad]')
        p_start = d(self, 'torque_pulse_start', [0.0], 'external torque pulse starts [s]; '
                    'with torque_pulse_end, torque_pulse_torque (3 per pulse, generalized N m) '
                    'and torque_pulse_rise_time. [0.0] with torque [0.0]: no pulses')
        p_end = d(self, 'torque_pulse_end', [0.0], 'external torque pulse ends [s]')
        p_tau = d(self, 'torque_pulse_torque', [0.0], '3 generalized torques [N m] per pulse')
        p_rise = d(self, 'torque_pulse_rise_time', [0.0], 'rise/fall time per pulse [s]')
        if self.mode not in ('lockstep', 'realtime'):
            raise ri.fatal(self, f'mode must be lockstep or realtime, got {self.mode!r}')
        self.pulses = self._pulses(p_start, p_end, p_tau, p_rise)
        self.params = ri.load_description(params_file)
        if len(theta0) != 3:
            raise ri.fatal(self, 'initial_theta must have 3 values')
        self.sim = PlantSimulator(self.params, substeps=substeps, actuator_dynamics=act,
                                  noise=noise, seed=seed, theta0=theta0)
        self.sim.forces = hold_force(self.params, theta0)
        self.dt = 1.0 / self.rate
        self.k = 0
        self.command = self.sim.forces.copy()
        self.command_ok = True
        self.started = False
        self.finished = False
        self.waiting_since = None
        self.answered = True
        self.counts = {'steps': 0, 'commands': 0, 'late': 0, 'stale': 0, 'rejected': 0,
                       'ignored_old': 0, 'saturated_steps': 0, 'end_stop_steps': 0}
        self.last_error = ''
        self.publish_wall: dict[int, float] = {}
        self.latencies: list[float] = []
        self.wall_start = None
        self.tau_gen = np.zeros(3)
        self.step_timer = None       # realtime mode: the wall-clock stepping timer

        self.pub_clock = self.create_publisher(Clock, contract.CLOCK, ri.PUBLISH_QOS)
        self.pub_states = self.create_publisher(JointState, contract.ACTUATOR_STATES, ri.PUBLISH_QOS)
        self.pub_torque = self.create_publisher(WrenchStamped, contract.EXTERNAL_TORQUE, ri.PUBLISH_QOS)
        self.pub_true = self.create_publisher(JointState, contract.TRUE_STATE, ri.PUBLISH_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS, ri.DIAGNOSTICS_QOS)
        self.sub_cmd = self.create_subscription(JointState, contract.ACTUATOR_COMMANDS, self.on_command,
                                                ri.LOOP_QOS)
        self.create_service(Trigger, contract.START_SERVICE, self.on_start)
        self.create_timer(0.02 if self.mode == 'lockstep' else 0.5, self.watchdog)
        self.create_timer(1.0, self.publish_diagnostics)
        self.get_logger().info(
            f'plant: mode {self.mode}, {self.rate:g} Hz, {substeps} RK4 substeps, actuator '
            f'dynamics {"on" if act else "off"}, sensor noise {"on (seed %d)" % seed if noise else "off"}, '
            f'{len(self.pulses)} torque pulse(s), duration '
            f'{self.duration:g} s; {"waiting for a command publisher" if self.autostart else "waiting for sim/start"}')

    def _pulses(self, start, end, tau, rise):
        if list(tau) == [0.0] and list(start) == [0.0]:
            return []
        n = len(start)
        if len(end) != n or len(tau) != 3 * n or len(rise) not in (1, n):
            raise ri.fatal(self, (
                f'torque pulses: {n} starts need {n} ends, {3 * n} torques and 1 or {n} rise '
                f'times (got {len(end)}, {len(tau)}, {len(rise)})'))
        out = []
        for i in range(n):
            r = rise[i] if len(rise) == n else rise[0]
            if not end[i] > start[i] or r < 0.0:
                raise ri.fatal(self, f'torque pulse {i}: needs end > start and rise >= 0')
            out.append(TorquePulse(float(start[i]), float(end[i]),
                                   tuple(float(x) for x in tau[3 * i:3 * i + 3]), float(r)))
        return out

    # ------------------------------------------------------------------ start
    def on_start(self, request, response):
        if self.started:
            response.success, response.message = False, 'already started'
            return response
        self.begin()
        response.success, response.message = True, f'started in {self.mode} mode'
        return response

    def begin(self):
        self.started = True
        self.wall_start = time.monotonic()
        self.get_logger().info(f'simulation starts ({self.mode})')
        self.publish_sample()
        if self.mode == 'realtime':
            self.step_timer = self.create_timer(self.dt, self.realtime_tick)

    # ------------------------------------------------------------------ sample publishing
    def publish_sample(self):
        t = self.k * self.dt
        stamp = contract.sec_to_stamp(t, type(Clock().clock))
        clk = Clock()
        clk.clock = stamp
        self.pub_clock.publish(clk)
        # the scenario's torque is sampled at the control rate and held over the period
        self.tau_gen = np.array(pulses_torque(self.pulses, t))
        w = WrenchStamped()
        w.header.stamp = stamp
        w.header.frame_id = contract.BASE_FRAME
        tb = base_from_generalized_torque(self.sim.theta, self.tau_gen)
        w.wrench.torque.x, w.wrench.torque.y, w.wrench.torque.z = (float(v) for v in tb)
        self.pub_torque.publish(w)
        s = self.sim.sense()
        js = JointState()
        js.header.stamp = stamp
        js.name = list(contract.ACTUATOR_NAMES)
        js.position = s.lengths.tolist()
        js.effort = s.forces.tolist()
        self.publish_wall[int(round(t * 1e9))] = time.monotonic()
        if len(self.publish_wall) > 2000:
            for key in sorted(self.publish_wall)[:-1000]:
                del self.publish_wall[key]
        self.pub_states.publish(js)
        tr = JointState()
        tr.header.stamp = stamp
        tr.header.frame_id = contract.BASE_FRAME
        tr.name = list(contract.JOINT_NAMES)
        tr.position = self.sim.theta.tolist()
        tr.velocity = self.sim.theta_dot.tolist()
        self.pub_true.publish(tr)
        self.answered = False
        self.waiting_since = time.monotonic()

    def advance(self):
        f = self.command if self.command_ok else np.zeros(4)
        self.sim.step(f, self.tau_gen, self.dt)
        self.k += 1
        self.counts['steps'] += 1
        if self.sim.saturated:
            self.counts['saturated_steps'] += 1
        if self.sim.end_stop_active:
            self.counts['end_stop_steps'] += 1
        if self.duration > 0.0 and self.k * self.dt >= self.duration - 1e-12:
            self.finished = True
            self.get_logger().info(f'simulation finished at t = {self.k * self.dt:.3f} s '
                                   f'({self.counts["steps"]} steps)')
            if self.step_timer is not None:
                self.step_timer.cancel()
            self.publish_sample()     # the final state
            self.publish_diagnostics()
            return
        self.publish_sample()

    # ------------------------------------------------------------------ commands
    def on_command(self, msg: JointState):
        try:
            f = contract.ordered_values(msg.name, msg.effort, contract.ACTUATOR_NAMES, 'actuator_commands.effort')
        except contract.MessageError as exc:
            self.counts['rejected'] += 1
            self.last_error = f'command rejected, holding zero force: {exc}'
            self.get_logger().warn(self.last_error, throttle_duration_sec=1.0)
            self.command_ok = False
            valid = False
        else:
            valid = True
        stamp_ns = contract.stamp_to_ns(msg.header.stamp)
        current_ns = int(round(self.k * self.dt * 1e9))
        sent = self.publish_wall.get(stamp_ns)
        if sent is not None:
            self.latencies.append(time.monotonic() - sent)
            if len(self.latencies) > 5000:
                del self.latencies[:2500]
        if valid:
            self.command = np.array(f)
            self.command_ok = True
            self.counts['commands'] += 1
        if not self.started or self.finished:
            return
        if self.mode == 'lockstep':
            if stamp_ns != current_ns:
                self.counts['ignored_old'] += 1
                return
            if not self.answered:
                self.answered = True
                self.advance()
        elif current_ns - stamp_ns > self.stale_periods * self.dt * 1e9:
            self.counts['stale'] += 1

    def realtime_tick(self):
        if self.finished:
            return
        self.advance()

    def watchdog(self):
        if not self.started:
            if self.autostart and self.sub_cmd.get_publisher_count() > 0:
                self.begin()
            return
        if self.mode != 'lockstep' or self.finished or self.answered:
            return
        if time.monotonic() - self.waiting_since > self.command_timeout:
            self.counts['late'] += 1
            self.get_logger().warn(
                f'no command for t = {self.k * self.dt:.3f} s within {self.command_timeout:g} s: '
                f'stepping with the last command (late #{self.counts["late"]})',
                throttle_duration_sec=1.0)
            self.answered = True
            self.advance()

    # ------------------------------------------------------------------ diagnostics
    def publish_diagnostics(self):
        t = self.k * self.dt
        wall = time.monotonic() - self.wall_start if self.wall_start else 0.0
        lat = sorted(self.latencies[-2000:])
        values = dict(self.counts)
        values.update({
            'mode': self.mode, 'sim_time': f'{t:.6f}', 'started': self.started,
            'finished': self.finished, 'wall_time': f'{wall:.3f}',
            'real_time_factor': f'{t / wall:.4f}' if wall > 0 else '0',
            'loop_rate_hz': f'{self.counts["steps"] / wall:.1f}' if wall > 0 else '0',
            'latency_median_ms': f'{statistics.median(lat) * 1e3:.3f}' if lat else '',
            'latency_p90_ms': f'{lat[int(0.9 * (len(lat) - 1))] * 1e3:.3f}' if lat else '',
            'last_error': self.last_error,
        })
        bad = self.counts['rejected'] or self.counts['late'] or self.counts['stale']
        arr = DiagnosticArray()
        arr.header.stamp = contract.sec_to_stamp(t, type(Clock().clock))
        arr.status = [ri.diagnostic_status(
            f'{self.get_namespace().rstrip("/")}/plant',
            DiagnosticStatus.WARN if bad else DiagnosticStatus.OK,
            'finished' if self.finished else ('running' if self.started else 'waiting'), values)]
        self.pub_diag.publish(arr)


def main(argv=None):
    sys.exit(ri.run_node(PlantNode, argv if argv is not None else sys.argv))


if __name__ == '__main__':
    main()

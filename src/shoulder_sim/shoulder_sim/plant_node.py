"""plant: the simulated machine, one concrete class of the hardware interface
(shoulder_sim.hardware_interface; the physics is shoulder_sim.plant).

Publishes, per control sample k (sim time t_k = k / rate_hz): /clock, external_torque (base
frame), actuator_states (LVDT lengths, Hall-effect forces) and sim/true_state. Takes
actuator_commands (force per actuator, stamped with the sample they answer). Every safety
behaviour (validation, watchdog, ownership, safe state, diagnostics, lifecycle) is the base's;
the plant implements read(), write(forces) (integrate one period with the forces) and
safe_state() (integrate one period with the valves centred: the oil-column hold).

Timing modes (parameter `mode`):
* lockstep: the plant advances one period only once the command answering its newest sample
  has arrived. If none has arrived after `command_timeout` wall seconds it enters the safe
  state and goes on stepping, held, at rate_hz on wall time (nobody to wait for).
* realtime: a wall-clock timer steps the plant at rate_hz.
Start: with `autostart` (default) the node configures and activates itself and the simulation
starts once a command publisher is matched; with autostart false (bringup) the `sim/start`
service configures, activates and starts it. A state the model cannot integrate halts the
simulation: safe state, ERROR diagnostics naming the state, no further samples.
"""
from __future__ import annotations

import sys
import time

import numpy as np
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from shoulder_kinematics import contract
from shoulder_kinematics import ros_interface as ri
from shoulder_kinematics.rotation import base_from_generalized_torque
from shoulder_sim.force_sensor_faults import HallFaultParameters
from shoulder_sim.hardware_interface import HardwareError, HardwareInterface, HardwareSample
from shoulder_sim.plant import ACTUATOR_MODELS, PlantSimulator, PlantStateError, hold_force
from shoulder_sim.scenario import TorquePulse, pulses_torque
from shoulder_sim.sensor_faults import LvdtFault, LvdtFaultModel, SensorFaultError


class PlantNode(HardwareInterface, HallFaultParameters):
    status_name = 'plant'

    def __init__(self):
        super().__init__('plant', default_rate=1000.0)
        d = ri.declare
        self.mode = d(self, 'mode', 'lockstep', 'timing mode: lockstep | realtime',
                      additional='one of: lockstep, realtime')
        self.substeps = d(self, 'substeps', 2, 'RK4 steps per control period', int_range_=(1, 100))
        self.act = d(self, 'actuator_dynamics', True,
                     'model the first-order force loop (bandwidth from the description)')
        self.actuator_model = d(
            self, 'actuator_model', 'first_order',
            'actuator model: first_order (the force loop as a first-order lag, bandwidth from the '
            'description) | ideal (the command acts at once) | hydraulic (servo valves, chamber '
            'pressures, friction and the drive force loop, shoulder_sim.hydraulics)',
            additional='one of: ideal, first_order, hydraulic')
        self.fl_crossover = d(self, 'force_loop_crossover_hz', 0.0,
                              'hydraulic: crossover omega_c / 2 pi of the drive force loop [Hz]; '
                              '0: derived so that its lag equals the description force_bandwidth',
                              float_range_=(0.0, 2000.0))
        self.fl_ratio = d(self, 'force_loop_integral_ratio', -1.0,
                          'hydraulic: omega_z / omega_c, the zero of the drive PI relative to its '
                          'crossover (0: P with feed-forward); -1: the description',
                          float_range_=(-1.0, 10.0))
        self.fl_rate = d(self, 'force_loop_rate_hz', 0.0,
                         'hydraulic: rate of the drive force loop [Hz]; 0: the description',
                         float_range_=(0.0, 100000.0))
        self.noise = d(self, 'sensor_noise', False, 'add seeded Gaussian noise to lengths and forces')
        self.seed = d(self, 'noise_seed', 0, 'seed of the sensor noise', int_range_=(0, 2**31 - 1))
        self.duration = d(self, 'duration', 0.0, 'stop stepping at this sim time [s]; 0: never',
                          float_range_=(0.0, 1e9))
        self.theta0 = d(self, 'initial_theta', [0.0, 0.0, 0.0], 'initial orientation [rad]')
        p_start = d(self, 'torque_pulse_start', [0.0], 'external torque pulse starts [s]; '
                    'with torque_pulse_end, torque_pulse_torque (3 per pulse, generalized N m) '
                    'and torque_pulse_rise_time. [0.0] with torque [0.0]: no pulses')
        p_end = d(self, 'torque_pulse_end', [0.0], 'external torque pulse ends [s]')
        p_tau = d(self, 'torque_pulse_torque', [0.0], '3 generalized torques [N m] per pulse')
        p_rise = d(self, 'torque_pulse_rise_time', [0.0], 'rise/fall time per pulse [s]')
        f_act = d(self, 'lvdt_fault_actuator', '', 'simulated LVDT fault: the actuator whose '
                  'reading is faulty (shoulder_sim.sensor_faults); empty with kind none',
                  additional='one of: actuator_1 .. actuator_4, or empty')
        f_kind = d(self, 'lvdt_fault_kind', 'none', 'simulated LVDT fault: none | stuck (frozen '
                   'at its reading from lvdt_fault_start) | drift (lvdt_fault_rate m/s from '
                   'lvdt_fault_start)', additional='one of: none, stuck, drift')
        f_start = d(self, 'lvdt_fault_start', 0.0, 'sim time the LVDT fault begins [s]',
                    float_range_=(0.0, 1e9))
        f_rate = d(self, 'lvdt_fault_rate', 0.0, 'drift rate of the faulty LVDT reading [m/s]',
                   float_range_=(-1.0, 1.0))
        try:
            self.lvdt_fault = LvdtFault(f_act, f_kind, float(f_start), float(f_rate))
        except SensorFaultError as exc:
            raise ri.fatal(self, str(exc)) from exc
        self.lvdt_faults = LvdtFaultModel(self.lvdt_fault)
        self._declare_physics()
        if self.mode not in ('lockstep', 'realtime'):
            raise ri.fatal(self, f'mode must be lockstep or realtime, got {self.mode!r}')
        if self.actuator_model not in ACTUATOR_MODELS:
            raise ri.fatal(self, f'actuator_model must be one of {", ".join(ACTUATOR_MODELS)}, '
                                 f'got {self.actuator_model!r}')
        if not self.act and self.actuator_model != 'first_order':
            raise ri.fatal(self, f'actuator_dynamics false (the ideal model) contradicts '
                                 f'actuator_model {self.actuator_model!r}: set only one')
        if not self.act:
            self.actuator_model = 'ideal'
        if len(self.theta0) != 3:
            raise ri.fatal(self, 'initial_theta must have 3 values')
        self.pulses = self._pulses(p_start, p_end, p_tau, p_rise)
        self.hall_fault = self.declare_hall_fault()    # simulated Hall sensor fault, or None
        self.lockstep = self.mode == 'lockstep'
        self.defer_sampling = True      # the simulation starts on a matched publisher / sim/start
        self.sim = None
        self.k = 0
        self.finished = False
        self.tau_gen = np.zeros(3)
        self.plant_counts = {'saturated_steps': 0, 'end_stop_steps': 0, 'hold_steps': 0}
        self.pub_clock = self.create_publisher(Clock, contract.CLOCK, ri.PUBLISH_QOS)
        self.pub_true = self.create_publisher(JointState, contract.TRUE_STATE, ri.PUBLISH_QOS)
        self.create_service(Trigger, contract.START_SERVICE, self.on_start)
        self.create_timer(0.02, self.autostart_check)
        self.get_logger().info(
            f'plant: mode {self.mode}, {self.rate:g} Hz, {self.substeps} RK4 substeps, actuator '
            f'model {self.actuator_model}, sensor noise '
            f'{"on (seed %d)" % self.seed if self.noise else "off"}, {len(self.pulses)} torque '
            f'pulse(s), LVDT fault {self.lvdt_fault.kind}'
            f'{"" if self.lvdt_fault.kind == "none" else " on " + self.lvdt_fault.actuator}, '
            f'duration {self.duration:g} s; '
            f'{"waiting for a command publisher" if self.autostart else "waiting for sim/start"}')
        self.start()

    def _declare_physics(self):
        """The plant's own physics (model mismatch, shoulder_sim.mismatch) and its virtual
        wall (shoulder_sim.wall); the controller keeps the nominal description."""
        from shoulder_sim.mismatch import MismatchError, ModelMismatch
        from shoulder_sim.wall import VirtualWall
        d = ri.declare
        ms = d(self, 'mass_scale', 1.0, "plant's mass / the description's (model mismatch)",
               float_range_=(0.5, 2.0))
        ins = d(self, 'inertia_scale', 1.0, "plant's inertia about the centre of mass / the "
                "description's", float_range_=(0.5, 2.0))
        com = d(self, 'com_offset', [0.0, 0.0, 0.0], "plant's centre of mass minus the "
                "description's, body frame [m], each within +-0.1")
        fric = d(self, 'viscous_friction', [0.0, 0.0, 0.0], 'viscous generalized friction '
                 'per axis [N m s/rad], each in [0, 100]; the nominal model has none')
        w_axis = d(self, 'wall_axis', '', 'virtual wall axis: theta_x | theta_y | theta_z; '
                   'empty: no wall', additional='one of: "", theta_x, theta_y, theta_z')
        w_angle = d(self, 'wall_angle', 0.0, 'virtual wall position on its axis [rad]',
                    float_range_=(-1.0, 1.0))
        w_k = d(self, 'wall_stiffness', 5000.0, 'virtual wall stiffness K_w [N m/rad]',
                float_range_=(1.0, 1e6))
        w_b = d(self, 'wall_damping', 0.0, 'virtual wall damping B_w [N m s/rad]',
                float_range_=(0.0, 1e4))
        w_side = d(self, 'wall_side', 1, 'virtual wall side: 1, beyond wall_angle in the '
                   'positive direction; -1, in the negative', int_range_=(-1, 1))
        try:
            self.mismatch = ModelMismatch(float(ms), float(ins),
                                          tuple(float(x) for x in com),
                                          tuple(float(x) for x in fric))
        except (MismatchError, TypeError) as exc:
            raise ri.fatal(self, f'model mismatch parameters: {exc}') from exc
        self.wall = None
        if w_axis:
            from shoulder_kinematics.rotation import AXES
            if w_axis not in AXES:
                raise ri.fatal(self, f'wall_axis must be one of {AXES} or empty, got {w_axis!r}')
            try:
                self.wall = VirtualWall(AXES.index(w_axis), float(w_angle), float(w_k),
                                        float(w_b), int(w_side))
            except ValueError as exc:
                raise ri.fatal(self, f'virtual wall parameters: {exc}') from exc
        self.get_logger().info(
            f'plant physics: model mismatch {self.mismatch.describe()}; '
            + (f'virtual wall on {self.wall.axis_name} at {self.wall.angle:g} rad (side '
               f'{self.wall.side:+d}), K_w {self.wall.stiffness:g} N m/rad, B_w '
               f'{self.wall.damping:g} N m s/rad' if self.wall else 'no virtual wall'))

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

    # ------------------------------------------------------------------ hardware
    def configure_hardware(self):
        from shoulder_sim.mismatch import deviated_parameters
        physical = deviated_parameters(self.params, self.mismatch)
        try:
            self.sim = PlantSimulator(
                self.params, substeps=self.substeps, actuator_model=self.actuator_model,
                noise=self.noise, seed=self.seed, theta0=self.theta0,
                force_loop_crossover_hz=self.fl_crossover,
                force_loop_integral_ratio=None if self.fl_ratio < 0.0 else self.fl_ratio,
                force_loop_rate_hz=self.fl_rate or None, physical=physical, wall=self.wall)
        except ValueError as exc:
            raise HardwareError(f'plant model: {exc}') from exc
        self.sim.forces = hold_force(physical, self.theta0)
        self.lvdt_faults = LvdtFaultModel(self.lvdt_fault)
        if self.sim.hydraulic:
            lp = self.sim.loop
            self.get_logger().info(
                f'hydraulic actuators: drive force loop at {1.0 / lp.dt:g} Hz, crossover '
                f'{lp.omega_c / (2 * np.pi):.1f} Hz, PI zero ratio {lp.omega_i / lp.omega_c ** 2:g}, '
                f'equivalent lag {lp.equivalent_lag * 1e3:.3f} ms, -3 dB bandwidth '
                f'{lp.bandwidth():.1f} Hz (blocked rod, linear)')
        self.k = 0
        self.finished = False

    def cleanup_hardware(self):
        self.sim = None

    def read(self) -> HardwareSample:
        t = self.k * self.dt
        # the scenario's torque is sampled at the control rate and held over the period
        self.tau_gen = np.array(pulses_torque(self.pulses, t))
        s = self.sim.sense()
        forces = s.forces if self.hall_fault is None else self.hall_fault.apply(t, s.forces)
        return HardwareSample(stamp_ns=self.k * self.period_ns,
                              lengths=self.lvdt_faults.apply(t, s.lengths),
                              forces=forces,
                              # the measured external torque: the pulses and the wall's contact
                              torque=base_from_generalized_torque(
                                  self.sim.theta, self.tau_gen + self.sim.contact_torque()))

    def write(self, forces):
        self._advance(lambda: self.sim.step(forces, self.tau_gen, self.dt))

    def safe_state(self):
        self._advance(lambda: self.sim.step_hold(self.tau_gen, self.dt))

    def safe_state_now(self):
        if self.sim is not None:
            self.sim.hold()       # valves centred now; the next period integrates the hold

    def _advance(self, step):
        try:
            step()
        except PlantStateError as exc:
            self.halt(f'impossible plant state at t = {self.k * self.dt:.6f} s: {exc}')
            return
        self.k += 1
        c = self.plant_counts
        c['saturated_steps'] += int(self.sim.saturated)
        c['end_stop_steps'] += int(self.sim.end_stop_active)
        c['hold_steps'] += int(self.sim.holding)
        if self.sim.hydraulic:
            c['valve_saturated_steps'] = c.get('valve_saturated_steps', 0) + int(
                self.sim.valve_saturated)
        if self.duration > 0.0 and self.k * self.dt >= self.duration - 1e-12:
            self.finished = True
            self.get_logger().info(f'simulation finished at t = {self.k * self.dt:.3f} s '
                                   f'({self.counts["steps"] + 1} steps)')

    def sampling_finished(self) -> bool:
        return self.finished

    def publish_first(self, sample: HardwareSample):
        clk = Clock()
        clk.clock = contract.ns_to_stamp(sample.stamp_ns, type(Clock().clock))
        self.pub_clock.publish(clk)        # sim time first: the sample's topics follow

    def publish_extra(self, sample: HardwareSample):
        stamp = contract.ns_to_stamp(sample.stamp_ns, type(Clock().clock))
        tr = JointState()
        tr.header.stamp = stamp
        tr.header.frame_id = contract.BASE_FRAME
        tr.name = list(contract.JOINT_NAMES)
        tr.position = self.sim.theta.tolist()
        tr.velocity = self.sim.theta_dot.tolist()
        self.pub_true.publish(tr)

    # ------------------------------------------------------------------ start
    def on_start(self, request, response):
        if self.sampling:
            response.success, response.message = False, 'already started'
            return response
        if not self.bring_up():
            response.success = False
            response.message = f'cannot activate: {self.hardware_error or self.lifecycle_label()}'
            return response
        self.begin_sampling()
        response.success, response.message = True, f'started in {self.mode} mode'
        return response

    def autostart_check(self):
        if (self.autostart and not self.sampling and not self.halted
                and self.lifecycle_label() == 'active' and self.sub_cmd.get_publisher_count() > 0):
            self.begin_sampling()

    def hardware_values(self) -> dict:
        t = self.k * self.dt
        wall = time.monotonic() - self.wall_start if self.wall_start else 0.0
        g = self.guard
        values = dict(self.plant_counts)
        values.update({
            'mode': self.mode, 'sim_time': f'{t:.6f}', 'started': self.sampling or self.finished,
            'finished': self.finished, 'wall_time': f'{wall:.3f}',
            'real_time_factor': f'{t / wall:.4f}' if wall > 0 else '0',
            'loop_rate_hz': f'{self.counts["steps"] / wall:.1f}' if wall > 0 else '0',
            'stale': g.counts['refused_stale'] if g else 0,
            'last_error': (g.fault.detail if g and g.fault else self.last_refusal),
        })
        if self.sim is not None:
            values['theta'] = ','.join(f'{x:.6f}' for x in self.sim.theta)
            values['holding'] = self.sim.holding
            values['actuator_model'] = self.sim.actuator_model
            if self.sim.hydraulic:
                p_a, p_b = self.sim.pressures
                values['pressure_a'] = ','.join(f'{x:.0f}' for x in p_a)
                values['pressure_b'] = ','.join(f'{x:.0f}' for x in p_b)
                values['rk4_steps_per_period'] = self.sim.hyd_substeps
        return values


def main(argv=None):
    sys.exit(ri.run_node(PlantNode, argv if argv is not None else sys.argv))


if __name__ == '__main__':
    main()

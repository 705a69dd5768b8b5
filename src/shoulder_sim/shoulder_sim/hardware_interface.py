"""The hardware side of the topic contract, once: a managed (rclpy.lifecycle) node that the
simulated plant and every real driver derive from, as ros2_control's hardware components do.

A concrete hardware class implements only
* `read()` -> HardwareSample: the sensors of one sample (stamp, LVDT lengths, Hall-effect
  forces, the external torque about C in the base frame if a sensor is fitted);
* `write(forces)`: send four force set-points [N] for the coming period;
* `safe_state()`: centre the valves for the coming period (each actuator locked at its length
  by its oil column).
and optionally `configure_hardware()` / `cleanup_hardware()` (open/close, check the hardware),
`publish_extra(sample)` and `hardware_values()` (extra diagnostics).

The base owns everything else; the decisions are in the ROS-free `CommandGuard`
(`shoulder_sim.command_guard`), this node only feeds it:
* sampling: every cycle actuates (write or safe_state), then reads and publishes
  actuator_states and external_torque, stamped with the sample time. A timer at rate_hz drives
  the cycles; a lockstep subclass (the plant) may instead cycle once the command answering the
  newest sample has arrived (`lockstep`), with `command_timeout` wall seconds to wait;
* actuator_commands: validated (contract.ordered_values) and judged by the guard (stale,
  future, out of order, foreign source, malformed), force limits, force rate limit, the
  command watchdog, the release ramp;
* command ownership: the owner is the node named by `command_source`, else the first source
  seen; the graph's publishers of actuator_commands are polled at 10 Hz;
* the safe state on every fault, including read()/write() raising or read() returning
  non-finite or wrongly sized values;
* /diagnostics at `diagnostics_rate_hz` in every lifecycle state (the heartbeat): OK, WARN
  (not driving, or a degradation beyond its threshold), ERROR (the latched safe state);
* lifecycle: configure (load the description, build the guard, configure_hardware),
  activate (start sampling if not yet, accept commands: ARMED), deactivate (safe state,
  refuse commands; sampling goes on, holding), cleanup (stop sampling, cleanup_hardware),
  shutdown, error processing (safe state). With `autostart` (default) the node configures
  and activates itself at start, so `ros2 run` works without a lifecycle manager.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from sensor_msgs.msg import JointState

from shoulder_kinematics import contract
from shoulder_kinematics import ros_interface as ri
from shoulder_sim import command_guard as cg

GRAPH_POLL_PERIOD = 0.1     # s: how often the publishers of actuator_commands are listed
LATE_FACTOR = 1.5           # a timer cycle more than 1.5 periods after the previous is late
INJECTABLE = ('', 'read_raises', 'read_nan', 'write_raises')


@dataclass
class HardwareSample:
    stamp_ns: int
    lengths: np.ndarray       # LVDT [m], actuator order
    forces: np.ndarray        # Hall-effect [N]
    torque: np.ndarray        # external torque about C, base frame [N m]


class HardwareError(RuntimeError):
    """The hardware cannot be used (configure fails) or misbehaves (safe state)."""


class HardwareInterface(LifecycleNode):
    """Base of the plant and of every driver; see the module docstring."""

    status_name = 'hardware'

    def __init__(self, node_name: str, *, default_rate: float = 1000.0):
        super().__init__(node_name)
        self.throttled = ri.Throttled(self)   # hot-path warnings: 1 s per call site
        d = ri.declare
        self.rate = d(self, 'rate_hz', default_rate, 'sample (control) rate [Hz]',
                      float_range_=(1.0, 10000.0))
        self.params_file = d(self, 'params_file', '',
                             'robot description YAML; empty: the installed default')
        self.autostart = d(self, 'autostart', True,
                           'configure and activate at start (no lifecycle manager needed)')
        self.timeout_periods = d(self, 'timeout_periods', 20,
                                 'command watchdog: safe state when the newest accepted command '
                                 'answers a sample more than this many periods old',
                                 int_range_=(1, 100000))
        self.stale_periods = d(self, 'stale_periods', 20,
                               'a command answering a sample more than this many periods old '
                               'is stale: refused', int_range_=(1, 100000))
        self.command_timeout = d(self, 'command_timeout', 2.0,
                                 'lockstep: wall seconds to wait for the command answering the '
                                 'newest sample; then the safe state (and stepping goes on at '
                                 'rate_hz)', float_range_=(0.001, 600.0))
        self.command_source = d(self, 'command_source', '',
                                'fully qualified node name allowed to command; empty: the '
                                'first source seen')
        self.release_count = d(self, 'release_count', 3,
                               'consecutive valid commands that leave the armed safe state',
                               int_range_=(1, 100000))
        self.release_rate = d(self, 'release_rate', 2.0e4,
                              'on release, the set-points slew from the held forces to the '
                              'commanded ones at this rate [N/s]', float_range_=(1.0, 1.0e9))
        self.force_rate_limit = d(self, 'force_rate_limit', 1.0e6,
                                  'bound on |dF/dt| of each force set-point [N/s] (default: '
                                  'full scale in about one force-loop time constant)',
                                  float_range_=(1.0, 1.0e10))
        self.diag_rate = d(self, 'diagnostics_rate_hz', 1.0 / contract.HEARTBEAT_PERIOD,
                           'heartbeat: /diagnostics rate in every state [Hz], steady clock '
                           '(bringup calls a node silent for its --heartbeat-timeout, 4 s, hung)',
                           float_range_=(1.0, 100.0))
        self.inject = d(self, 'inject_hardware_fault', '',
                        'validation only: make read() raise (read_raises), return NaN '
                        '(read_nan) or write() raise (write_raises) after '
                        'inject_after_samples samples', additional='one of: "", ' +
                        ', '.join(INJECTABLE[1:]))
        self.inject_after = d(self, 'inject_after_samples', 0,
                              'samples published before the injected hardware fault',
                              int_range_=(0, 2**31 - 1))
        if self.inject not in INJECTABLE:
            raise ri.fatal(self, f'inject_hardware_fault must be one of {INJECTABLE}, '
                                 f'got {self.inject!r}')
        self.period_ns = int(round(1e9 / self.rate))
        self.dt = self.period_ns * 1e-9
        self.guard: cg.CommandGuard | None = None
        self.params = None
        self.lockstep = False         # a subclass may set it before configure
        self.defer_sampling = False   # a subclass starts sampling itself (begin_sampling)
        self.sampling = False
        self.halted = ''              # the hardware cannot go on (e.g. impossible plant state)
        self.hardware_error = ''
        self.cycle_timer = None
        self.timer_running = False
        self.wall_start = None
        self.answered = True
        self.waiting_since = 0.0
        self.last_cycle_wall = None
        self.late_cycles = 0
        self.window_cycles = 0
        self.window_late = 0
        self.samples = 0
        self.latencies: list[float] = []
        self.publish_wall: dict[int, float] = {}
        self.last_sample: HardwareSample | None = None
        self.last_refusal = ''
        self.reported_fault = None
        self.safe_at_samples = ''
        # answered: commands carrying the stamp of a sample published here; answered_in_period:
        # of those, received less than one period after the sample's publication (bench)
        self.counts = {'steps': 0, 'commands': 0, 'late': 0, 'rejected': 0, 'answered': 0,
                       'answered_in_period': 0}

        self.pub_states = self.create_publisher(JointState, contract.ACTUATOR_STATES, ri.PUBLISH_QOS)
        self.pub_torque = self.create_publisher(WrenchStamped, contract.EXTERNAL_TORQUE, ri.PUBLISH_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS, ri.DIAGNOSTICS_QOS)
        self.sub_cmd = self.create_subscription(JointState, contract.ACTUATOR_COMMANDS,
                                                self.on_command, ri.LOOP_QOS)
        ri.heartbeat_timer(self, self.publish_diagnostics, 1.0 / self.diag_rate)
        self.create_timer(GRAPH_POLL_PERIOD, self.poll_graph)
        self.create_timer(0.02, self.lockstep_watchdog)

    # ------------------------------------------------------------------ to implement
    def read(self) -> HardwareSample:
        raise NotImplementedError

    def write(self, forces) -> None:
        raise NotImplementedError

    def safe_state(self) -> None:
        raise NotImplementedError

    def configure_hardware(self) -> None:
        """Open and check the hardware; raise HardwareError to refuse configuring."""

    def cleanup_hardware(self) -> None:
        """Release the hardware."""

    def publish_first(self, sample: HardwareSample) -> None:
        """Publish what must precede a sample's contract topics (the plant's /clock)."""

    def publish_extra(self, sample: HardwareSample) -> None:
        """Publish a subclass's extra topics of one sample (after the contract topics)."""

    def hardware_values(self) -> dict:
        """A subclass's extra diagnostics values."""
        return {}

    def sampling_finished(self) -> bool:
        """True when a subclass has nothing more to sample (e.g. the plant's duration)."""
        return False

    # ------------------------------------------------------------------ start
    def start(self):
        """After the subclass's __init__: configure and activate if autostart."""
        if self.autostart:
            self.bring_up()

    def bring_up(self) -> bool:
        """Configure (if unconfigured) and activate; True when active."""
        label = self.lifecycle_label()
        if label == 'unconfigured':
            if self.trigger_configure() != TransitionCallbackReturn.SUCCESS:
                return False
            label = self.lifecycle_label()
        if label == 'inactive':
            if self.trigger_activate() != TransitionCallbackReturn.SUCCESS:
                return False
        return self.lifecycle_label() == 'active'

    def lifecycle_label(self) -> str:
        return self._state_machine.current_state[1]

    # ------------------------------------------------------------------ lifecycle
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            self.params = ri.load_description(self.params_file)
            self.guard = cg.CommandGuard(cg.GuardConfig(
                period_ns=self.period_ns, force_limits=tuple(self.params.force_limits),
                timeout_periods=self.timeout_periods, stale_periods=self.stale_periods,
                force_rate_limit=self.force_rate_limit, release_count=self.release_count,
                release_rate=self.release_rate, owner=self.command_source))
            self.configure_hardware()
        except Exception as exc:  # noqa: BLE001 - configure fails with the reason
            self.hardware_error = f'configure failed: {type(exc).__name__}: {exc}'
            self.get_logger().error(self.hardware_error)
            return TransitionCallbackReturn.FAILURE
        self.hardware_error = ''
        self.get_logger().info(
            f'configured: {self.rate:g} Hz, watchdog {self.timeout_periods} periods, stale after '
            f'{self.stale_periods} periods, release after {self.release_count} commands ramped at '
            f'{self.release_rate:g} N/s, rate limit {self.force_rate_limit:g} N/s, command '
            f'source {self.command_source or "(first seen)"}')
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.guard.activate()
        self.get_logger().info('active: holding (valves centred) until a fresh command stream '
                               f'({self.release_count} commands) arrives')
        if not self.sampling and not self.defer_sampling:
            self.begin_sampling()
        elif self.sampling and self.lockstep:
            # back to lockstep: a fresh sample for the controller to answer
            self.stop_timer()
            self.cycle()
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.guard.deactivate()
        self.get_logger().info('inactive: safe state (valves centred), commands refused')
        self._safe_now()
        if self.sampling and self.lockstep:
            self.start_timer()        # nobody to wait for: the held plant goes on at rate_hz
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.stop_sampling()
        self.cleanup_hardware()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        if self.guard is not None:
            self.guard.deactivate()
            self._safe_now()
        self.stop_sampling()
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        if self.guard is not None:
            self.guard.enter_safe(cg.HARDWARE_STATE, 'lifecycle error processing')
            self._safe_now()
        return TransitionCallbackReturn.SUCCESS

    def close(self):
        """Called by run_node before the node is destroyed: leave the hardware safe."""
        if self.guard is not None and self.sampling:
            self.guard.deactivate()
            self._safe_now()
            self.stop_sampling()

    def _safe_now(self):
        """Command the safe state right away (not waiting for the next cycle)."""
        if self.halted:
            return
        try:
            self.safe_state_now()
        except Exception as exc:  # noqa: BLE001
            self.hardware_error = f'safe_state() raised {type(exc).__name__}: {exc}'
            self.get_logger().fatal(self.hardware_error)

    def safe_state_now(self):
        """Centre the valves immediately; a real driver's safe_state() does that already. The
        plant overrides it (its safe_state() integrates a period)."""
        self.safe_state()

    # ------------------------------------------------------------------ sampling
    def begin_sampling(self):
        self.sampling = True
        self.wall_start = time.monotonic()
        self.get_logger().info(f'sampling starts ({"lockstep" if self.lockstep else "timer"}, '
                               f'{self.rate:g} Hz)')
        self.sample()
        if not self.lockstep:
            self.start_timer()

    def start_timer(self):
        """Cycle at rate_hz on wall time (one timer, created once, cancelled and reset)."""
        if self.timer_running or self.halted:
            return
        self.last_cycle_wall = None
        if not self.timer_running:
            self.cycle_timer = self.create_timer(self.dt, self.timer_cycle)
        else:
            self.cycle_timer.reset()
        self.timer_running = True

    def stop_timer(self):
        if self.cycle_timer is not None:
            self.cycle_timer.cancel()
        self.timer_running = False

    def stop_sampling(self):
        self.stop_timer()
        self.sampling = False

    def timer_cycle(self):
        now = time.monotonic()
        if self.last_cycle_wall is not None:
            self.window_cycles += 1
            if now - self.last_cycle_wall > LATE_FACTOR * self.dt:
                self.window_late += 1
                self.counts['late'] += 1
        self.last_cycle_wall = now
        self.cycle()

    def cycle(self):
        """One period: actuate (write or safe state), then read and publish the next sample."""
        if self.halted or not self.sampling:
            return
        if self.sampling_finished():
            self.stop_timer()
            return
        out = self.guard.next_output()
        if out is None:
            self.report_fault()       # the watchdog may just have latched it
            try:
                self.safe_state()
            except Exception as exc:  # noqa: BLE001 - nothing safer to do: say so loudly
                self.hardware_error = f'safe_state() raised {type(exc).__name__}: {exc}'
                self.get_logger().fatal(self.hardware_error, throttle_duration_sec=1.0)
        else:
            try:
                if self.inject == 'write_raises' and self.samples > self.inject_after:
                    raise HardwareError('injected fault: write() raises')
                self.write(out)
            except Exception as exc:  # noqa: BLE001 - any write failure: safe state
                self.fault(cg.HARDWARE_WRITE, f'write() raised {type(exc).__name__}: {exc}')
                self._safe_now()
        if self.halted:
            return
        self.counts['steps'] += 1
        self.sample()
        if self.sampling_finished():
            self.stop_timer()
            self.publish_diagnostics()

    def sample(self):
        try:
            if self.inject == 'read_raises' and self.samples >= self.inject_after:
                raise HardwareError('injected fault: read() raises')
            s = self.read()
            if self.inject == 'read_nan' and self.samples >= self.inject_after:
                s.lengths = np.array(s.lengths, dtype=float)
                s.lengths[0] = float('nan')
            s.lengths = cg.finite_vector(s.lengths, 4, 'read(): lengths')
            s.forces = cg.finite_vector(s.forces, 4, 'read(): forces')
            s.torque = cg.finite_vector(s.torque, 3, 'read(): torque')
        except Exception as exc:  # noqa: BLE001 - any read failure: safe state, nothing published
            self.fault(cg.HARDWARE_READ, f'{type(exc).__name__}: {exc}')
            self._safe_now()
            return
        self.samples += 1
        self.last_sample = s
        self.guard.on_sample(s.stamp_ns, s.forces)
        stamp = contract.ns_to_stamp(s.stamp_ns, type(JointState().header.stamp))
        self.publish_first(s)
        w = WrenchStamped()
        w.header.stamp = stamp
        w.header.frame_id = contract.BASE_FRAME
        w.wrench.torque.x, w.wrench.torque.y, w.wrench.torque.z = (float(v) for v in s.torque)
        self.pub_torque.publish(w)
        js = JointState()
        js.header.stamp = stamp
        js.name = list(contract.ACTUATOR_NAMES)
        js.position = s.lengths.tolist()
        js.effort = s.forces.tolist()
        self.publish_wall[s.stamp_ns] = time.monotonic()
        if len(self.publish_wall) > 2000:
            for key in sorted(self.publish_wall)[:-1000]:
                del self.publish_wall[key]
        self.pub_states.publish(js)
        self.publish_extra(s)
        self.answered = False
        self.waiting_since = time.monotonic()

    # ------------------------------------------------------------------ faults
    def fault(self, cause: str, detail: str):
        if self.guard is None:
            return
        self.guard.enter_safe(cause, detail)
        self.report_fault()

    def report_fault(self):
        """Log and publish a fault the guard latched (once per fault)."""
        f = self.guard.fault
        if f is None or f is self.reported_fault:
            return
        self.reported_fault = f
        self.safe_at_samples = self.samples
        self.get_logger().error(f'SAFE STATE (valves centred): {f.cause}: {f.detail}')
        self.publish_diagnostics()
        if self.lockstep and self.sampling:
            self.start_timer()        # nobody to wait for any more: go on at rate_hz, held

    def halt(self, why: str):
        """The hardware cannot go on (e.g. the plant's state cannot be integrated): safe
        state, stop sampling, report; the node stays up and says so."""
        self.fault(cg.HARDWARE_STATE, why)
        self.halted = why
        self.hardware_error = why
        self.stop_timer()
        self.get_logger().fatal(f'halted: {why}')
        self.publish_diagnostics()

    # ------------------------------------------------------------------ commands
    def on_command(self, msg: JointState):
        if self.guard is None:
            return
        stamp_ns = contract.stamp_to_ns(msg.header.stamp)
        sent = self.publish_wall.get(stamp_ns)
        if sent is not None:
            latency = time.monotonic() - sent
            self.latencies.append(latency)
            self.counts['answered'] += 1
            self.counts['answered_in_period'] += latency < self.dt
            if len(self.latencies) > 5000:
                del self.latencies[:2500]
        try:
            f = contract.ordered_values(msg.name, msg.effort, contract.ACTUATOR_NAMES,
                                        'actuator_commands.effort')
            err = ''
        except contract.MessageError as exc:
            f, err = None, str(exc)
        if not msg.header.frame_id:
            self.guard.set_publisher_count(self.sub_cmd.get_publisher_count())
        v = self.guard.on_command(stamp_ns, msg.header.frame_id, f, err)
        if not v.accepted:
            if v.reason == 'malformed':
                self.counts['rejected'] += 1
            self.last_refusal = f'{v.reason}: {v.detail}'
            self.throttled.warn(f'command refused ({self.last_refusal})')
            if v.entered_safe:
                self.report_fault()
            return
        self.counts['commands'] += 1
        if (self.lockstep and self.sampling and not self.timer_running and not self.answered
                and stamp_ns == self.guard.current_ns):
            self.answered = True
            self.cycle()

    def lockstep_watchdog(self):
        if not (self.lockstep and self.sampling and not self.timer_running) or self.answered:
            return
        if self.halted or self.sampling_finished():
            return
        if self.guard.state in (cg.State.SAFE, cg.State.INACTIVE):
            self.start_timer()
            return
        waited = time.monotonic() - self.waiting_since
        if waited > self.command_timeout:
            self.counts['late'] += 1
            self.answered = True
            self.fault(cg.COMMAND_TIMEOUT, (
                f'lockstep: no valid command answering t = '
                f'{(self.guard.current_ns or 0) * 1e-9:.6f} s within {self.command_timeout:g} s'))

    def poll_graph(self):
        if self.guard is None:
            return
        infos = self.get_publishers_info_by_topic(self.sub_cmd.topic_name)
        # an endpoint discovered before its node's name is known reads _NODE_NAME_UNKNOWN_
        names = ['' if 'UNKNOWN' in i.node_name else f'{i.node_namespace.rstrip("/")}/{i.node_name}'
                 for i in infos]
        self.guard.set_publishers(names)

    # ------------------------------------------------------------------ diagnostics
    def publish_diagnostics(self):
        label = self.lifecycle_label()
        values = dict(self.counts)
        values['lifecycle'] = label
        values['sampling'] = self.sampling
        if self.guard is None:
            values['guard_state'] = 'unconfigured'
            level, message = cg.WARN, f'{label}: not configured, not sampling'
            if self.hardware_error:
                level, message = cg.ERROR, self.hardware_error
        else:
            g = self.guard
            window = g.take_window()
            level, message = cg.health(g, window, lifecycle=label, late_cycles=self.window_late,
                                       cycles=self.window_cycles,
                                       hardware_error=self.hardware_error)
            self.window_late = self.window_cycles = 0
            values.update({f'guard_{k}': v for k, v in g.counts.items()})
            values.update({
                'guard_state': g.state.value,
                'safe_cause': g.fault.cause if g.fault else '',
                'safe_detail': g.fault.detail if g.fault else '',
                'safe_at_sample_ns': (g.fault.sample_ns if g.fault and g.fault.sample_ns
                                      is not None else ''),
                'owner': g.owner or '',
                'publishers': ','.join(g.publishers),
                'foreign_sources': ','.join(sorted(g.foreign)),
                'last_refusal': self.last_refusal,
                'samples': self.samples,
                'safe_at_samples': self.safe_at_samples if g.fault else '',
                'last_accepted_ns': g.last_ns if g.last_ns is not None else '',
                'newest_sample_ns': g.current_ns if g.current_ns is not None else '',
            })
        lat = np.array(self.latencies[-2000:])
        values.update({
            'latency_median_ms': f'{np.percentile(lat, 50) * 1e3:.3f}' if lat.size else '',
            'latency_p90_ms': f'{np.percentile(lat, 90) * 1e3:.3f}' if lat.size else '',
            'latency_p99_ms': f'{np.percentile(lat, 99) * 1e3:.3f}' if lat.size else '',
            'latency_max_ms': f'{lat.max() * 1e3:.3f}' if lat.size else '',
            'halted': self.halted,
            'hardware_error': self.hardware_error,
        })
        values.update(self.hardware_values())
        values[ri.MATCHED_KEY] = ri.endpoint_matches(self)
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [ri.diagnostic_status(
            f'{self.get_namespace().rstrip("/")}/{self.status_name}', level, message, values)]
        self.pub_diag.publish(arr)

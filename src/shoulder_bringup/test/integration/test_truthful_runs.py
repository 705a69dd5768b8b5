"""
Runs that tell the truth (issue 18), each row of its fault campaign through the graph.

What was done (as a user would, with scripts of its own against the running graph) and what
the run must now say: the exit code, the console line with the root cause, the recording's
counts, the safe state and its cause, the parameter named.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import time

import pytest
from shoulder_contract import contract
from shoulder_testing import rosgraph as rg

HOLD = {'waypoints': [(0.0, (0.0, 0.0, 0.0)), (0.5, (0.05, -0.03, 0.04))], 'pulses': []}
RATE = 500.0
# the safety rows run against the separate processes and the composed process (issue 22):
# the same outcomes
LAYOUTS = pytest.mark.parametrize('layout', [[], ['--compose']], ids=['separate', 'composed'])


def bringup(procs, tmp_path, *extra, duration=6.0, mode='realtime', scenario=None, dom=None):
    sc = scenario or rg.write_scenario(tmp_path / 'hold.yaml', duration=duration, **HOLD)
    out = tmp_path / 'out'
    dom = procs.domain() if dom is None else dom
    argv = [rg.executable_path('shoulder_bringup', 'bringup'), '--scenario', str(sc),
            '--output-dir', str(out), '--domain-id', str(dom), '--mode', mode, '--no-report',
            *extra]
    if mode == 'realtime':
        argv += ['--rate', str(RATE)]
        if '--compose' not in extra:      # LAYOUTS' separate: one process per node
            argv += ['--separate']
    return procs.start('bringup', argv, rg.ros_env(dom)), out, dom


def wait_log(procs, pattern: str, timeout: float, p) -> re.Match:
    return procs.wait_log('bringup', pattern, timeout, p)


def finish(procs, p, timeout=120.0) -> int:
    try:
        return p.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        pytest.fail(f'bringup did not exit within {timeout} s:\n{procs.log("bringup")[-3000:]}')


def outcome_line(procs) -> str:
    lines = [ln for ln in procs.log('bringup').splitlines() if 'bringup: outcome:' in ln]
    assert lines, procs.log('bringup')[-3000:]
    return lines[-1]


def child_pid(procs, name: str) -> int:
    return int(wait_log(procs, rf'started {name} \(pid (\d+)\)', 60, procs.items[0][1])
               .group(1))


def test_a_safe_state_is_a_non_zero_exit_naming_its_cause(procs, tmp_path):
    """
    Exit 5 with 'command_timeout (plant): safe state at t = ...' after a late command.

    The campaign's loaded realtime runs latched the watchdog and exited 0; here the plant's
    watchdog is set to one period, so the first command that comes late latches it the same way.
    """
    strict = tmp_path / 'strict.yaml'
    strict.write_text('/shoulder/plant:\n  ros__parameters:\n    timeout_periods: 1\n')
    p, out, _ = bringup(procs, tmp_path, '--params-file', str(strict))
    code = finish(procs, p)
    log = procs.log('bringup')
    assert code == 5, log[-3000:]
    assert re.search(r'ERROR /shoulder/plant: SAFE STATE \(valves centred\): command_timeout', log)
    line = outcome_line(procs)
    assert re.search(r'command_timeout \(plant\): safe state at t = \d+\.\d{3} s$', line), line
    run = json.loads((out / 'run.json').read_text())
    assert run['outcome']['exit_code'] == 5 and run['guard_state'] == 'safe'
    assert run['outcome']['safe_state']['cause'] == 'command_timeout'


def test_composed_the_command_of_a_sample_is_never_late(procs, tmp_path):
    """
    The same one-period watchdog, composed: no command comes late.

    Each sample's command is written in its own loop iteration, whatever the machine's load (a
    late iteration delays the sample with it). The composed watchdog's safe state: the flood
    test below.
    """
    strict = tmp_path / 'strict.yaml'
    strict.write_text('/shoulder/plant:\n  ros__parameters:\n    timeout_periods: 1\n')
    p, out, _ = bringup(procs, tmp_path, '--params-file', str(strict), '--compose')
    code = finish(procs, p)
    run = json.loads((out / 'run.json').read_text())
    assert code == 0, procs.log('bringup')[-3000:]
    assert run['guard_state'] != 'safe' and run['outcome']['safe_state'] is None, run['outcome']
    # every sample answered; the last one's answer may come after the plant's last step
    assert run['plant']['samples'] - 1 <= run['plant']['answered'] <= run['plant']['samples'], \
        run['plant']


@LAYOUTS
def test_a_forged_controller_in_the_graph_moves_nothing(procs, tmp_path, layout):
    """A second publisher with the controller's own label: the safe state (foreign_source)."""
    p, out, dom = bringup(procs, tmp_path, *layout, mode='lockstep')
    wait_log(procs, r'sim t = +[1-9]', 90, p)
    procs.start('intruder', [rg.executable_path('shoulder_sim', 'fault_injector'), '--ros-args',
                             '-r', '__ns:=/shoulder', '-p', 'mode:=impersonate',
                             '-p', 'impersonate_forces:=[1500.0, -500.0, 0.0, 800.0]',
                             '-p', 'impersonate_source:=/shoulder/impedance_controller'],
                rg.ros_env(dom))
    code = finish(procs, p)
    assert code == 5, procs.log('bringup')[-3000:]
    run = json.loads((out / 'run.json').read_text())
    safe = run['outcome']['safe_state']
    assert safe['cause'] == 'foreign_source' and '/shoulder/fault_injector' in safe['detail']
    assert 'foreign_source (plant): safe state' in outcome_line(procs)


@LAYOUTS
def test_a_flood_of_foreign_samples_cannot_take_the_time_line(procs, ros_graph, tmp_path, layout):
    """
    A second source of actuator_states stamped with wall time, 5400 per second.

    Before, the estimator took it as a clock jump and lost the real samples for good; now it
    is a second source: the estimator's ERROR, no estimate, the hardware's safe state, exit 5.
    Composed, the flood never reaches the estimator (its input is in process), but the second
    publisher is seen in the graph all the same.
    """
    from sensor_msgs.msg import JointState
    p, out, _ = bringup(procs, tmp_path, *layout, dom=ros_graph.domain_id)
    wait_log(procs, r'sim t = +[1-9]', 90, p)
    node = ros_graph.init_ros('flooder')
    pub = node.create_publisher(JointState, contract.ACTUATOR_STATES, rg.test_qos())
    t_end = time.monotonic() + 3.0
    while time.monotonic() < t_end and p.poll() is None:
        m = JointState()
        m.header.stamp = rg.make_stamp(time.time_ns())
        m.name = list(contract.ACTUATOR_NAMES)
        m.position = [0.515] * 4
        m.effort = [0.0] * 4
        pub.publish(m)
        time.sleep(1.0 / 5400)
    code = finish(procs, p)
    log = procs.log('bringup')
    assert code == 5, log[-3000:]
    assert re.search(r'ERROR /shoulder/fk_estimator: .*(second source|publishers on '
                     r'/shoulder/actuator_states)', log), log[-3000:]
    assert 'safe state at t =' in outcome_line(procs)


class ReferenceSender:
    """The test's side of reference / reference_status: send references, collect verdicts."""

    def __init__(self, graph):
        from diagnostic_msgs.msg import DiagnosticStatus
        from shoulder_contract import qos
        from trajectory_msgs.msg import JointTrajectory
        node = graph.init_ros('teleop')
        self.graph = graph
        self.pub = node.create_publisher(JointTrajectory, contract.REFERENCE, qos.REFERENCE_QOS)
        self.verdicts: dict[str, list] = {}
        node.create_subscription(DiagnosticStatus, contract.REFERENCE_STATUS, self.on_status,
                                 qos.REFERENCE_STATUS_QOS)
        graph.spin_until(lambda: self.pub.get_subscription_count() > 0, 60,
                         'the controller on reference')

    def on_status(self, msg):
        v = {kv.key: kv.value for kv in msg.values}
        self.verdicts.setdefault(v['id'], []).append((v['verdict'], msg.message))

    def send(self, ref_id: str, points):
        """points: (position, time_from_start [s])."""
        from builtin_interfaces.msg import Duration
        from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
        msg = JointTrajectory()
        msg.header.frame_id = ref_id
        msg.joint_names = list(contract.JOINT_NAMES)
        for pos, t in points:
            ns = int(round(t * 1e9))
            msg.points.append(JointTrajectoryPoint(
                positions=[float(x) for x in pos],
                time_from_start=Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)))
        self.pub.publish(msg)

    def final(self, ref_id: str):
        return [v for v in self.verdicts.get(ref_id, []) if v[0] != 'pending']


def test_a_reference_of_10000_points_is_refused_at_once_and_the_loop_goes_on(procs, ros_graph,
                                                                             tmp_path):
    """Refused unread, above reference_max_points; the run goes on to its end (exit 0)."""
    p, out, _ = bringup(procs, tmp_path, duration=8.0, mode='lockstep', dom=ros_graph.domain_id)
    wait_log(procs, r'sim t = +[1-9]', 90, p)
    refs = ReferenceSender(ros_graph)
    refs.send('big', [((0.001 * (i % 7), 0.0, 0.0), 0.5 + 0.01 * i) for i in range(10_000)])
    ros_graph.spin_until(lambda: refs.final('big'), 30, 'the verdict on the 10,000 points')
    ((verdict, why),) = refs.final('big')
    assert verdict == 'refused' and '10000 points: at most 1000' in why, why
    code = finish(procs, p)
    assert code == 0, procs.log('bringup')[-3000:]
    run = json.loads((out / 'run.json').read_text())
    assert run['guard_state'] != 'safe' and run['outcome']['exit_code'] == 0


def test_references_streamed_at_100_hz_each_get_a_verdict(procs, ros_graph, tmp_path):
    """300 references at 100 Hz (teleoperation style): each gets one final verdict."""
    p, out, _ = bringup(procs, tmp_path, duration=30.0, mode='lockstep',
                        dom=ros_graph.domain_id)
    wait_log(procs, r'sim t = +[1-9]', 90, p)
    refs = ReferenceSender(ros_graph)
    ids = [f'teleop-{i}' for i in range(300)]
    for i, ref_id in enumerate(ids):
        refs.send(ref_id, [((0.05 * (i % 10) / 10, 0.0, 0.0), 0.5)])
        ros_graph.spin_once(0.0)
        time.sleep(0.01)
    ros_graph.spin_until(lambda: all(refs.final(i) for i in ids), 60,
                         'a final verdict on each of the 300 references')
    finals = {i: refs.final(i) for i in ids}
    assert all(len(v) == 1 for v in finals.values()), {i: v for i, v in finals.items()
                                                       if len(v) != 1}
    kinds = {v[0][0] for v in finals.values()}
    assert kinds <= {'accepted', 'superseded'}, kinds
    assert finals[ids[-1]][0][0] == 'accepted'
    p.send_signal(signal.SIGINT)
    finish(procs, p)


def test_a_parameter_of_the_wrong_type_is_named_before_anything_moves(procs, tmp_path):
    """`natural_frequency_hz: "fast"` in a params file: exit 2 naming it (it was ignored)."""
    bad = tmp_path / 'bad.yaml'
    bad.write_text('/shoulder/impedance_controller:\n  ros__parameters:\n'
                   '    natural_frequency_hz: "fast"\n')
    p, out, _ = bringup(procs, tmp_path, '--params-file', str(bad), mode='lockstep')
    code = finish(procs, p)
    log = procs.log('bringup')
    assert code == 2, log[-3000:]
    line = outcome_line(procs)
    assert 'impedance_controller refused to start (exit code 2)' in line, line
    assert "'natural_frequency_hz'" in line and "'fast'" in line, line
    assert 'simulation' not in log.split('graph connected')[-1] or 'started in' not in log


def test_a_killed_recorder_leaves_a_recording_the_standard_readers_open(procs, tmp_path):
    """The recorder SIGKILLed mid-run: the run stops (exit 1) and its file is recovered."""
    from mcap_ros2.reader import read_ros2_messages
    p, out, _ = bringup(procs, tmp_path, duration=30.0)
    wait_log(procs, r'sim t = +[2-9]', 90, p)
    os.kill(child_pid(procs, 'recorder'), signal.SIGKILL)
    code = finish(procs, p)
    log = procs.log('bringup')
    assert code == 1 and 'recorder died' in log, log[-3000:]
    assert re.search(r'the recorder did not finish .*: recovered \d+ messages', log), log
    msgs = list(read_ros2_messages(str(out / 'recording.mcap')))      # the standard reader
    assert len([m for m in msgs if m.channel.topic.endswith('actuator_states')]) > 500


# every executable, with an option it does not know: its usage and exit code 2, nothing run
EXECUTABLES = [('shoulder_sim', 'plant'), ('shoulder_sim', 'fault_injector'),
               ('shoulder_kinematics', 'fk_estimator'), ('shoulder_kinematics', 'benchmark'),
               ('shoulder_impedance', 'impedance_controller'),
               ('shoulder_impedance', 'control_pipeline'),
               ('shoulder_impedance', 'send_trajectory'), ('shoulder_hardware', 'driver_template'),
               ('shoulder_bringup', 'bringup'), ('shoulder_bringup', 'recorder'),
               ('shoulder_bringup', 'report'), ('shoulder_bringup', 'compare'),
               ('shoulder_bringup', 'bench')]


# the arguments an executable needs besides the unknown option
NEEDS = {'report': ['.'], 'send_trajectory': ['0.1,0.0,0.0@1.0']}


@pytest.mark.parametrize('package,exe', EXECUTABLES, ids=[e for _, e in EXECUTABLES])
def test_every_executable_refuses_an_unknown_option(package, exe, tmp_path):
    domain, lock = rg.allocate_domain_id()
    try:
        r = subprocess.run([rg.executable_path(package, exe), *NEEDS.get(exe, []), '--bogus'],
                           cwd=tmp_path,
                           capture_output=True, text=True, env=rg.ros_env(domain), timeout=120,
                           stdin=subprocess.DEVNULL)
    finally:
        lock.close()
    assert r.returncode == 2, (r.returncode, r.stdout[-2000:], r.stderr[-2000:])
    assert 'usage:' in r.stderr and '--bogus' in r.stderr, r.stderr[-2000:]

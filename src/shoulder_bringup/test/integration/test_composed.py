"""
The composed process (issue 22): refusals at start, signals, a dead or hung process, its topics.

The safety rows of the fault campaign (watchdog, ownership, a second source) run composed in
test_truthful_runs (LAYOUTS) and test_determinism; here what only the composed process has.
Every test runs in its own DDS domain and stops every process it started (fixtures).
"""
from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time

import pytest
from shoulder_contract import contract
from shoulder_testing import rosgraph as rg

pytestmark = pytest.mark.integration

HOLD = {'duration': 60.0, 'waypoints': [(0.0, (0.0, 0.0, 0.0)), (0.5, (0.05, -0.03, 0.04))],
        'pulses': []}
RATE = 500.0
STOP_DEADLINE = 3.0         # [s]: bringup's SIGTERM -> SIGKILL time (children.STOP_TIMEOUTS)


def composed(*args, env=None, timeout=60.0):
    return subprocess.run([rg.executable_path('shoulder_bringup', 'composed'), *args],
                          capture_output=True, text=True, timeout=timeout, env=env)


@pytest.mark.parametrize('spec,why', [
    ('nonsense', 'expected one of'),
    ('shoulder_sim.plant:PlantSimulator', 'is not a HardwareInterface subclass'),
    ('no_such_module:Driver', 'cannot load'),
    ('shoulder_blocking_driver:BlockingDriver', 'declares BLOCKING_READ'),
])
def test_a_hardware_class_that_cannot_be_composed_is_refused_at_start(tmp_path, spec, why):
    """Exit 2 with the usage and the reason, before any node exists (no slow loop)."""
    (tmp_path / 'shoulder_blocking_driver.py').write_text(
        'from shoulder_hardware.driver_template import DriverTemplate\n\n\n'
        'class BlockingDriver(DriverTemplate):\n'
        '    BLOCKING_READ = True\n')
    env = dict(os.environ, PYTHONPATH=f'{tmp_path}{os.pathsep}{os.environ.get("PYTHONPATH", "")}')
    r = composed('--hardware', spec, env=env)
    assert r.returncode == 2, r.stdout + r.stderr
    assert 'usage: composed' in r.stderr and why in r.stderr, r.stderr


def start_composed(graph, *args, params: dict | None = None):
    """Start the composed plant (realtime, autostart) with its estimator and controller."""
    path = graph.tmp_path / 'composed_params.yaml'
    import yaml
    p = {'/shoulder/plant': {'ros__parameters': {'mode': 'realtime', 'rate_hz': RATE,
                                                 'autostart': True, 'duration': 0.0,
                                                 'command_sources':
                                                     ['/shoulder/impedance_controller'],
                                                 **(params or {})}},
         '/shoulder/fk_estimator': {'ros__parameters': {'use_sim_time': True}},
         '/shoulder/impedance_controller': {'ros__parameters': {'control_rate_hz': RATE,
                                                                'use_sim_time': True}}}
    path.write_text(yaml.safe_dump(p))
    child = graph.start('shoulder_bringup', 'composed', args=args,
                        ros_args=['--params-file', str(path)])
    graph.init_ros()
    return child


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_a_signal_stops_the_running_composed_process_cleanly(ros_graph, sig):
    """
    SIGINT or SIGTERM ends the busy composed process cleanly.

    Busy at 500 Hz, its samples seen over DDS: the signal ends it with exit 0 within bringup's
    SIGTERM deadline, the loop's summary logged.
    """
    from sensor_msgs.msg import JointState
    child = start_composed(ros_graph)
    states = rg.Collector(ros_graph, JointState, contract.ACTUATOR_STATES, rg.test_qos())
    commands = rg.Collector(ros_graph, JointState, contract.ACTUATOR_COMMANDS, rg.test_qos())
    ros_graph.spin_until(lambda: len(commands.msgs) >= 50, rg.STARTUP_TIMEOUT,
                         '50 commands of the composed controller over DDS')
    assert len(states.msgs) >= 50
    t0 = time.monotonic()
    os.kill(child.pid, sig)
    while child.alive() and time.monotonic() - t0 < STOP_DEADLINE:
        ros_graph.spin_once(0.01)
    assert child.returncode == 0, (child.returncode, child.tail(20))
    log = child.log_text()
    assert f'stopped ({sig.name})' in log, log[-3000:]
    assert re.search(r'composition: .*work per iteration median [0-9.]+ ms', log), log[-3000:]


def test_every_command_seen_outside_answers_a_sample_seen_outside(ros_graph):
    """
    Over DDS the composed process shows what the separate processes show.

    Each command's stamp is a sample's stamp, in order, none twice (the exact-stamp matching,
    in process).
    """
    from sensor_msgs.msg import JointState
    start_composed(ros_graph)
    states = rg.Collector(ros_graph, JointState, contract.ACTUATOR_STATES, rg.test_qos())
    commands = rg.Collector(ros_graph, JointState, contract.ACTUATOR_COMMANDS, rg.test_qos())
    ros_graph.spin_until(lambda: len(commands.msgs) >= 200, rg.STARTUP_TIMEOUT,
                         '200 commands over DDS')
    ros_graph.spin_once(0.2)
    sample_stamps = set(states.by_stamp)
    command_stamps = [rg.stamp_ns(m.header.stamp) for m in commands.msgs]
    assert command_stamps == sorted(set(command_stamps)), 'commands out of order or twice'
    # (the two subscriptions may have matched at different times: from the first sample seen)
    seen = {s for s in command_stamps if s >= min(sample_stamps)}
    assert len(seen) >= 100 and seen <= sample_stamps, sorted(seen - sample_stamps)[:5]


def bringup(procs, tmp_path, *extra, compose=True):
    """Start bringup in realtime with --compose (compose False: without, the realtime default)."""
    sc = rg.write_scenario(tmp_path / 'hold.yaml', **HOLD)
    out = tmp_path / 'out'
    dom = procs.domain()
    argv = [rg.executable_path('shoulder_bringup', 'bringup'), '--scenario', str(sc),
            '--output-dir', str(out), '--domain-id', str(dom), '--mode', 'realtime',
            '--rate', str(RATE), '--no-report', *(['--compose'] if compose else []), *extra]
    return procs.start('bringup', argv, rg.ros_env(dom)), out


@pytest.mark.parametrize('fault,compose', [('killed', True), ('hung', True),
                                           ('killed', False)],
                         ids=['killed', 'hung', 'killed-realtime-default'])
def test_a_dead_or_hung_composed_process_is_a_fault_with_a_complete_recording(procs, tmp_path,
                                                                              fault, compose):
    """
    SIGKILL or SIGSTOP to the composed process mid-run is a fault bringup names.

    bringup names it (died / stopped), exits 1, stops everything, and the recording is
    finished and readable. Without --compose, realtime with the plant is composed too (the
    realtime default), and bringup says so.
    """
    from shoulder_bringup.recording import read_recording
    p, out = bringup(procs, tmp_path, compose=compose)
    pid = int(procs.wait_log('bringup', r'started composed \(pid (\d+)\)', 60, p).group(1))
    if not compose:
        assert 'composed in one process (the realtime default' in procs.log('bringup')
    procs.wait_log('bringup', r'sim t = +[1-9]', 90, p)
    os.kill(pid, signal.SIGKILL if fault == 'killed' else signal.SIGSTOP)
    try:
        code = p.wait(timeout=90)
    except subprocess.TimeoutExpired:
        pytest.fail('bringup did not exit:\n' + procs.log('bringup')[-3000:])
    log = procs.log('bringup')
    assert code == 1, log[-3000:]
    why = r'composed died \(exit code -9\)' if fault == 'killed' else \
        r'composed (is stopped \(SIGSTOP|sent no heartbeat).*hung'
    assert re.search(why, log), log[-3000:]
    run = json.loads((out / 'run.json').read_text())
    assert run['outcome']['exit_code'] == 1
    read_recording(str(out / 'recording.mcap'), allow_truncated=False)
    r = subprocess.run(['pgrep', '-f', f'{out}/params.yaml'], capture_output=True, text=True)
    assert not r.stdout.strip(), f'still running: {r.stdout}'


if __name__ == '__main__':
    sys.exit(pytest.main([__file__]))

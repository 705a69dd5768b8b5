"""
bringup's supervision (issue 8, cases 6-10).

Dead and hung children, signals to bringup at any moment including SIGKILL, a disk that fills while
recording, hardware mode that moves nothing unasked.

Every test runs bringup in its own DDS domain (localhost discovery) and kills every process it
started at teardown, also when it fails (rosgraph_helpers.Procs).
"""
from __future__ import annotations

import os
from pathlib import Path
import re
import signal
import subprocess
import time

import numpy as np
import pytest
from shoulder_bringup.recording import read_recording, topic_arrays
from shoulder_testing import rosgraph as rg
import yaml

pytestmark = pytest.mark.integration


exe = rg.executable_path
# A hold of the pose for a long time: the faults come while it runs.
HOLD = {'duration': 60.0, 'waypoints': [(0.0, (0.0, 0.0, 0.0)), (0.5, (0.05, -0.03, 0.04))],
        'pulses': []}
RATE = 500.0                # realtime tests: kind to a shared 2-core machine
# hardware mode: five processes beside pytest in realtime, at 300 Hz (the lowest rate the
# default target filter allows is 8 pi x 10 Hz = 251 Hz). The test is about what moves without
# a reference, not the watchdog (test_hardware_faults.py is): the driver gets a 0.5 s one
# (150 periods): on this machine a driver was seen blocked for 365 ms inside a DDS publish
# (py-spy, at its start), and in CI one fired its watchdog at 102 periods (340 ms unrun)
HW_RATE = 300.0
HW_TIMEOUT_PERIODS = 150
# The platform must not move by more than this once the hardware side holds (valves centred:
# the oil-column hold of each actuator, see docs/safety.md).
HOLD_TOLERANCE = 5e-3       # [rad]


def child_pids(log: str) -> dict[str, int]:
    return {m.group(1): int(m.group(2))
            for m in re.finditer(r'bringup: started (\w+) \(pid (\d+)\)', log)}


def wait_for_log(procs, name: str, pattern: str, timeout: float, proc=None) -> re.Match:
    deadline = time.monotonic() + timeout
    while True:
        m = re.search(pattern, procs.log(name))
        if m:
            return m
        if proc is not None and proc.poll() is not None:
            pytest.fail(f'{name} exited ({proc.returncode}) before {pattern!r}:\n'
                        + procs.log(name)[-4000:])
        if time.monotonic() > deadline:
            pytest.fail(f'{pattern!r} not in the {name} log within {timeout} s:\n'
                        + procs.log(name)[-4000:])
        time.sleep(0.05)


def wait_exit(proc, timeout: float, procs, name='bringup') -> int:
    try:
        return proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        pytest.fail(f'{name} did not exit within {timeout} s:\n{procs.log(name)[-4000:]}')


def nothing_left(out: Path, timeout: float = 15.0):
    """No process started with this run's parameters file is still running."""
    deadline = time.monotonic() + timeout
    while True:
        r = subprocess.run(['pgrep', '-f', f'{out}/params.yaml'], capture_output=True, text=True)
        if not r.stdout.strip():
            return
        if time.monotonic() > deadline:
            pytest.fail(f'still running after {timeout} s: {r.stdout}')
        time.sleep(0.1)


def no_tracebacks(out: Path):
    for log in (out / 'logs').glob('*.log'):
        assert 'Traceback' not in log.read_text(), (log, log.read_text()[-3000:])


def start(procs, tmp_path, *extra, scenario=None, mode='realtime', name='bringup'):
    sc = scenario or rg.write_scenario(tmp_path / 'hold.yaml', **HOLD)
    out = tmp_path / 'out'
    dom = procs.domain()
    argv = [exe('shoulder_bringup', 'bringup'), '--scenario', str(sc), '--output-dir', str(out),
            '--domain-id', str(dom), '--mode', mode, *extra]
    if mode == 'realtime':
        argv += ['--rate', str(RATE)]
        if '--compose' not in extra:      # these tests supervise one process per node
            argv += ['--separate']
    return procs.start(name, argv, rg.ros_env(dom)), out


def running(procs, p, sim_t: float = 1.0):
    """Wait until the plant reports a simulation time of at least sim_t."""
    deadline = time.monotonic() + 90
    while True:
        found = re.findall(r'sim t = +([0-9.]+) s', procs.log('bringup'))
        if found and float(found[-1]) >= sim_t:
            return
        if p.poll() is not None or time.monotonic() > deadline:
            pytest.fail('bringup is not running the simulation:\n' + procs.log('bringup')[-4000:])
        time.sleep(0.1)


def span(t) -> str:
    """Say the time range of a recorded topic."""
    return f'{len(t)} samples, {t[0]:.3f} .. {t[-1]:.3f} s' if len(t) else 'no samples'


def held_after(recording: Path, t_fault: float, log: str = ''):
    """
    Largest deviation of the true orientation from its value at t_fault, after t_fault.

    log: bringup's, shown when the recording ends too soon after the fault.
    """
    a = topic_arrays(read_recording(str(recording), allow_truncated=True))
    tr = a['true_state']
    after = tr['t'] >= t_fault
    assert after.sum() > 10, (
        f'the recording holds {after.sum()} true_state samples after the fault at t = '
        f'{t_fault:.3f} s (true_state {span(tr["t"])}, actuator_states '
        f'{span(a["actuator_states"]["t"])})\n{log[-4000:]}')
    ref = tr['position'][np.argmax(after)]
    return float(np.max(np.abs(tr['position'][after] - ref))), tr


def fault_time(recording: Path) -> float:
    """Sim time of the last command the controller sent before the fault."""
    a = topic_arrays(read_recording(str(recording), allow_truncated=True))
    return float(a['actuator_commands']['t'][-1])


# ----------------------------------------------------------------------------- case 6
def test_estimator_killed_mid_run(procs, tmp_path):
    p, out = start(procs, tmp_path, '--no-report')
    running(procs, p)
    pid = child_pids(procs.log('bringup'))['fk_estimator']
    os.kill(pid, signal.SIGKILL)
    code = wait_exit(p, 60, procs)
    log = procs.log('bringup')
    assert code == 1, log
    assert re.search(r'fk_estimator died \(exit code -9\)', log), log
    # the controller deactivated: the hardware holds at once (docs/lifecycle.md)
    assert 'impedance_controller deactivated: no command from now on' in log, log
    assert 'plant deactivated' not in log, log
    nothing_left(out)
    rec = out / 'recording.mcap'
    read_recording(str(rec), allow_truncated=False)       # finished and readable
    dev, _ = held_after(rec, fault_time(rec), log)
    assert dev < HOLD_TOLERANCE, f'the platform moved {dev:.4f} rad after the fault'


# ----------------------------------------------------------------------------- case 7
@pytest.mark.parametrize('victim', ['fk_estimator', 'impedance_controller'])
def test_hung_child_detected_and_nothing_jumps(procs, tmp_path, victim):
    p, out = start(procs, tmp_path, '--no-report')
    running(procs, p)
    pid = child_pids(procs.log('bringup'))[victim]
    os.kill(pid, signal.SIGSTOP)
    t0 = time.monotonic()
    try:
        # stopped until bringup has seen it (at least 2 s, as in the case)
        wait_for_log(procs, 'bringup', rf'{victim} is stopped|{victim} sent no heartbeat', 30, p)
        detected = time.monotonic() - t0
        if detected < 2.0:
            time.sleep(2.0 - detected)
    finally:
        try:
            os.kill(pid, signal.SIGCONT)
        except ProcessLookupError:
            pass
    print(f'{victim} stopped: bringup named it {detected:.2f} s later (test clock)')
    code = wait_exit(p, 60, procs)
    log = procs.log('bringup')
    assert code == 1, log
    if victim == 'impedance_controller':       # it cannot hand back: the hardware deactivated
        assert 'plant deactivated (safe state)' in log, log
    else:
        assert 'impedance_controller deactivated: no command from now on' in log, log
    nothing_left(out)
    rec = out / 'recording.mcap'
    dev, _ = held_after(rec, fault_time(rec), log)
    assert dev < HOLD_TOLERANCE, f'the platform moved {dev:.4f} rad after the fault'


# ----------------------------------------------------------------------------- case 8
@pytest.mark.parametrize('sig,when', [(signal.SIGINT, 'start-up'), (signal.SIGTERM, 'start-up'),
                                      (signal.SIGINT, 'running'), (signal.SIGTERM, 'running')])
def test_signal_to_bringup(procs, tmp_path, sig, when):
    p, out = start(procs, tmp_path, '--no-report')
    if when == 'start-up':
        wait_for_log(procs, 'bringup', r'started recorder', 60, p)
    else:
        running(procs, p)
    p.send_signal(sig)
    code = wait_exit(p, 60, procs)
    assert code == 128 + sig, procs.log('bringup')
    assert 'all nodes stopped' in procs.log('bringup')
    nothing_left(out)
    no_tracebacks(out)
    rec = out / 'recording.mcap'
    if rec.exists() and rec.stat().st_size > 0:
        read_recording(str(rec), allow_truncated=False)    # the recorder finished its file


def test_sigkill_to_bringup_stops_the_children(procs, tmp_path):
    p, out = start(procs, tmp_path, '--no-report')
    running(procs, p)
    pids = child_pids(procs.log('bringup'))
    assert set(pids) == {'plant', 'fk_estimator', 'impedance_controller', 'recorder'}
    p.send_signal(signal.SIGKILL)
    wait_exit(p, 10, procs)
    nothing_left(out)                 # PR_SET_PDEATHSIG: each child got SIGTERM and stopped
    no_tracebacks(out)
    for name in pids:
        assert 'stopped (SIGTERM)' in (out / 'logs' / f'{name}.log').read_text(), name
    read_recording(str(out / 'recording.mcap'), allow_truncated=False)   # finished


# ----------------------------------------------------------------------------- case 9
@pytest.mark.skipif(os.geteuid() != 0, reason='mounting a small tmpfs needs root')
def test_disk_fills_while_recording(procs, tmp_path):
    disk = tmp_path / 'small_disk'
    disk.mkdir()
    # room for the first chunks (the robot description and the scene come first, then about a
    # second of samples per flush, ~0.2 MB compressed) but not for the 4 s run (~1.5 MB): at
    # 96k the first flush alone could fill it, and no complete chunk held a command
    subprocess.run(['mount', '-t', 'tmpfs', '-o', 'size=512k', 'tmpfs', str(disk)], check=True)
    try:
        extra = tmp_path / 'rec.yaml'
        extra.write_text(yaml.safe_dump({'/shoulder/recorder': {'ros__parameters': {
            'output_path': str(disk / 'recording.mcap')}}}))
        sc = rg.write_scenario(tmp_path / 'short.yaml', duration=4.0,
                               waypoints=HOLD['waypoints'], pulses=[])
        p, out = start(procs, tmp_path, '--params-file', str(extra), scenario=sc,
                       mode='lockstep')
        code = wait_exit(p, 180, procs)
        log = procs.log('bringup')
        assert code == 4, log
        assert 'recording cut' in log and 'simulation finished' in log, log
        assert not (out / 'summary.json').exists()
        nothing_left(out)
        rec = read_recording(str(disk / 'recording.mcap'), allow_truncated=True)
        assert len(rec.get('/shoulder/actuator_commands', [])) > 0   # what came before the cut
    finally:
        subprocess.run(['umount', '-l', str(disk)], check=False)


# ----------------------------------------------------------------------------- case 10
def test_hardware_mode_moves_nothing_until_a_reference(procs, ros_graph, tmp_path):
    dom, env = ros_graph.domain_id, ros_graph.env
    out = tmp_path / 'hw'
    bringup = procs.start('bringup', [exe('shoulder_bringup', 'bringup'), '--no-plant',
                                      '--output-dir', str(out), '--domain-id', str(dom),
                                      '--rate', str(HW_RATE)], env)
    procs.start('driver', [exe('shoulder_hardware', 'driver_template'), '--ros-args',
                           '-p', 'fake_hardware:=true', '-p', f'rate_hz:={HW_RATE}',
                           '-p', f'timeout_periods:={HW_TIMEOUT_PERIODS}',
                           '-p', 'fake_initial_theta:=[0.02, -0.01, 0.03]'], env)
    wait_for_log(procs, 'bringup', r'no reference sent', 90, bringup)
    from sensor_msgs.msg import JointState
    node = ros_graph.init_ros('hw_probe')
    seen = {'state': [], 'cmd': 0}
    node.create_subscription(JointState, '/shoulder/platform_state',
                             lambda m: seen['state'].append(list(m.position)), 1000)
    node.create_subscription(JointState, '/shoulder/actuator_commands',
                             lambda m: seen.__setitem__('cmd', seen['cmd'] + 1), 1000)
    deadline = time.monotonic() + 60
    while len(seen['state']) < int(3 * HW_RATE) or seen['cmd'] < int(2 * HW_RATE):
        ros_graph.spin_once(0.05)
        assert bringup.poll() is None, procs.log('bringup')[-3000:]
        assert time.monotonic() < deadline, f'{len(seen["state"])} states, {seen["cmd"]} commands'
    th = np.array(seen['state'])
    moved = np.max(np.abs(th - th[0]), axis=0)
    assert np.all(moved < HOLD_TOLERANCE), f'moved {moved} rad without a reference'
    bringup.send_signal(signal.SIGINT)
    code = wait_exit(bringup, 30, procs)
    assert code == 0, procs.log('bringup')
    assert not (out / 'summary.json').exists() and not (out / 'figures').exists()
    assert 'report' not in procs.log('bringup').split('all nodes stopped')[-1]

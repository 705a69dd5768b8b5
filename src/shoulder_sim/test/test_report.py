"""Recording (MCAP write/read/recovery) and report (analysis, figures, CLI) without DDS.

A recording is synthesised with McapRecorder + rclpy.serialization: a known second-order
error response to a generalized torque pulse (integrated with solve_ivp, independently of the
report's exact discretisation), the torque published in the base frame.
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
import yaml
from scipy.integrate import solve_ivp

from shoulder_impedance.gains import design_gains, hz_to_rad_s
from shoulder_kinematics.rotation import base_from_generalized_torque
from shoulder_sim import report
from shoulder_sim.recording import (McapRecorder, RecordingError, message_definition,
                                    read_recording, topic_arrays)
from shoulder_sim.scenario import load_scenario, resolve_scenario_path

NS = '/shoulder'
RATE = 1000.0
DURATION = 10.0
PULSE_START, PULSE_END = 3.0, 7.0
TORQUE = (20.0, 10.0, 10.0)
THETA_D = np.array([0.3, -0.2, 0.25])
WN = hz_to_rad_s(4.0)


def write_scenario(path, *, noise=False):
    """An installed scenario, edited: constant reference, one pulse, 10 s."""
    with open(resolve_scenario_path('contact_release_ideal'), encoding='utf-8') as f:
        tree = yaml.safe_load(f)
    tree['name'] = 'synthetic_contact'
    tree['duration'] = DURATION
    tree['reference'] = {'waypoints': [{'time': 0.0, 'position': THETA_D.tolist()}]}
    tree['external_torque'] = {'pulses': [{'start': PULSE_START, 'end': PULSE_END,
                                           'torque': list(TORQUE)}]}
    tree['sensor_noise'] = {'enabled': bool(noise), 'seed': 3}
    with open(path, 'w', encoding='utf-8') as f:
        yaml.safe_dump(tree, f, sort_keys=False)
    return load_scenario(str(path))


def second_order_response(t, scenario, zeta):
    """e, e_dot (N,3) of M_D e'' + B_D e' + K_D e = tau(t), e(0) = e'(0) = 0, integrated per
    segment of the (sharp) pulse with tight tolerances."""
    gains = design_gains(WN, zeta, scenario.desired_inertia)
    m, b, k = (np.diag(getattr(gains, n)) for n in ('inertia', 'damping', 'stiffness'))
    e = np.zeros((len(t), 3))
    de = np.zeros((len(t), 3))
    edges = [0.0, PULSE_START, PULSE_END, t[-1] + 1.0]
    for i in range(3):
        x = np.zeros(2)
        for j, (lo, hi) in enumerate(zip(edges[:-1], edges[1:])):
            tau = TORQUE[i] if j == 1 else 0.0
            sel = (t >= lo) & (t < hi)
            if not np.any(sel):
                continue
            t_eval = t[sel]
            t_end = min(hi, t[-1])
            sol = solve_ivp(lambda _t, y: [y[1], (tau - b[i] * y[1] - k[i] * y[0]) / m[i]],
                            (lo, max(t_end, t_eval[-1])), x, t_eval=t_eval, method='DOP853',
                            rtol=1e-12, atol=1e-15, dense_output=True)
            assert sol.success
            e[sel, i], de[sel, i] = sol.y[0], sol.y[1]
            x = sol.sol(hi) if hi <= t[-1] else x
    return e, de


def _stamp(msg_header, t_ns):
    msg_header.stamp.sec = int(t_ns // 1_000_000_000)
    msg_header.stamp.nanosec = int(t_ns % 1_000_000_000)


def synthesise(run_dir, *, zeta=0.5, noise_std=0.0, with_true_state=True):
    """run_dir/scenario.yaml + run_dir/recording.mcap of a synthetic contact run.

    noise_std > 0: Gaussian noise [rad] on the estimated theta (so on e) and 10^4 times as
    much [N m] on the residual, and a scenario with sensor_noise enabled.
    """
    from geometry_msgs.msg import Vector3Stamped, WrenchStamped
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    os.makedirs(run_dir, exist_ok=True)
    scenario = write_scenario(os.path.join(run_dir, 'scenario.yaml'), noise=noise_std > 0)
    n = int(DURATION * RATE) + 1
    t_ns = np.arange(n, dtype=np.int64) * 1_000_000
    t = t_ns * 1e-9
    e_true, de = second_order_response(t, scenario, zeta)
    theta = THETA_D - e_true                    # ground truth
    rng = np.random.default_rng(11)
    theta_est = theta + rng.normal(0.0, noise_std, theta.shape) if noise_std else theta
    e = THETA_D - theta_est
    residual = rng.normal(0.0, 1e4 * noise_std, theta.shape) if noise_std else np.zeros_like(e)
    tau_gen = np.array([scenario.external_torque(x) for x in t])
    rec = McapRecorder(os.path.join(run_dir, 'recording.mcap'))
    topics = {f'{NS}/platform_state': 'sensor_msgs/msg/JointState',
              f'{NS}/sim/true_state': 'sensor_msgs/msg/JointState',
              f'{NS}/impedance_error': 'geometry_msgs/msg/Vector3Stamped',
              f'{NS}/impedance_residual': 'geometry_msgs/msg/Vector3Stamped',
              f'{NS}/external_torque': 'geometry_msgs/msg/WrenchStamped',
              '/clock': 'rosgraph_msgs/msg/Clock'}
    for topic, type_name in topics.items():
        rec.add_topic(topic, type_name)
    names = ['theta_x', 'theta_y', 'theta_z']
    for k in range(n):
        now = int(t_ns[k])
        clock = Clock()
        clock.clock.sec, clock.clock.nanosec = now // 1_000_000_000, now % 1_000_000_000
        rec.write('/clock', serialize_message(clock), now, now)
        js = JointState()
        _stamp(js.header, now)
        js.name = names
        js.position = theta_est[k].tolist()
        js.velocity = (-de[k]).tolist()
        rec.write(f'{NS}/platform_state', serialize_message(js), now, now)
        if with_true_state:
            js.position = theta[k].tolist()
            rec.write(f'{NS}/sim/true_state', serialize_message(js), now, now)
        v = Vector3Stamped()
        _stamp(v.header, now)
        v.vector.x, v.vector.y, v.vector.z = (float(x) for x in e[k])
        rec.write(f'{NS}/impedance_error', serialize_message(v), now, now)
        r = Vector3Stamped()
        _stamp(r.header, now)
        r.vector.x, r.vector.y, r.vector.z = (float(x) for x in residual[k])
        rec.write(f'{NS}/impedance_residual', serialize_message(r), now, now)
        w = WrenchStamped()
        _stamp(w.header, now)
        w.header.frame_id = 'shoulder_base'
        w.wrench.torque.x, w.wrench.torque.y, w.wrench.torque.z = (
            float(x) for x in base_from_generalized_torque(theta[k], tau_gen[k]))
        rec.write(f'{NS}/external_torque', serialize_message(w), now, now)
    rec.close()
    return scenario


@pytest.fixture(scope='module')
def good_run(tmp_path_factory):
    d = tmp_path_factory.mktemp('good_run')
    synthesise(str(d), zeta=0.5)
    return d


@pytest.fixture(scope='module')
def underdamped_run(tmp_path_factory):
    d = tmp_path_factory.mktemp('underdamped_run')
    synthesise(str(d), zeta=0.35)
    return d


@pytest.fixture(scope='module')
def noisy_run(tmp_path_factory):
    d = tmp_path_factory.mktemp('noisy_run')
    synthesise(str(d), zeta=0.5, noise_std=2e-4, with_true_state=False)
    return d


# ---- analysis ---------------------------------------------------------------------------

def test_analysis_recovers_the_known_response(good_run):
    arrays, scenario, recording = report.load_inputs(str(good_run))
    assert not recording.truncated
    assert len(arrays['impedance_error']['t']) == int(DURATION * RATE) + 1
    result = report.analyse(arrays, scenario)
    for a in report.AXES:
        ax = result['axes'][a]
        assert ax['natural_frequency']['fitted_rad_s'] == pytest.approx(WN, rel=0.01)
        assert ax['damping_ratio']['fitted'] == pytest.approx(0.5, rel=0.01)
        assert ax['steady_error']['relative_error'] < 0.005
        assert ax['overshoot']['measured'] == pytest.approx(
            report.predicted_overshoot(0.5), rel=0.01)
        assert ax['free_motion']['max_abs_error_rad'] < 1e-12
    assert result['all_passed'], [c for c in result['checks'] if not c['passed']]
    # K_D^-1 tau, with K_D = m_D omega_n^2
    m_d = np.array(scenario.desired_inertia)
    expected = np.array(TORQUE) / (m_d * WN ** 2)
    got = [result['axes'][a]['steady_error']['measured_rad'] for a in report.AXES]
    np.testing.assert_allclose(got, expected, rtol=0.005)


def test_fit_second_order_direct():
    dt = 1e-3
    t = np.arange(0.0, 5.0, dt)
    tau = np.where((t >= 0.5) & (t < 3.0), 7.0, 0.0)
    e = report.simulate_second_order(t, tau, 30.0, 0.3, 200.0, e0=0.001, de0=-0.01)
    fit = report.fit_second_order(t, e, tau, k_guess=150.0, e0=0.001, de0=-0.01)
    assert fit['omega_n'] == pytest.approx(30.0, rel=1e-6)
    assert fit['zeta'] == pytest.approx(0.3, rel=1e-6)
    assert fit['k'] == pytest.approx(200.0, rel=1e-6)
    # initial state estimated from the data (a line over the first 10 ms)
    fit = report.fit_second_order(t, e, tau, k_guess=150.0)
    assert fit['e0'] == pytest.approx(0.001, rel=0.01)
    for key, want in (('omega_n', 30.0), ('zeta', 0.3), ('k', 200.0)):
        assert fit[key] == pytest.approx(want, rel=1e-3), key


@pytest.mark.parametrize('omega_n, zeta', [(25.0, 0.5), (25.0, 0.35), (8.0, 1.0),
                                            (8.0, 1.0 + 1e-7), (40.0, 2.5), (3.0, 0.02)])
def test_exact_discretisation_matches_expm(omega_n, zeta):
    from scipy.linalg import expm
    dt, k = 1e-3, 50.0
    m = np.zeros((3, 3))
    m[0, 1], m[1, 0], m[1, 1], m[1, 2] = 1.0, -omega_n ** 2, -2 * zeta * omega_n, omega_n ** 2 / k
    md = expm(m * dt)
    ad, bd = report._discretise(omega_n, zeta, k, dt)
    np.testing.assert_allclose(ad, md[:2, :2], rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(bd, md[:2, 2], rtol=1e-8, atol=1e-16)


def test_report_cli_writes_figures_and_summary(good_run, capsys):
    code = report.main([str(good_run)])
    out = capsys.readouterr().out
    assert code == 0, out
    for name in report.FIGURES:
        path = good_run / 'figures' / name
        assert path.is_file() and path.stat().st_size > 10_000, name
        with open(path, 'rb') as f:
            assert f.read(8) == b'\x89PNG\r\n\x1a\n'
    summary = json.loads((good_run / 'summary.json').read_text())
    assert summary['all_passed'] is True
    assert summary['scenario']['name'] == 'synthetic_contact'
    assert summary['scenario']['noise_enabled'] is False
    assert summary['samples'] == int(DURATION * RATE) + 1
    assert summary['sim_duration_s'] == pytest.approx(DURATION)
    assert summary['tolerance_set'] == 'noise_free'
    assert summary['tolerances'] == report.TOLERANCES['noise_free']
    assert summary['target']['omega_n_rad_s'] == pytest.approx(WN)
    assert set(summary['axes']) == set(report.AXES)
    assert 'PASS' in out and 'summary.json' in out and 'figures' in out


def test_underdamped_response_fails_the_zeta_check(underdamped_run, capsys):
    code = report.main([str(underdamped_run)])
    out = capsys.readouterr().out
    assert code == 1
    summary = json.loads((underdamped_run / 'summary.json').read_text())
    assert summary['all_passed'] is False
    for a in report.AXES:
        z = summary['axes'][a]['damping_ratio']
        assert z['fitted'] == pytest.approx(0.35, rel=0.01)
        assert z['passed'] is False
        assert summary['axes'][a]['natural_frequency']['passed'] is True
    assert 'FAIL' in out


def test_noisy_run_passes_the_noise_tolerances(noisy_run):
    """Sensor noise (2e-4 rad on theta, 2 N m on the residual), no sim/true_state topic."""
    arrays, scenario, _ = report.load_inputs(str(noisy_run))
    assert 'true_state' not in arrays          # torque converted with platform_state's theta
    result = report.analyse(arrays, scenario)
    assert result['tolerance_set'] == 'noisy'
    assert result['all_passed'], [c for c in result['checks'] if not c['passed']]
    for a in report.AXES:
        assert result['axes'][a]['natural_frequency']['relative_error'] < 0.02
        assert result['axes'][a]['damping_ratio']['relative_error'] < 0.02


def test_scenario_override_and_free_motion_only(good_run, tmp_path, capsys):
    """--scenario: a free-motion scenario on the same recording: contact FOMs n/a."""
    with open(resolve_scenario_path('free_motion'), encoding='utf-8') as f:
        tree = yaml.safe_load(f)
    path = tmp_path / 'free.yaml'
    path.write_text(yaml.safe_dump(tree))
    arrays, scenario, _ = report.load_inputs(str(good_run), str(path))
    result = report.analyse(arrays, scenario)
    assert result['contact']['applicable'] is False
    assert 'theta_x.damping_ratio' in result['not_applicable']
    quantities = {c['quantity'] for c in result['checks']}
    assert quantities == {'free_motion_max_abs_error', 'residual_rms'}
    # the pulse is now "free motion": its error exceeds the 2 mrad limit
    assert result['all_passed'] is False
    assert result['axes']['theta_x']['residual']['limit_nm'] == pytest.approx(
        report.TOLERANCES['noise_free']['residual_rms_frac'] * max(TORQUE), rel=1e-6)
    # an installed scenario by name works too
    _, by_name, _ = report.load_inputs(str(good_run), 'free_motion')
    assert by_name.name == 'free_motion' and not by_name.pulses


# ---- input errors -------------------------------------------------------------------------

def test_report_refuses_directory_without_recording(tmp_path, capsys):
    write_scenario(tmp_path / 'scenario.yaml')
    code = report.main([str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 2
    assert 'recording.mcap' in err


def test_report_refuses_missing_scenario(good_run, tmp_path, capsys):
    code = report.main([str(good_run), '--scenario', str(tmp_path / 'nope.yaml')])
    assert code == 2
    assert 'nope.yaml' in capsys.readouterr().err


def test_report_names_missing_topics(tmp_path, capsys):
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    write_scenario(tmp_path / 'scenario.yaml')
    with McapRecorder(str(tmp_path / 'recording.mcap')) as rec:
        rec.add_topic(f'{NS}/platform_state', 'sensor_msgs/msg/JointState')
        rec.add_topic(f'{NS}/impedance_error', 'geometry_msgs/msg/Vector3Stamped')
        rec.write(f'{NS}/platform_state', serialize_message(JointState()), 1, 1)
    code = report.main([str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 2
    assert f'{NS}/impedance_error (no messages)' in err
    assert 'impedance_residual' in err and 'external_torque' in err


# ---- recording round trip -----------------------------------------------------------------

def test_read_recording_round_trip(tmp_path):
    from mcap.reader import make_reader
    from geometry_msgs.msg import WrenchStamped
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory

    path = str(tmp_path / 'sub' / 'rt.mcap')    # the directory is created
    rec = McapRecorder(path)
    rec.add_topic('/shoulder/actuator_states', 'sensor_msgs/msg/JointState')
    rec.add_topic('/shoulder/external_torque', 'geometry_msgs/msg/WrenchStamped')
    rec.add_topic('/shoulder/reference', 'trajectory_msgs/msg/JointTrajectory')
    rec.add_topic('/shoulder/empty', 'sensor_msgs/msg/JointState')
    assert rec.add_topic('/shoulder/actuator_states', 'sensor_msgs/msg/JointState') == 1
    with pytest.raises(RecordingError):
        rec.add_topic('/shoulder/actuator_states', 'geometry_msgs/msg/WrenchStamped')
    with pytest.raises(RecordingError):
        rec.write('/not/registered', b'', 0)
    for i in range(25):
        m = JointState()
        _stamp(m.header, i * 1_000_000)
        m.name = [f'actuator_{j}' for j in range(1, 5)]
        m.position = [0.1 * i, 0.2, 0.3, 0.4]
        m.effort = [float(i), 2.0, 3.0, 4.0]
        rec.write('/shoulder/actuator_states', serialize_message(m), i * 1_000_000 + 5)
    for i in range(7):
        w = WrenchStamped()
        _stamp(w.header, i * 1_000_000)
        w.wrench.torque.x = float(i)
        rec.write('/shoulder/external_torque', serialize_message(w), i * 1_000_000)
    jt = JointTrajectory()
    jt.joint_names = ['theta_x', 'theta_y', 'theta_z']
    rec.write('/shoulder/reference', serialize_message(jt), 0)
    assert rec.counts == {'/shoulder/actuator_states': 25, '/shoulder/external_torque': 7,
                          '/shoulder/reference': 1, '/shoulder/empty': 0}
    rec.close()
    rec.close()     # idempotent
    with pytest.raises(RecordingError):
        rec.write('/shoulder/reference', b'', 0)

    got = read_recording(path)
    assert not got.truncated
    assert got.counts() == {'/shoulder/actuator_states': 25, '/shoulder/external_torque': 7,
                            '/shoulder/reference': 1, '/shoulder/empty': 0}
    assert got.schemas == {'/shoulder/actuator_states': 'sensor_msgs/msg/JointState',
                           '/shoulder/external_torque': 'geometry_msgs/msg/WrenchStamped',
                           '/shoulder/reference': 'trajectory_msgs/msg/JointTrajectory',
                           '/shoulder/empty': 'sensor_msgs/msg/JointState'}
    log_times = [lt for lt, _ in got['/shoulder/actuator_states']]
    assert log_times == [i * 1_000_000 + 5 for i in range(25)]
    msg = got['/shoulder/actuator_states'][3][1]
    assert list(msg.name) == ['actuator_1', 'actuator_2', 'actuator_3', 'actuator_4']
    assert msg.position[0] == pytest.approx(0.3)
    assert got['/shoulder/reference'][0][1].joint_names == ['theta_x', 'theta_y', 'theta_z']
    only = read_recording(path, topics=['external_torque'])
    assert list(only) == ['/shoulder/external_torque']

    arrays = topic_arrays(got)
    a = arrays['actuator_states']
    assert a['position'].shape == (25, 4) and a['effort'].shape == (25, 4)
    np.testing.assert_allclose(a['t'], np.arange(25) * 1e-3)
    np.testing.assert_allclose(a['effort'][:, 0], np.arange(25))
    np.testing.assert_allclose(arrays['external_torque']['torque_base'][:, 0], np.arange(7))

    with open(path, 'rb') as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    channels = {c.topic: c for c in summary.channels.values()}
    assert set(channels) == set(got.counts())
    for c in channels.values():
        assert c.message_encoding == 'cdr'
        assert summary.schemas[c.schema_id].encoding == 'ros2msg'
    names = {summary.schemas[c.schema_id].name for c in channels.values()}
    assert names == {'sensor_msgs/msg/JointState', 'geometry_msgs/msg/WrenchStamped',
                     'trajectory_msgs/msg/JointTrajectory'}
    assert summary.statistics.message_count == 33
    text = summary.schemas[channels['/shoulder/actuator_states'].schema_id].data.decode()
    assert text == message_definition('sensor_msgs/msg/JointState')


def test_message_definition_format():
    text = message_definition('geometry_msgs/msg/WrenchStamped')
    sep = '\n' + '=' * 80 + '\n'
    parts = text.split(sep)
    assert 'std_msgs/Header header' in parts[0]
    headers = [p.splitlines()[0] for p in parts[1:]]
    assert headers == ['MSG: std_msgs/Header', 'MSG: builtin_interfaces/Time',
                       'MSG: geometry_msgs/Wrench', 'MSG: geometry_msgs/Vector3']
    with pytest.raises(RecordingError, match='not found'):
        message_definition('no_such_pkg/msg/Nothing')


# ---- interrupted writes ---------------------------------------------------------------------

KILLED_WRITER = textwrap.dedent('''
    import os, sys
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    from shoulder_sim.recording import McapRecorder
    rec = McapRecorder(sys.argv[1], flush_interval=3600.0)   # no time-based flush
    rec.add_topic('/shoulder/actuator_states', 'sensor_msgs/msg/JointState')
    rec.add_topic('/shoulder/platform_state', 'sensor_msgs/msg/JointState')
    def msg(i):
        m = JointState()
        m.header.stamp.sec = i
        m.position = [float(i)]
        return serialize_message(m)
    for i in range(100):
        rec.write('/shoulder/actuator_states', msg(i), i)
    rec.flush()                       # what a chunk boundary / the flush timer does
    for i in range(100, 130):
        rec.write('/shoulder/actuator_states', msg(i), i)
        rec.write('/shoulder/platform_state', msg(i), i)
    os._exit(0)                       # killed: no close(), the open chunk is lost
''')


def test_killed_writer_keeps_flushed_chunks(tmp_path):
    path = str(tmp_path / 'killed.mcap')
    proc = subprocess.run([sys.executable, '-c', KILLED_WRITER, path], timeout=60,
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    got = read_recording(path)
    assert got.truncated
    # everything flushed survives (in order); the unflushed chunk does not
    assert [m.header.stamp.sec for _, m in got['/shoulder/actuator_states']] == list(range(100))
    assert got.counts() == {'/shoulder/actuator_states': 100, '/shoulder/platform_state': 0}
    assert got.schemas['/shoulder/platform_state'] == 'sensor_msgs/msg/JointState'
    with pytest.raises(RecordingError, match='not finished'):
        read_recording(path, allow_truncated=False)


def test_copy_mid_write_is_recovered_up_to_the_last_complete_chunk(tmp_path):
    """A file cut at an arbitrary byte (inside a chunk) keeps the chunks before it."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    path = str(tmp_path / 'full.mcap')
    with McapRecorder(path, chunk_size=4096, flush_interval=3600.0) as rec:
        rec.add_topic('/a', 'sensor_msgs/msg/JointState')
        for i in range(2000):
            m = JointState()
            m.header.stamp.sec = i
            m.name = ['theta_x', 'theta_y', 'theta_z']
            m.position = [float(i), 0.0, 0.0]
            rec.write('/a', serialize_message(m), i)
    data = open(path, 'rb').read()
    cut = str(tmp_path / 'cut.mcap')
    with open(cut, 'wb') as f:
        f.write(data[:len(data) // 2 + 7])
    got = read_recording(cut)
    assert got.truncated and got.dropped_bytes > 0
    secs = [m.header.stamp.sec for _, m in got['/a']]
    assert 0 < len(secs) < 2000
    assert secs == list(range(len(secs)))       # a prefix, nothing corrupt


def test_unusable_files_raise_clear_errors(tmp_path):
    empty = tmp_path / 'empty.mcap'
    empty.write_bytes(b'')
    with pytest.raises(RecordingError, match='empty'):
        read_recording(str(empty))
    junk = tmp_path / 'junk.mcap'
    junk.write_bytes(b'not an mcap file at all')
    with pytest.raises(RecordingError, match='not an MCAP file'):
        read_recording(str(junk))
    with pytest.raises(RecordingError, match='no such file'):
        read_recording(str(tmp_path / 'missing.mcap'))


def test_report_reads_a_truncated_recording(good_run, tmp_path):
    """A run whose recorder was killed: the report still works on what was flushed."""
    data = (good_run / 'recording.mcap').read_bytes()
    d = tmp_path / 'killed_run'
    d.mkdir()
    (d / 'scenario.yaml').write_bytes((good_run / 'scenario.yaml').read_bytes())
    (d / 'recording.mcap').write_bytes(data[:int(len(data) * 0.9)])
    arrays, scenario, recording = report.load_inputs(str(d))
    assert recording.truncated
    assert 0 < len(arrays['impedance_error']['t']) < int(DURATION * RATE) + 1


def test_free_motion_tolerance_constants():
    assert report.TOLERANCES['noise_free']['free_motion_max_abs_rad'] == 0.002
    assert report.TOLERANCES['noisy']['free_motion_max_abs_rad'] == 0.005
    assert report.predicted_overshoot(0.5) == pytest.approx(0.163, abs=5e-4)
    assert report.predicted_overshoot(1.2) == 0.0
    assert math.isclose(report.TOLERANCES['noisy']['residual_rms_frac'], 0.5)

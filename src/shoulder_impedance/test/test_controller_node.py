"""impedance_controller node, alone in its own domain: the test plays plant and estimator.

It publishes the reference, external torques, measured actuator forces and platform states,
and checks actuator_commands, impedance_error and impedance_residual against the library
(ImpedanceLaw, CubicTrajectory, ForceLagCompensation, impedance_residual) evaluated here on
the same inputs, sample by sample (publish a state, wait for its three outputs).

Ordering of the inputs of one sample. The controller pairs a state with the torque of the
same stamp (or the latest older one) and the measured forces of the same stamp, *as far as
they have been received* when the state is handled. Messages on different topics have no
delivery order in DDS, and with `-p executor:=single_threaded` rclpy runs the callbacks
ready in one wake-up in subscription creation order (platform_state first); so a torque
published just before its state may be handled after it. To make the pairing
deterministic whatever the executor, the test publishes the torque and forces of sample k+1
*before* the state of sample k: when state k is sent, its torque and forces went out one
whole round trip earlier (state k-1 -> its command) and have been handled. Future-stamped
torques and forces do not affect earlier samples (only stamps <= t are used).
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / 'shoulder_sim' / 'test'))
import rosgraph_helpers as rg  # noqa: E402
from rosgraph_helpers import ros_graph  # noqa: E402,F401  (pytest fixture)

from shoulder_description import load_parameters  # noqa: E402
from shoulder_impedance.distribution import ForceLagCompensation  # noqa: E402
from shoulder_impedance.gains import design_gains, hz_to_rad_s  # noqa: E402
from shoulder_impedance.law import ImpedanceLaw, ResidualMonitor, impedance_residual  # noqa: E402
from shoulder_impedance.trajectory import CubicTrajectory  # noqa: E402
from shoulder_kinematics import contract  # noqa: E402
from shoulder_kinematics import ros_interface as ri  # noqa: E402
from shoulder_kinematics.dynamics import ShoulderDynamics  # noqa: E402
from shoulder_kinematics.kinematics import ShoulderKinematics  # noqa: E402
from shoulder_kinematics.rotation import generalized_from_base_torque  # noqa: E402

pytestmark = pytest.mark.integration

STATUS = '/shoulder/impedance_controller'
# residual_filter_hz 0: the published residual is the raw eq. 21 (finite-difference e_ddot)
EXACT_LAW_PARAMS = {'natural_frequency_hz': 4.0, 'damping_ratio': 0.5,
                    'desired_inertia': [0.5, 0.5, 0.1], 'force_lag_compensation': False,
                    'residual_filter_hz': 0.0}
DEFAULT_RESIDUAL_FILTER_HZ = 20.0    # the node's default residual_filter_hz
TARGET = [0.2, -0.1, 0.15]       # the reference's one point [rad], at time_from_start 2 s
T0_NS = 3_000_000_000            # first state stamp: 3 s
DT_NS = 1_000_000                # 1 ms


@pytest.fixture(scope='module')
def params():
    return load_parameters()


@pytest.fixture(scope='module')
def model(params):
    dyn = ShoulderDynamics(params)
    target = design_gains(hz_to_rad_s(4.0), 0.5, [0.5, 0.5, 0.1])
    return {'law': ImpedanceLaw(dyn, target), 'target': target,
            'lag': ForceLagCompensation(params.force_time_constant, params.force_limits),
            'kin': ShoulderKinematics(params)}


def assert_close(actual, expected, what: str, rtol: float = 1e-9):
    """Equal within rtol relative to the vector's magnitude (robust to components near 0)."""
    actual = np.asarray(actual, float)
    expected = np.asarray(expected, float)
    scale = max(1.0, float(np.abs(expected).max()))
    np.testing.assert_allclose(actual, expected, rtol=rtol, atol=rtol * scale, err_msg=what)


def state_at(k: int):
    """A smooth, arbitrary platform state (not from the dynamics: the law does not care)."""
    t = k * 1e-3
    w = 2 * np.pi * np.array([1.3, 0.7, 2.1])
    a = np.array([0.05, -0.04, 0.03])
    ph = np.array([0.0, 1.0, 0.4])
    theta = np.array([0.02, 0.01, -0.03]) + a * np.sin(w * t + ph)
    theta_dot = a * w * np.cos(w * t + ph)
    return theta, theta_dot


def torque_at(k: int):
    t = k * 1e-3
    return np.array([1.2 * np.sin(2 * np.pi * 3 * t), -0.7 + 0.2 * np.cos(2 * np.pi * 5 * t),
                     0.4 * np.sin(2 * np.pi * 2 * t + 0.3)])


class ControllerHarness:
    def __init__(self, graph: rg.RosGraph, params: dict | None):
        from geometry_msgs.msg import Vector3Stamped, WrenchStamped
        from sensor_msgs.msg import JointState
        from trajectory_msgs.msg import JointTrajectory
        self.graph = graph
        self.proc = graph.start('shoulder_impedance', 'impedance_controller', params)
        node = graph.init_ros()
        qos = rg.test_qos()
        self.pub_ref = node.create_publisher(JointTrajectory, contract.REFERENCE, ri.REFERENCE_QOS)
        self.pub_torque = node.create_publisher(WrenchStamped, contract.EXTERNAL_TORQUE, qos)
        self.pub_act = node.create_publisher(JointState, contract.ACTUATOR_STATES, qos)
        self.pub_state = node.create_publisher(JointState, contract.PLATFORM_STATE, qos)
        self.cmds = rg.Collector(graph, JointState, contract.ACTUATOR_COMMANDS, qos)
        self.errs = rg.Collector(graph, Vector3Stamped, contract.IMPEDANCE_ERROR, qos)
        self.ress = rg.Collector(graph, Vector3Stamped, contract.IMPEDANCE_RESIDUAL, qos)
        self.diag = rg.DiagnosticsWatcher(graph)          # last: the discovery handshake
        rg.wait_for_diagnostics(graph, self.diag, STATUS)
        for pub in (self.pub_ref, self.pub_torque, self.pub_act, self.pub_state):
            graph.wait_for_subscribers(pub)

    # ------------------------------------------------------------------ messages
    def send_reference(self, points, names=contract.JOINT_NAMES, stamp_ns: int = 0):
        from builtin_interfaces.msg import Duration
        from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
        msg = JointTrajectory()
        msg.header.stamp = rg.make_stamp(stamp_ns)
        msg.joint_names = list(names)
        for pos, t in points:
            p = JointTrajectoryPoint()
            p.positions = [float(x) for x in pos]
            ns = int(round(t * 1e9))
            p.time_from_start = Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
            msg.points.append(p)
        self.pub_ref.publish(msg)

    def send_torque(self, ns: int, tau_base):
        from geometry_msgs.msg import WrenchStamped
        m = WrenchStamped()
        m.header.stamp = rg.make_stamp(ns)
        m.header.frame_id = contract.BASE_FRAME
        m.wrench.torque.x, m.wrench.torque.y, m.wrench.torque.z = (float(v) for v in tau_base)
        self.pub_torque.publish(m)

    def send_forces(self, ns: int, forces, lengths):
        from sensor_msgs.msg import JointState
        m = JointState()
        m.header.stamp = rg.make_stamp(ns)
        m.name = list(contract.ACTUATOR_NAMES)
        m.position = [float(x) for x in lengths]
        m.effort = [float(x) for x in forces]
        self.pub_act.publish(m)

    def send_state(self, ns: int, theta, theta_dot, names=contract.JOINT_NAMES):
        from sensor_msgs.msg import JointState
        m = JointState()
        m.header.stamp = rg.make_stamp(ns)
        m.header.frame_id = contract.BASE_FRAME
        m.name = list(names)
        m.position = [float(x) for x in theta]
        m.velocity = [float(x) for x in theta_dot]
        self.pub_state.publish(m)

    def step(self, ns: int, theta, theta_dot):
        """Publish one state, return (command, error, residual) stamped with it."""
        self.send_state(ns, theta, theta_dot)
        cmd = self.cmds.wait_for_stamp(ns)
        err = self.errs.wait_for_stamp(ns)
        res = self.ress.wait_for_stamp(ns)
        return cmd, err, res

    def run(self, samples):
        """samples: dicts with ns, theta, theta_dot and optional tau_base / f_meas / lengths.

        The torque and forces of sample k+1 go out before the state of sample k (module
        docstring), i.e. once the command of sample k-1 has come back, a whole round trip
        after the torque and forces of sample k, which the node has taken by then: the
        node's loop subscriptions keep only the newest message, so none may be overwritten
        before it is taken. Returns [(command, error, residual)] per sample.
        """
        def aux(s):
            if s.get('tau_base') is not None:
                self.send_torque(s['ns'], s['tau_base'])
            if s.get('f_meas') is not None:
                self.send_forces(s['ns'], s['f_meas'], s['lengths'])
        out = []
        for k, s in enumerate(samples):
            if k + 1 < len(samples):
                aux(samples[k + 1])
            out.append(self.step(s['ns'], s['theta'], s['theta_dot']))
        return out

    def wait_diag(self, predicate, what: str):
        return self.diag.wait_for(STATUS, predicate, what=what)


def vec(m):
    return np.array([m.vector.x, m.vector.y, m.vector.z])


def check_outputs(outputs, samples, expected):
    for (cmd, err, res), s, (f, e, r) in zip(outputs, samples, expected):
        k = (s['ns'] - T0_NS) // DT_NS
        for m in (cmd, err, res):
            assert rg.stamp_ns(m.header.stamp) == s['ns']
        assert list(cmd.name) == list(contract.ACTUATOR_NAMES)
        assert err.header.frame_id == res.header.frame_id == contract.BASE_FRAME
        assert_close(cmd.effort, f, f'sample {k}: actuator_commands.effort')
        assert_close(vec(err), e, f'sample {k}: impedance_error')
        assert_close(vec(res), r, f'sample {k}: impedance_residual')


def expected_outputs(model, samples, trajectory=None, hold=None, lag=False,
                     residual_filter_hz: float = 0.0):
    """(forces, error, residual) per sample, from the library on the same inputs.

    residual_filter_hz = 0: eq. 21 computed here, r = M_D e_ddot + B_D e_dot + K_D e - tau_e
    with e_ddot the finite difference of e_dot between consecutive accepted samples (zero for
    the first); otherwise the library's filtered ResidualMonitor, as the node uses it.
    """
    law, target = model['law'], model['target']
    monitor = ResidualMonitor(target, residual_filter_hz) if residual_filter_hz > 0 else None
    out = []
    last_t = last_e_dot = None
    e_ddot = np.zeros(3)
    for s in samples:
        t = rg.stamp_sec(s['ns'])
        theta, theta_dot = s['theta'], s['theta_dot']
        if trajectory is not None:
            ref = trajectory.sample(t)
            th_d, th_d_dot, th_d_ddot = ref.position, ref.velocity, ref.acceleration
        else:
            th_d, th_d_dot, th_d_ddot = hold, np.zeros(3), np.zeros(3)
        tau_base = s['tau_base'] if s.get('tau_base') is not None else np.zeros(3)
        tau_e = generalized_from_base_torque(theta, tau_base)
        o = law.compute(theta, theta_dot, th_d, th_d_dot, th_d_ddot, tau_e)
        forces = o.forces
        dt = t - last_t if last_t is not None else 0.0
        if lag and s.get('f_meas') is not None:
            forces = model['lag'].command(o.forces, s['f_meas'], dt)[0]
        if monitor is not None:
            res = monitor.update(t, o.error, o.error_rate, tau_e)
        else:
            if last_e_dot is not None and dt > 0.0:
                e_ddot = (o.error_rate - last_e_dot) / dt
            res = impedance_residual(target, o.error, o.error_rate, e_ddot, tau_e)
        out.append((forces, o.error, res))
        last_t, last_e_dot = t, o.error_rate
    return out


def reference_trajectory(params, start_ns: int, hold, points):
    """The node's trajectory_from_msg for a zero-stamped reference started at start_ns."""
    start = rg.stamp_sec(start_ns)
    times = [start] + [start + int(t) + round((t - int(t)) * 1e9) * 1e-9 for _, t in points]
    pos = [list(hold)] + [list(p) for p, _ in points]
    return CubicTrajectory(times, pos, [[0.0] * 3] * len(times), angle_limits=params.angle_limits)


def samples_range(k0: int, k1: int, torque: bool = False):
    out = []
    for k in range(k0, k1):
        theta, theta_dot = state_at(k)
        out.append({'ns': T0_NS + k * DT_NS, 'theta': theta, 'theta_dot': theta_dot,
                    'tau_base': torque_at(k) if torque and k > 0 else None})
    return out


# ---------------------------------------------------------------------------- exact law
def test_commands_follow_the_impedance_law(ros_graph, params, model):
    h = ControllerHarness(ros_graph, EXACT_LAW_PARAMS)
    # the reference arrives before any state: it starts with the first state (zero stamp)
    h.send_reference([(TARGET, 2.0)])
    h.wait_diag(lambda d: 'reference received' in d['_message'],
                'the controller acknowledging the reference')
    # sample 0 has no torque (its torque could not be sent one round trip ahead)
    samples = samples_range(0, 80, torque=True)
    outputs = h.run(samples)
    traj = reference_trajectory(params, samples[0]['ns'], samples[0]['theta'], [(TARGET, 2.0)])
    # the reference really moves here: theta_d, its rate and acceleration are not trivial
    mid = traj.sample(rg.stamp_sec(samples[-1]['ns']))
    assert np.abs(mid.velocity).max() > 1e-3 and np.abs(mid.acceleration).max() > 1e-2
    check_outputs(outputs, samples, expected_outputs(model, samples, trajectory=traj))
    d = h.wait_diag(lambda d: rg.count(d, 'samples') == len(samples),
                    f'diagnostics samples = {len(samples)}')
    assert d['reference_active'] == 'True'
    assert rg.count(d, 'references_accepted') == 1
    assert rg.count(d, 'rejected_states') == 0 and rg.count(d, 'rejected_torques') == 0
    assert rg.count(d, 'torque_missing') <= 1      # sample 0 only, if torque 1 came first
    assert h.proc.alive()


def test_force_lag_compensation(ros_graph, params, model):
    h = ControllerHarness(ros_graph, None)      # defaults: 4 Hz, 0.5, [0.5,0.5,0.1], lag on
    h.send_reference([(TARGET, 2.0)])
    h.wait_diag(lambda d: 'reference received' in d['_message'],
                'the controller acknowledging the reference')
    samples = samples_range(0, 60, torque=True)
    traj = reference_trajectory(params, samples[0]['ns'], samples[0]['theta'], [(TARGET, 2.0)])
    # measured forces near the law's (so the compensated command stays within the limits);
    # sample 0 has none (and dt = 0 there: no compensation either way)
    uncompensated = expected_outputs(model, samples, trajectory=traj,
                                     residual_filter_hz=DEFAULT_RESIDUAL_FILTER_HZ)
    for k, (s, (f, _, _)) in enumerate(zip(samples, uncompensated)):
        if k > 0:
            s['f_meas'] = 0.8 * f + np.array([5.0, -4.0, 3.0, -2.0])
            s['lengths'] = model['kin'].lengths(s['theta'])
    expected = expected_outputs(model, samples, trajectory=traj, lag=True,
                                residual_filter_hz=DEFAULT_RESIDUAL_FILTER_HZ)
    f_min, f_max = params.force_limits
    assert all(np.all((f > f_min) & (f < f_max)) for f, _, _ in expected)   # no clipping
    # the compensation changes the command substantially (it is really exercised)
    assert max(np.abs(a[0] - b[0]).max() for a, b in zip(expected[1:], uncompensated[1:])) > 1.0
    outputs = h.run(samples)
    check_outputs(outputs, samples, expected)
    d = h.wait_diag(lambda d: rg.count(d, 'samples') == len(samples),
                    f'diagnostics samples = {len(samples)}')
    assert rg.count(d, 'force_missing') == 1       # sample 0
    assert rg.count(d, 'rejected_actuator_states') == 0
    assert h.proc.alive()


# ---------------------------------------------------------------------------- hold, bad input
def test_hold_then_bad_references_and_states(ros_graph, params, model):
    h = ControllerHarness(ros_graph, EXACT_LAW_PARAMS)
    # 1. no reference yet: it holds the first state's orientation
    first = samples_range(0, 10)
    hold = first[0]['theta']
    out = h.run(first)
    check_outputs(out, first, expected_outputs(model, first, hold=hold))
    np.testing.assert_array_equal(vec(out[0][1]), np.zeros(3))
    for (cmd, err, res), s in zip(out, first):
        assert_close(vec(err), hold - s['theta'], 'error while holding')

    # 2. a valid reference, received after state 9: it starts at state 9's stamp from the hold
    h.send_reference([(TARGET, 2.0)])
    d = h.wait_diag(lambda d: rg.count(d, 'references_accepted') == 1, 'reference accepted')
    assert d['reference_active'] == 'True'
    traj = reference_trajectory(params, first[-1]['ns'], hold, [(TARGET, 2.0)])
    seq = samples_range(10, 20)
    check_outputs(h.run(seq), seq, expected_outputs(model, first + seq, trajectory=traj)[10:])
    # (expected_outputs over first + seq: the e_ddot of sample 10 needs sample 9's e_dot; the
    # hold phase gives the same first outputs as the reference starting exactly at sample 9)

    # 3. a reference outside the workspace is refused; the active one stays
    h.send_reference([([0.8, 0.0, 0.0], 2.0)])
    d = h.wait_diag(lambda d: rg.count(d, 'references_refused') >= 1,
                    'the out-of-workspace reference refused')
    assert rg.count(d, 'references_accepted') == 1
    assert 'workspace' in d['last_error']
    # 4. so is one with wrong joint names
    h.send_reference([(TARGET, 1.0)], names=('theta_x', 'theta_y', 'yaw'))
    d = h.wait_diag(lambda d: rg.count(d, 'references_refused') >= 2,
                    'the reference with wrong joint names refused')
    assert rg.count(d, 'references_refused') == 2
    assert rg.count(d, 'references_accepted') == 1
    assert 'joint_names' in d['last_error']
    seq2 = samples_range(20, 30)
    all_s = first + seq + seq2
    check_outputs(h.run(seq2), seq2, expected_outputs(model, all_s, trajectory=traj)[20:])

    # 5. a state with NaN (position or velocity) or wrong names gets no command. The node
    #    keeps only the newest platform_state: each is sent once the previous one is
    #    consumed (seen in the rejected count)
    bad_ns = []
    theta, theta_dot = state_at(30)
    for k, (th, thd, names) in enumerate([
            (np.array([np.nan, 0.0, 0.0]), theta_dot, contract.JOINT_NAMES),
            (theta, np.array([0.0, np.inf, 0.0]), contract.JOINT_NAMES),
            (theta, theta_dot, ('theta_x', 'theta_y', 'theta_w'))]):
        ns = T0_NS + (30 + k) * DT_NS
        h.send_state(ns, th, thd, names)
        bad_ns.append(ns)
        h.wait_diag(lambda d, n=k + 1: rg.count(d, 'rejected_states') >= n,
                    f'rejected_states = {k + 1}')
    good = samples_range(33, 36)
    out = h.run(good)
    for ns in bad_ns:
        assert ns not in h.cmds.by_stamp and ns not in h.errs.by_stamp
    # the rejected states left no trace: sample 33 follows sample 29 (dt = 4 ms for e_ddot)
    check_outputs(out, good, expected_outputs(model, all_s + good, trajectory=traj)[30:])
    d = h.wait_diag(lambda d: rg.count(d, 'samples') >= 33, 'diagnostics samples = 33')
    assert rg.count(d, 'rejected_states') == 3
    assert rg.count(d, 'samples') == 33
    assert d['_level'] == 1                     # WARN
    assert len(h.cmds.msgs) == 33 and not h.cmds.duplicates
    assert h.proc.alive()

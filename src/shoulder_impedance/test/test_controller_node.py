"""impedance_controller node, alone in its own domain: the test plays plant and estimator.

It publishes the reference, external torques, measured actuator forces and platform states,
and checks actuator_commands, impedance_error and impedance_residual against the library
object the node wraps (shoulder_impedance.controller.ImpedanceController), fed here with the
same inputs in the same sequence: the node must add nothing but messages. The step itself is
tested in test_controller.py.

Matching: the node computes sample k from platform_state k, external_torque k and (with
force-lag compensation) actuator_states k, matched by exact stamp, whatever order they arrive
in. The tests send the inputs of each sample in different orders, including the torque only
after the node has taken (and holds back) the state, and check that the node used the torque of
that sample; a sample whose input never comes is computed after `input_timeout` with the
documented fallback (the newest older torque; counted, WARN).
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / 'shoulder_sim' / 'test'))
import rosgraph_helpers as rg  # noqa: E402
from rosgraph_helpers import ros_graph  # noqa: E402,F401  (pytest fixture)

from shoulder_description import load_parameters  # noqa: E402
from shoulder_impedance import controller as ctl  # noqa: E402
from shoulder_impedance.gains import design_gains, hz_to_rad_s  # noqa: E402
from shoulder_kinematics import contract  # noqa: E402
from shoulder_kinematics import ros_interface as ri  # noqa: E402
from shoulder_kinematics.kinematics import ShoulderKinematics  # noqa: E402

pytestmark = pytest.mark.integration

STATUS = '/shoulder/impedance_controller'
# residual_filter_hz 0: the published residual is the raw eq. 21 (finite-difference e_ddot)
EXACT_LAW_PARAMS = {'natural_frequency_hz': 4.0, 'damping_ratio': 0.5,
                    'desired_inertia': [0.5, 0.5, 0.1], 'force_lag_compensation': False,
                    'residual_filter_hz': 0.0}
DEFAULTS = {'force_lag_compensation': True, 'residual_filter_hz': 20.0}   # the node's defaults
TARGET = [0.2, -0.1, 0.15]       # the reference's one point [rad], at time_from_start 2 s
T0_NS = 3_000_000_000            # first state stamp: 3 s
DT_NS = 1_000_000                # 1 ms


@pytest.fixture(scope='module')
def params():
    return load_parameters()


def paper_target():
    return design_gains(hz_to_rad_s(4.0), 0.5, [0.5, 0.5, 0.1])


def mirror(params, node_params: dict | None):
    """The library object the node runs, configured as the node is."""
    p = {**DEFAULTS, **(node_params or {})}
    return ctl.ImpedanceController(params, paper_target(),
                                   force_lag_compensation=p['force_lag_compensation'],
                                   residual_filter_hz=p['residual_filter_hz'])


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
    """Base-frame torque; consecutive samples differ by far more than the comparison's rtol."""
    t = k * 1e-3
    return np.array([1.2 * np.sin(2 * np.pi * 3 * t) + 0.8 * (k % 3),
                     -0.7 + 0.2 * np.cos(2 * np.pi * 5 * t) - 0.5 * (k % 2),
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
        """points: (position, time_from_start [s]); returns them as the library takes them."""
        from builtin_interfaces.msg import Duration
        from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
        msg = JointTrajectory()
        msg.header.stamp = rg.make_stamp(stamp_ns)
        msg.joint_names = list(names)
        lib = []
        for pos, t in points:
            p = JointTrajectoryPoint()
            p.positions = [float(x) for x in pos]
            ns = int(round(t * 1e9))
            p.time_from_start = Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
            msg.points.append(p)
            lib.append((ns, list(p.positions), []))
        self.pub_ref.publish(msg)
        return list(names), lib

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

    def outputs(self, ns: int):
        return (self.cmds.wait_for_stamp(ns), self.errs.wait_for_stamp(ns),
                self.ress.wait_for_stamp(ns))

    def run(self, samples, state_first_every: int = 0):
        """Send each sample's inputs and wait for its three outputs.

        The torque and forces go before the state, except for every `state_first_every`-th
        sample, where the state goes first (the torque and forces right after it, with no
        wait: the node may take them in either order). The node's platform_state
        subscription keeps only the newest message: the next state goes out once the
        outputs of this one came back. Returns [(command, error, residual)] per sample.
        """
        out = []
        for i, s in enumerate(samples):
            state_first = state_first_every and i % state_first_every == 0
            if state_first:
                self.send_state(s['ns'], s['theta'], s['theta_dot'])
            if s.get('tau_base') is not None:
                self.send_torque(s['ns'], s['tau_base'])
            if s.get('f_meas') is not None:
                self.send_forces(s['ns'], s['f_meas'], s['lengths'])
            if not state_first:
                self.send_state(s['ns'], s['theta'], s['theta_dot'])
            out.append(self.outputs(s['ns']))
        return out

    def wait_diag(self, predicate, what: str):
        return self.diag.wait_for(STATUS, predicate, what=what)


def vec(m):
    return np.array([m.vector.x, m.vector.y, m.vector.z])


def library_outputs(lib: ctl.ImpedanceController, samples):
    """The library object's results for the same inputs (the node's torque is sample k's)."""
    return [lib.step(s['ns'], s['theta'], s['theta_dot'], s.get('tau_base'), s.get('f_meas'),
                     torque_missing=s.get('torque_missing', False)) for s in samples]


def check_outputs(outputs, samples, expected):
    for (cmd, err, res), s, r in zip(outputs, samples, expected):
        k = (s['ns'] - T0_NS) // DT_NS
        for m in (cmd, err, res):
            assert rg.stamp_ns(m.header.stamp) == s['ns']
        assert list(cmd.name) == list(contract.ACTUATOR_NAMES)
        assert err.header.frame_id == res.header.frame_id == contract.BASE_FRAME
        assert_close(cmd.effort, r.forces, f'sample {k}: actuator_commands.effort')
        assert_close(vec(err), r.error, f'sample {k}: impedance_error')
        assert_close(vec(res), r.residual, f'sample {k}: impedance_residual')


def samples_range(k0: int, k1: int, torque: bool = True):
    out = []
    for k in range(k0, k1):
        theta, theta_dot = state_at(k)
        out.append({'ns': T0_NS + k * DT_NS, 'theta': theta, 'theta_dot': theta_dot,
                    'tau_base': torque_at(k) if torque else None})
    return out


def with_forces(samples, lib_params, params):
    """Measured forces near the law's, so the compensated command stays within the limits."""
    probe = mirror(params, lib_params)
    kin = ShoulderKinematics(params)
    probe.lag_compensation = False
    for s, r in zip(samples, library_outputs(probe, samples)):
        s['f_meas'] = 0.8 * r.forces + np.array([5.0, -4.0, 3.0, -2.0])
        s['lengths'] = kin.lengths(s['theta'])
    return samples


# ---------------------------------------------------------------------------- the law
def test_commands_follow_the_library_controller(ros_graph, params):
    h = ControllerHarness(ros_graph, EXACT_LAW_PARAMS)
    lib = mirror(params, EXACT_LAW_PARAMS)
    # the reference arrives before any state: it starts with the first state (zero stamp)
    lib.set_reference(*h.send_reference([(TARGET, 2.0)]))
    h.wait_diag(lambda d: 'reference received' in d['_message'],
                'the controller acknowledging the reference')
    samples = samples_range(0, 80)
    outputs = h.run(samples, state_first_every=4)
    expected = library_outputs(lib, samples)
    # the reference really moves here: theta_d, its rate and acceleration are not trivial
    ref = lib.trajectory.sample(ctl.stamp_seconds(samples[-1]['ns']))
    assert np.abs(ref.velocity).max() > 1e-3 and np.abs(ref.acceleration).max() > 1e-2
    check_outputs(outputs, samples, expected)
    d = h.wait_diag(lambda d: rg.count(d, 'samples') == len(samples),
                    f'diagnostics samples = {len(samples)}')
    assert d['reference_active'] == 'True'
    assert rg.count(d, 'references_accepted') == 1
    assert rg.count(d, 'rejected_states') == 0 and rg.count(d, 'rejected_torques') == 0
    assert rg.count(d, 'torque_missing') == 0 and rg.count(d, 'inputs_complete') == len(samples)
    assert d['required_inputs'] == 'external_torque,platform_state'
    assert d['_level'] == 0
    assert h.proc.alive()


def test_force_lag_compensation_and_gains_in_diagnostics(ros_graph, params):
    h = ControllerHarness(ros_graph, None)      # defaults: 4 Hz, 0.5, [0.5,0.5,0.1], lag on
    lib = mirror(params, None)
    lib.set_reference(*h.send_reference([(TARGET, 2.0)]))
    h.wait_diag(lambda d: 'reference received' in d['_message'],
                'the controller acknowledging the reference')
    samples = with_forces(samples_range(0, 60), None, params)
    expected = library_outputs(lib, samples)
    f_min, f_max = params.force_limits
    assert all(np.all((r.forces > f_min) & (r.forces < f_max)) for r in expected)   # no clipping
    assert all(r.lag_compensated for r in expected[1:])       # sample 0: dt = 0
    outputs = h.run(samples, state_first_every=3)
    check_outputs(outputs, samples, expected)
    d = h.wait_diag(lambda d: rg.count(d, 'samples') == len(samples),
                    f'diagnostics samples = {len(samples)}')
    assert rg.count(d, 'forces_missing') == 0 and rg.count(d, 'torque_missing') == 0
    assert rg.count(d, 'rejected_actuator_states') == 0
    assert d['required_inputs'] == 'actuator_states,external_torque,platform_state'
    # the gains in force, 9 row-major values each, at full precision
    target = paper_target()
    for key, m in (('target_inertia', target.inertia), ('target_damping', target.damping),
                   ('target_stiffness', target.stiffness)):
        assert_close(json.loads(d[key]), np.ravel(m), key, rtol=1e-15)
    assert h.proc.alive()


# ---------------------------------------------------------------------------- matching
def test_torque_arriving_after_its_state_is_waited_for(ros_graph, params):
    """State k first; the node holds it back until external_torque k, then uses torque k."""
    node_params = {**EXACT_LAW_PARAMS, 'input_timeout': 30.0}
    h = ControllerHarness(ros_graph, node_params)
    lib = mirror(params, node_params)
    samples = samples_range(0, 4)
    out = []
    for i, s in enumerate(samples):
        h.send_state(s['ns'], s['theta'], s['theta_dot'])
        h.wait_diag(lambda d: rg.count(d, 'inputs_pending') == 1
                    and rg.count(d, 'samples') == i,
                    f'state {i} held back, waiting for its torque')
        assert s['ns'] not in h.cmds.by_stamp            # nothing computed without torque k
        h.send_torque(s['ns'], s['tau_base'])
        out.append(h.outputs(s['ns']))
    expected = library_outputs(lib, samples)
    check_outputs(out, samples, expected)
    # the older torque would have given a clearly different command
    older = library_outputs(mirror(params, node_params),
                            [samples[0]] + [{**s, 'tau_base': p['tau_base']}
                                            for p, s in zip(samples, samples[1:])])
    assert max(np.abs(a.forces - b.forces).max() for a, b in zip(older[1:], expected[1:])) > 1.0
    d = h.wait_diag(lambda d: rg.count(d, 'samples') == 4, 'diagnostics samples = 4')
    assert rg.count(d, 'torque_missing') == 0 and rg.count(d, 'inputs_complete') == 4
    assert d['_level'] == 0


def test_missing_torque_falls_back_to_the_newest_older_one(ros_graph, params):
    node_params = {**EXACT_LAW_PARAMS, 'input_timeout': 2.0}
    h = ControllerHarness(ros_graph, node_params)
    lib = mirror(params, node_params)
    s0, s1, s2, s3 = samples_range(0, 4)
    out = h.run([s0])
    # sample 1: its torque never comes: computed after input_timeout with torque 0
    h.send_state(s1['ns'], s1['theta'], s1['theta_dot'])
    out.append(h.outputs(s1['ns']))
    # sample 2: its torque never comes either; once the node holds state 2, torque 3 shows
    # that torque 2 is lost (unless the timeout passed first): computed with torque 0, the
    # newest older one received
    h.send_state(s2['ns'], s2['theta'], s2['theta_dot'])
    h.wait_diag(lambda d: rg.count(d, 'inputs_pending') == 1 or rg.count(d, 'samples') == 3,
                'state 2 taken by the node')
    h.send_torque(s3['ns'], s3['tau_base'])
    out.append(h.outputs(s2['ns']))
    h.send_state(s3['ns'], s3['theta'], s3['theta_dot'])
    out.append(h.outputs(s3['ns']))
    lib_in = [s0, {**s1, 'tau_base': s0['tau_base'], 'torque_missing': True},
              {**s2, 'tau_base': s0['tau_base'], 'torque_missing': True}, s3]
    check_outputs(out, [s0, s1, s2, s3], library_outputs(lib, lib_in))
    d = h.wait_diag(lambda d: rg.count(d, 'samples') == 4, 'diagnostics samples = 4')
    assert rg.count(d, 'torque_missing') == 2
    assert rg.count(d, 'inputs_timeout') >= 1
    assert rg.count(d, 'inputs_timeout') + rg.count(d, 'inputs_superseded') == 2
    assert d['_level'] == 1                       # WARN
    assert 'external_torque' in d['last_error'] and 'fallback' in d['last_error']
    assert 'fallback used' in h.proc.log_text()
    assert h.proc.alive()


# ---------------------------------------------------------------------------- hold, bad input
def test_hold_then_bad_references_and_states(ros_graph, params):
    h = ControllerHarness(ros_graph, EXACT_LAW_PARAMS)
    lib = mirror(params, EXACT_LAW_PARAMS)
    # 1. no reference yet: it holds the first state's orientation
    first = samples_range(0, 10)
    hold = first[0]['theta']
    out = h.run(first)
    exp = library_outputs(lib, first)
    check_outputs(out, first, exp)
    assert all(r.holding for r in exp)
    np.testing.assert_array_equal(vec(out[0][1]), np.zeros(3))
    for (cmd, err, res), s in zip(out, first):
        assert_close(vec(err), hold - s['theta'], 'error while holding')

    # 2. a valid reference, received after state 9: it starts at state 9's stamp from the hold
    ref = h.send_reference([(TARGET, 2.0)])
    d = h.wait_diag(lambda d: rg.count(d, 'references_accepted') == 1, 'reference accepted')
    assert d['reference_active'] == 'True'
    lib.set_reference(*ref)
    seq = samples_range(10, 20)
    check_outputs(h.run(seq), seq, library_outputs(lib, seq))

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
    check_outputs(h.run(seq2), seq2, library_outputs(lib, seq2))

    # 5. a state with NaN (position or velocity), wrong names or a stamp that does not
    #    increase gets no command; nor does a NaN torque count. Each is sent once the
    #    previous one is consumed (seen in the rejected count)
    bad_ns = []
    theta, theta_dot = state_at(30)
    for k, (th, thd, names, stamp) in enumerate([
            (np.array([np.nan, 0.0, 0.0]), theta_dot, contract.JOINT_NAMES, 30),
            (theta, np.array([0.0, np.inf, 0.0]), contract.JOINT_NAMES, 31),
            (theta, theta_dot, ('theta_x', 'theta_y', 'theta_w'), 32),
            (theta, theta_dot, contract.JOINT_NAMES, 29)]):
        ns = T0_NS + stamp * DT_NS
        h.send_state(ns, th, thd, names)
        if stamp != 29:
            bad_ns.append(ns)
        d = h.wait_diag(lambda d, n=k + 1: rg.count(d, 'rejected_states') >= n,
                        f'rejected_states = {k + 1}')
        # the first diagnostics after a rejection report it (WARN for that period)
        assert d['_level'] == 1, d
    h.send_torque(T0_NS + 33 * DT_NS, [np.nan, 0.0, 0.0])
    h.wait_diag(lambda d: rg.count(d, 'rejected_torques') == 1, 'rejected_torques = 1')
    good = samples_range(33, 36)
    out = h.run(good)
    for ns in bad_ns:
        assert ns not in h.cmds.by_stamp and ns not in h.errs.by_stamp
    # the rejected states left no trace: sample 33 follows sample 29 (dt = 4 ms for e_ddot)
    check_outputs(out, good, library_outputs(lib, good))
    d = h.wait_diag(lambda d: rg.count(d, 'samples') >= 33, 'diagnostics samples = 33')
    assert rg.count(d, 'rejected_states') == 4
    assert rg.count(d, 'samples') == 33 and rg.count(d, 'torque_missing') == 0
    assert len(h.cmds.msgs) == 33 and not h.cmds.duplicates
    assert h.proc.alive()

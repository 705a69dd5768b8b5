"""plant node, alone in its own domain: the test plays the controller.

Lockstep: the plant publishes sample k (/clock, external_torque, actuator_states,
sim/true_state, all stamped k / rate_hz) and advances only once the command answering sample k
arrives. The test answers each sample once it has it (so one command is in flight at a time:
the plant's command subscription keeps only the newest) and checks the motion against the
rigid-body dynamics of shoulder_kinematics integrated here (RK4 with the plant's substeps, and
a finer RK4 as an independent check).
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import rosgraph_helpers as rg  # noqa: E402
from rosgraph_helpers import ros_graph  # noqa: E402,F401  (pytest fixture)

from shoulder_description import load_parameters  # noqa: E402
from shoulder_kinematics import contract  # noqa: E402
from shoulder_kinematics import ros_interface as ri  # noqa: E402
from shoulder_kinematics.dynamics import ShoulderDynamics  # noqa: E402
from shoulder_sim.plant import hold_force  # noqa: E402

pytestmark = pytest.mark.integration

STATUS = '/shoulder/plant'
THETA0 = [0.05, -0.04, 0.03]   # off the upright equilibrium (theta = 0): it falls under gravity
DT = 1e-3
DT_NS = 1_000_000
LOCKSTEP = {'mode': 'lockstep', 'autostart': True, 'actuator_dynamics': False,
            'sensor_noise': False, 'initial_theta': THETA0,
            # generous: on a loaded machine no sample may time out in the dynamics tests
            'command_timeout': 10.0}


@pytest.fixture(scope='module')
def params():
    return load_parameters()


@pytest.fixture(scope='module')
def dyn(params):
    return ShoulderDynamics(params)


def rk4(dyn, theta0, forces_per_step, dt: float = DT, substeps: int = 2):
    """theta, theta_dot after each step (index 0: the start) of theta_ddot =
    forward_dynamics(theta, theta_dot, tau = (dl/dtheta)^T F), F held over each step."""
    kin = dyn.kinematics
    th, thd = np.array(theta0, float), np.zeros(3)
    out_th, out_thd = [th], [thd]
    h = dt / substeps
    for force in forces_per_step:
        force = np.asarray(force, float)

        def f(th, thd):
            return thd, dyn.forward_dynamics(th, thd, kin.jacobian_theta(th).T @ force)
        for _ in range(substeps):
            k1 = f(th, thd)
            k2 = f(th + 0.5 * h * k1[0], thd + 0.5 * h * k1[1])
            k3 = f(th + 0.5 * h * k2[0], thd + 0.5 * h * k2[1])
            k4 = f(th + h * k3[0], thd + h * k3[1])
            th = th + (h / 6.0) * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            thd = thd + (h / 6.0) * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        out_th.append(th)
        out_thd.append(thd)
    return np.array(out_th), np.array(out_thd)


class PlantHarness:
    def __init__(self, graph: rg.RosGraph, params: dict):
        from geometry_msgs.msg import WrenchStamped
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState
        self.graph = graph
        self.proc = graph.start('shoulder_sim', 'plant', params)
        node = graph.init_ros()
        self.qos = rg.test_qos()
        self.states = rg.Collector(graph, JointState, contract.ACTUATOR_STATES, self.qos)
        self.true = rg.Collector(graph, JointState, contract.TRUE_STATE, self.qos)
        self.torque = rg.Collector(graph, WrenchStamped, contract.EXTERNAL_TORQUE, self.qos)
        self.clock = rg.Collector(graph, Clock, contract.CLOCK, self.qos, stamp_attr='clock')
        self.diag = rg.DiagnosticsWatcher(graph)          # last: the discovery handshake
        d = rg.wait_for_diagnostics(graph, self.diag, STATUS)
        assert d['started'] == 'False'      # autostart waits for a command publisher
        self.pub = None
        self.sent: dict[int, tuple] = {}    # stamp ns -> (names, effort) answered

    def connect(self):
        """Create the command publisher: with autostart the plant starts once it sees it."""
        from sensor_msgs.msg import JointState
        self.pub = self.graph.node.create_publisher(JointState, contract.ACTUATOR_COMMANDS, self.qos)
        self.graph.wait_for_subscribers(self.pub)

    def command(self, ns: int, effort, names=contract.ACTUATOR_NAMES):
        from sensor_msgs.msg import JointState
        m = JointState()
        m.header.stamp = rg.make_stamp(ns)
        m.name = list(names)
        m.effort = [float(x) for x in effort]
        self.pub.publish(m)
        self.sent[ns] = (tuple(names), tuple(m.effort))

    def sample(self, k: int, timeout: float = rg.MESSAGE_TIMEOUT):
        """(actuator_states, true_state) of sample k."""
        ns = k * DT_NS
        return (self.states.wait_for_stamp(ns, timeout), self.true.wait_for_stamp(ns, timeout))

    def lockstep(self, n: int, answer):
        """Answer samples 0..n-1 (answer(k) -> (effort, names)); returns the true states 0..n."""
        for k in range(n):
            self.sample(k)
            effort, names = answer(k)
            self.command(k * DT_NS, effort, names)
        self.sample(n)
        return [self.true.by_stamp[k * DT_NS] for k in range(n + 1)]


def zero(_k):
    return [0.0] * 4, contract.ACTUATOR_NAMES


def true_arrays(msgs):
    return (np.array([m.position for m in msgs]), np.array([m.velocity for m in msgs]))


def check_stamps(h: PlantHarness, n: int):
    """Samples 0..n: every stream has exactly the stamps k * 1 ms, /clock too."""
    want = [k * DT_NS for k in range(n + 1)]
    for name, c in (('actuator_states', h.states), ('sim/true_state', h.true),
                    ('external_torque', h.torque), ('/clock', h.clock)):
        c.wait_for_stamp(n * DT_NS)        # topics have no delivery order between them
        have = sorted(c.by_stamp)[:n + 1]
        assert have == want, f'{name}: stamps {have[:5]}... are not k * 1 ms'
        assert not c.duplicates, f'{name}: stamps published twice: {c.duplicates[:5]}'


# ---------------------------------------------------------------------------- lockstep
def test_lockstep_zero_force_follows_the_dynamics(ros_graph, params, dyn):
    h = PlantHarness(ros_graph, LOCKSTEP)
    h.connect()
    n = 300
    msgs = h.lockstep(n, zero)
    th, thd = true_arrays(msgs)
    check_stamps(h, n)
    # the model: same scheme as the plant (RK4, 2 substeps per 1 ms period, force held)
    ref_th, ref_thd = rk4(dyn, THETA0, [np.zeros(4)] * n)
    np.testing.assert_allclose(th[0], THETA0, rtol=0, atol=0)
    np.testing.assert_allclose(th, ref_th, rtol=0, atol=1e-12)
    np.testing.assert_allclose(thd, ref_thd, rtol=0, atol=1e-10)
    assert np.abs(th[-1] - th[0]).max() > 0.05       # it really fell
    # independent of the scheme: the true solution (RK4 at 1/16 of the step). RK4's global
    # error is C h^4, so err(h) ~= 16/15 |theta(h) - theta(h/2)|; allow twice that.
    half_th, _ = rk4(dyn, THETA0, [np.zeros(4)] * n, substeps=4)
    fine_th, _ = rk4(dyn, THETA0, [np.zeros(4)] * n, substeps=32)
    tol = 2.0 * 16.0 / 15.0 * np.abs(ref_th - half_th).max() + 1e-12
    assert tol < 1e-6
    np.testing.assert_allclose(th, fine_th, rtol=0, atol=tol)
    # the sensors (noise off): LVDT lengths of the true orientation; forces = the command
    kin = dyn.kinematics
    for k in range(n + 1):
        s = h.states.by_stamp[k * DT_NS]
        assert list(s.name) == list(contract.ACTUATOR_NAMES)
        np.testing.assert_allclose(s.position, kin.lengths(th[k]), rtol=0, atol=1e-15)
        expected_f = hold_force(params, THETA0) if k == 0 else np.zeros(4)
        np.testing.assert_allclose(s.effort, expected_f, rtol=1e-12, atol=1e-9)
        t = h.true.by_stamp[k * DT_NS]
        assert list(t.name) == list(contract.JOINT_NAMES) and t.header.frame_id == contract.BASE_FRAME
        w = h.torque.by_stamp[k * DT_NS].wrench.torque
        assert (w.x, w.y, w.z) == (0.0, 0.0, 0.0)
    d = h.diag.wait_for(STATUS, lambda d: rg.count(d, 'commands') >= n,
                        what=f'plant diagnostics commands = {n}')
    assert rg.count(d, 'late') == 0 and rg.count(d, 'rejected') == 0
    assert rg.count(d, 'end_stop_steps') == 0 and rg.count(d, 'saturated_steps') == 0
    assert rg.count(d, 'steps') >= n and d['mode'] == 'lockstep' and d['started'] == 'True'
    assert h.proc.alive()


def test_lockstep_watchdog_steps_without_commands(ros_graph):
    h = PlantHarness(ros_graph, dict(LOCKSTEP, command_timeout=0.2))
    h.connect()
    n = 20
    # answer whatever sample is newest (if the watchdog stepped meanwhile, it moved on)
    k = 0
    while k < n:
        newest = max(h.true.by_stamp) // DT_NS if h.true.by_stamp else None
        if newest is None or newest < k:
            ros_graph.spin_once(0.02)
            ros_graph.check_children()
            continue
        h.command(newest * DT_NS, [0.0] * 4)
        k = newest + 1
        h.sample(k)
    # stop answering: the plant steps anyway after command_timeout, and counts it as late
    more = 3
    h.sample(n + more, timeout=rg.MESSAGE_TIMEOUT + more * 0.2)
    d = h.diag.wait_for(STATUS, lambda d: rg.count(d, 'late') >= more,
                        what=f'plant diagnostics late >= {more}')
    assert d['_level'] == 1                      # WARN: late steps
    check_stamps(h, n + more)                    # still exactly 1 ms per sample
    # and lockstep resumes as soon as the newest sample is answered
    newest = max(h.true.by_stamp) // DT_NS
    h.command(newest * DT_NS, [0.0] * 4)
    h.sample(newest + 1)
    assert h.proc.alive()


def test_lockstep_bad_commands_are_rejected_and_hold_zero_force(ros_graph, params, dyn):
    h = PlantHarness(ros_graph, LOCKSTEP)
    h.connect()
    valid = np.array([40.0, -25.0, 35.0, -20.0])
    nan = valid.copy()
    nan[1] = float('nan')
    pattern = [
        ('valid', valid, contract.ACTUATOR_NAMES),
        ('NaN effort', nan, contract.ACTUATOR_NAMES),
        ('valid', valid, contract.ACTUATOR_NAMES),
        ('3 entries', valid[:3], contract.ACTUATOR_NAMES[:3]),
        ('valid', valid, contract.ACTUATOR_NAMES),
        ('unknown names', valid, ('actuator_1', 'actuator_2', 'actuator_3', 'actuator_7')),
        ('inf effort', [np.inf, 0.0, 0.0, 0.0], contract.ACTUATOR_NAMES),
    ]
    n = 140

    def answer(k):
        _, effort, names = pattern[k % len(pattern)]
        return effort, names
    msgs = h.lockstep(n, answer)
    check_stamps(h, n)
    th, thd = true_arrays(msgs)
    # a rejected command still answers its sample; the plant then holds zero force
    applied = [valid if pattern[k % len(pattern)][0] == 'valid' else np.zeros(4)
               for k in range(n)]
    ref_th, ref_thd = rk4(dyn, THETA0, applied)
    np.testing.assert_allclose(th, ref_th, rtol=0, atol=1e-12)
    np.testing.assert_allclose(thd, ref_thd, rtol=0, atol=1e-10)
    # the check discriminates: pure zero force, or holding the last valid command instead of
    # zero, would give a visibly different motion
    zero_th, _ = rk4(dyn, THETA0, [np.zeros(4)] * n)
    last_valid_th, _ = rk4(dyn, THETA0, [valid] * n)
    assert np.abs(ref_th - zero_th).max() > 1e-5
    assert np.abs(ref_th - last_valid_th).max() > 1e-5
    # measured forces: the applied ones (actuator dynamics off)
    for k in range(1, n + 1):
        np.testing.assert_allclose(h.states.by_stamp[k * DT_NS].effort, applied[k - 1],
                                   rtol=0, atol=0)
    n_bad = sum(1 for k in range(n) if pattern[k % len(pattern)][0] != 'valid')
    d = h.diag.wait_for(STATUS, lambda d: rg.count(d, 'rejected') >= n_bad
                        and rg.count(d, 'commands') >= n - n_bad,
                        what=f'plant diagnostics rejected = {n_bad}')
    assert rg.count(d, 'rejected') == n_bad
    assert rg.count(d, 'commands') == n - n_bad
    assert rg.count(d, 'late') == 0 and rg.count(d, 'end_stop_steps') == 0
    assert 'rejected' in d['last_error']
    assert h.proc.alive()


# ---------------------------------------------------------------------------- realtime
def test_realtime_runs_without_commands_and_counts_them(ros_graph):
    rate = 200.0
    h = PlantHarness(ros_graph, {'mode': 'realtime', 'rate_hz': rate, 'autostart': True,
                                 'sensor_noise': False})
    h.connect()                          # autostart: a matched command publisher starts it
    period_ns = 5_000_000
    n = 30
    h.true.wait_for_count(n + 1, timeout=rg.STARTUP_TIMEOUT)      # no command sent
    stamps = sorted(h.true.by_stamp)
    assert stamps[:n + 1] == [k * period_ns for k in range(n + 1)]
    assert not h.sent
    # now answer the newest sample a few times (zero force), paced by the samples
    sent = 0
    last_answered = None
    while sent < 10:
        newest = max(h.true.by_stamp)
        if newest != last_answered:
            h.command(newest, [0.0] * 4)
            last_answered = newest
            sent += 1
        ros_graph.spin_once(0.02)
        ros_graph.check_children()
    # commands are counted (the subscription keeps only the newest, so a burst may coalesce)
    d = h.diag.wait_for(STATUS, lambda d: rg.count(d, 'commands') >= 1,
                        what='plant diagnostics commands >= 1')
    assert rg.count(d, 'commands') <= sent
    # a command answering a sample far in the past counts as stale
    h.command(0, [0.0] * 4)
    d = h.diag.wait_for(STATUS, lambda d: rg.count(d, 'stale') >= 1,
                        what='plant diagnostics stale >= 1')
    assert d['mode'] == 'realtime' and d['started'] == 'True'
    # still running
    k_now = max(h.true.by_stamp) // period_ns
    h.true.wait_for_stamp((k_now + 10) * period_ns, timeout=rg.MESSAGE_TIMEOUT)
    assert rg.count(d, 'late') == 0
    assert h.proc.alive()

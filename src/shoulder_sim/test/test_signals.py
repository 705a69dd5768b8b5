"""SIGTERM handling of the three loop nodes (plant, fk_estimator, impedance_controller).

Each node is started from its installed executable in an isolated domain and sent SIGTERM
(to its pid, as a process manager does), once idle and once while the test keeps it busy
with its loop input. The time to exit and the exit code are recorded (record_property
'sigterm_exit_s' / 'sigterm_exit_code', and printed). A node that exits with a non-zero code
is reported as a warning. A node that does not exit within 10 s is a finding (warning); the
test then asserts the escalation path instead: shoulder_sim.bringup.stop_all (SIGINT, then
SIGTERM, then SIGKILL) must still remove it. That path is also tested deterministically on
a stopped (SIGSTOP) node, which cannot react to SIGINT or SIGTERM.
"""
from __future__ import annotations

import os
import signal
import sys
import time
import warnings
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import rosgraph_helpers as rg  # noqa: E402
from rosgraph_helpers import ros_graph  # noqa: E402,F401  (pytest fixture)

from shoulder_kinematics import contract  # noqa: E402
from shoulder_kinematics import ros_interface as ri  # noqa: E402
from shoulder_sim.bringup import Child, stop_all  # noqa: E402

pytestmark = pytest.mark.integration

SIGTERM_TIMEOUT = 10.0
BUSY_OUTPUTS = 50           # answers seen before the signal: the node is really busy
NODES = {
    'plant': ('shoulder_sim', 'plant', {'mode': 'lockstep', 'autostart': True,
                                        'actuator_dynamics': False, 'command_timeout': 5.0}),
    'fk_estimator': ('shoulder_kinematics', 'fk_estimator', {}),
    'impedance_controller': ('shoulder_impedance', 'impedance_controller', {}),
}


class Driver:
    """Keeps one node busy with its loop input; out counts its answers."""

    def __init__(self, graph: rg.RosGraph, name: str):
        from sensor_msgs.msg import JointState
        self.graph, self.name = graph, name
        qos = rg.test_qos()
        node = graph.node
        self.k = 0
        if name == 'plant':
            self.sub = rg.Collector(graph, JointState, contract.ACTUATOR_STATES, qos)
            self.pub = node.create_publisher(JointState, contract.ACTUATOR_COMMANDS, qos)
        elif name == 'fk_estimator':
            from shoulder_description import load_parameters
            from shoulder_kinematics.kinematics import ShoulderKinematics
            self.lengths = ShoulderKinematics(load_parameters()).lengths([0.1, -0.05, 0.02])
            self.sub = rg.Collector(graph, JointState, contract.PLATFORM_STATE, qos)
            self.pub = node.create_publisher(JointState, contract.ACTUATOR_STATES, qos)
        else:
            self.sub = rg.Collector(graph, JointState, contract.ACTUATOR_COMMANDS, qos)
            self.pub = node.create_publisher(JointState, contract.PLATFORM_STATE, qos)
        self.answered = None

    @property
    def out(self) -> int:
        return len(self.sub.msgs)

    def ready(self) -> bool:
        return self.pub.get_subscription_count() > 0 and self.sub.sub.get_publisher_count() > 0

    def drive(self):
        from sensor_msgs.msg import JointState
        if not self.ready():
            return
        m = JointState()
        if self.name == 'plant':             # answer the newest sample (lockstep)
            if not self.sub.by_stamp:
                return
            newest = max(self.sub.by_stamp)
            if newest == self.answered:
                return
            self.answered = newest
            m.header.stamp = rg.make_stamp(newest)
            m.name = list(contract.ACTUATOR_NAMES)
            m.effort = [0.0] * 4
        else:
            self.k += 1
            m.header.stamp = rg.make_stamp(1_000_000_000 + self.k * 1_000_000)
            if self.name == 'fk_estimator':
                m.name = list(contract.ACTUATOR_NAMES)
                m.position = [float(x) for x in self.lengths]
            else:
                m.name = list(contract.JOINT_NAMES)
                m.position = [0.05, -0.02, 0.01]
                m.velocity = [0.0, 0.0, 0.0]
        self.pub.publish(m)


def start_node(graph: rg.RosGraph, name: str):
    package, exe, params = NODES[name]
    child = graph.start(package, exe, params)
    graph.init_ros()
    graph.wait_for_node(name)
    # constructed: its startup line is in the log (the graph entry can come first)
    graph.spin_until(lambda: f'[shoulder.{name}]: ' in child.log_text(), rg.STARTUP_TIMEOUT,
                     f'the startup log line of {name}')
    return child


def sigterm(graph: rg.RosGraph, child: rg.NodeProcess, name: str, record_property,
            driver: Driver | None = None):
    """SIGTERM the node (its pid); keep driving it until it exits or 10 s pass."""
    t0 = time.monotonic()
    os.kill(child.pid, signal.SIGTERM)
    while child.alive() and time.monotonic() - t0 < SIGTERM_TIMEOUT:
        if driver is not None:
            driver.drive()
        graph.spin_once(0.005)
    elapsed = time.monotonic() - t0
    rc = child.returncode
    if rc is not None:
        record_property('sigterm_exit_s', round(elapsed, 3))
        record_property('sigterm_exit_code', rc)
        print(f'{name}: exited {elapsed:.3f} s after SIGTERM, exit code {rc}')
        if rc != 0:
            warnings.warn(f'FINDING: {name} exited with code {rc} after SIGTERM '
                          f'({"busy" if driver else "idle"}):\n{child.tail(10)}')
        return rc
    # the finding: it ignores SIGTERM. The escalation path must still remove it.
    warnings.warn(f'FINDING: {name} did not exit within {SIGTERM_TIMEOUT:g} s of SIGTERM '
                  f'({"busy" if driver else "idle"}); log:\n{child.tail(10)}')
    print(f'{name}: still running {SIGTERM_TIMEOUT:g} s after SIGTERM: escalating')
    record_property('sigterm_exit_s', None)
    assert_escalation_removes(child, name)
    return None


def assert_escalation_removes(child: rg.NodeProcess, name: str):
    messages: list[str] = []
    c = Child(name, child.argv, str(child.log_path), proc=child.proc)
    t0 = time.monotonic()
    stop_all([c], log=messages.append)
    assert not c.alive(), f'{name} survived stop_all'
    assert child.returncode is not None
    print(f'{name}: removed by stop_all after {time.monotonic() - t0:.1f} s '
          f'(exit code {child.returncode}); {messages}')
    return messages


@pytest.mark.parametrize('name', list(NODES))
def test_sigterm_idle(ros_graph, name, record_property):
    child = start_node(ros_graph, name)
    sigterm(ros_graph, child, name, record_property)
    assert not child.alive()


@pytest.mark.parametrize('name', list(NODES))
def test_sigterm_while_busy(ros_graph, name, record_property):
    child = start_node(ros_graph, name)
    drv = Driver(ros_graph, name)
    ros_graph.spin_until(lambda: drv.ready(), rg.STARTUP_TIMEOUT, f'{name} connected')

    def busy():
        drv.drive()
        return drv.out >= BUSY_OUTPUTS
    ros_graph.spin_until(busy, rg.STARTUP_TIMEOUT, f'{BUSY_OUTPUTS} answers from {name}')
    sigterm(ros_graph, child, name, record_property, driver=drv)
    assert not child.alive()


def test_stop_all_escalates_to_sigkill(ros_graph):
    """A node that cannot react (stopped) is removed by stop_all's SIGKILL step."""
    child = start_node(ros_graph, 'fk_estimator')
    os.kill(child.pid, signal.SIGSTOP)
    messages = assert_escalation_removes(child, 'fk_estimator')
    assert child.returncode == -signal.SIGKILL
    assert any('SIGINT' in m and 'escalating' in m for m in messages), messages
    assert any('SIGTERM' in m and 'escalating' in m for m in messages), messages

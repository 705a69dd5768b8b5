"""The topic contract shared by every node (the ROS side; the math modules never import this).

Names are relative: every node runs in the namespace /shoulder by default (remap with
``--ros-args -r __ns:=/other``); /clock and /diagnostics are absolute.
"""
from __future__ import annotations

import math

from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)

from shoulder_kinematics.rotation import AXES

ACTUATOR_NAMES = ('actuator_1', 'actuator_2', 'actuator_3', 'actuator_4')
JOINT_NAMES = AXES                       # theta_x, theta_y, theta_z
BASE_FRAME = 'shoulder_base'
DEFAULT_NAMESPACE = '/shoulder'

ACTUATOR_STATES = 'actuator_states'      # sensor_msgs/JointState, plant/driver -> estimator, controller
ACTUATOR_COMMANDS = 'actuator_commands'  # sensor_msgs/JointState, controller -> plant/driver
PLATFORM_STATE = 'platform_state'        # sensor_msgs/JointState, estimator -> controller
PLATFORM_POSE = 'platform_pose'          # geometry_msgs/PoseStamped, estimator -> tools
REFERENCE = 'reference'                  # trajectory_msgs/JointTrajectory, user -> controller
EXTERNAL_TORQUE = 'external_torque'      # geometry_msgs/WrenchStamped, plant/driver -> controller
IMPEDANCE_ERROR = 'impedance_error'      # geometry_msgs/Vector3Stamped, controller -> tools
IMPEDANCE_RESIDUAL = 'impedance_residual'  # geometry_msgs/Vector3Stamped, controller -> tools
TRUE_STATE = 'sim/true_state'            # sensor_msgs/JointState, plant -> tests, tools
CLOCK = '/clock'                         # rosgraph_msgs/Clock, plant
DIAGNOSTICS = '/diagnostics'             # diagnostic_msgs/DiagnosticArray, every node
START_SERVICE = 'sim/start'              # std_srvs/Trigger, plant (lockstep start under bringup)

# Control-loop subscriptions: reliable (the lockstep loop must not lose the one message it
# waits for) and keep only the newest sample: a node that falls behind in realtime mode
# skips to the latest sample instead of working through a backlog of stale ones.
LOOP_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                      depth=1, durability=DurabilityPolicy.VOLATILE)
# Publishers keep more history: a reliable writer drops unacknowledged samples once its
# history is full, so a recorder that falls behind for a moment would lose them.
PUBLISH_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                         depth=1000, durability=DurabilityPolicy.VOLATILE)
# The reference is latched: a controller that starts later still gets the last one.
REFERENCE_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                           depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
DIAGNOSTICS_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                             history=HistoryPolicy.KEEP_LAST, depth=50)


class MessageError(ValueError):
    """A message that breaks the contract; the text says how."""


def stamp_to_sec(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def sec_to_stamp(t: float, stamp_cls):
    ns = int(round(t * 1e9))
    return stamp_cls(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def stamp_to_ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def ordered_values(names, values, expected, what: str):
    """values reordered to `expected` names; MessageError for unknown/missing/non-finite."""
    names = list(names)
    values = list(values)
    if len(names) != len(expected):
        raise MessageError(f'{what}: expected {len(expected)} names {list(expected)}, '
                           f'got {len(names)}: {names}')
    if len(values) != len(names):
        raise MessageError(f'{what}: {len(names)} names but {len(values)} values')
    unknown = [n for n in names if n not in expected]
    if unknown:
        raise MessageError(f'{what}: unknown names {unknown} (expected {list(expected)})')
    if len(set(names)) != len(names):
        raise MessageError(f'{what}: duplicate names {names}')
    out = [0.0] * len(expected)
    for n, v in zip(names, values):
        v = float(v)
        if not math.isfinite(v):
            raise MessageError(f'{what}: {n} = {v} is not finite')
        out[expected.index(n)] = v
    return out


def diagnostic_status(name: str, level: int, message: str, values: dict, hardware_id: str = ''):
    from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
    st = DiagnosticStatus()
    st.level = level if isinstance(level, bytes) else bytes([level])
    st.name = name
    st.message = message
    st.hardware_id = hardware_id
    st.values = [KeyValue(key=str(k), value=str(v)) for k, v in values.items()]
    return st


def float_range(lo: float, hi: float, step: float = 0.0):
    from rcl_interfaces.msg import FloatingPointRange
    return [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=float(step))]


def int_range(lo: int, hi: int, step: int = 1):
    from rcl_interfaces.msg import IntegerRange
    return [IntegerRange(from_value=int(lo), to_value=int(hi), step=int(step))]


def declare(node, name: str, default, description: str, *, float_range_=None, int_range_=None,
            read_only: bool = True, additional: str = ''):
    """Declare a parameter with a description (and range); returns its value."""
    from rcl_interfaces.msg import ParameterDescriptor
    d = ParameterDescriptor(description=description, read_only=read_only,
                            additional_constraints=additional)
    if float_range_ is not None:
        d.floating_point_range = float_range(*float_range_)
    if int_range_ is not None:
        d.integer_range = int_range(*int_range_)
    return node.declare_parameter(name, default, d).value


def fatal(node, why: str) -> SystemExit:
    """Log why a node cannot run; raise the result: run_node exits with code 2."""
    node.get_logger().fatal(why)
    return SystemExit(2)


def load_description(params_file: str):
    from shoulder_description import load_parameters
    return load_parameters(params_file or None)


def run_node(node_factory, argv=None):
    """rclpy boilerplate: init, build the node, spin, shut down cleanly on SIGINT/SIGTERM."""
    import sys

    import signal
    import threading

    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.signals import SignalHandlerOptions
    # Our own SIGINT/SIGTERM handlers only set a flag that the spin loop checks: rclpy's handler
    # only wakes the wait-set executors, and shutting the context down from inside a signal
    # handler can deadlock on the context's lock or pull it away under a running callback.
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()

    def on_signal(signum, _frame):
        stop.set()
    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    node = None
    code = 0
    executor = None
    try:
        node = node_factory()
        kind = declare(node, 'executor', 'events',
                       'rclpy executor: events (rclpy.experimental.EventsExecutor, several times '
                       'less overhead per message) or single_threaded',
                       additional='one of: events, single_threaded')
        if kind == 'events':
            from rclpy.experimental import EventsExecutor
            executor = EventsExecutor()
        elif kind == 'single_threaded':
            from rclpy.executors import SingleThreadedExecutor
            executor = SingleThreadedExecutor()
        else:
            node.get_logger().fatal(f'executor must be events or single_threaded, got {kind!r}')
            raise SystemExit(2)
        executor.add_node(node)
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
    except Exception as exc:  # noqa: BLE001 - a node must say why it stops
        print(f'fatal: {type(exc).__name__}: {exc}', file=sys.stderr, flush=True)
        code = 1
    finally:
        if executor is not None:
            executor.shutdown()
        if node is not None:
            close = getattr(node, 'close', None)
            if close is not None:
                close()
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return code

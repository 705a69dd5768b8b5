"""rclpy helpers shared by the nodes: QoS profiles, parameter declaration, diagnostics, the
spin loop. The contract itself (names, types, QoS as data, message checks) is
`shoulder_kinematics.contract`, which imports no rclpy.
"""
from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from shoulder_kinematics import contract
from shoulder_kinematics.contract import QosSpec


def qos_profile(spec: QosSpec) -> QoSProfile:
    """The rclpy QoSProfile of a contract QosSpec."""
    return QoSProfile(
        reliability=ReliabilityPolicy.RELIABLE if spec.reliable else ReliabilityPolicy.BEST_EFFORT,
        history=HistoryPolicy.KEEP_LAST, depth=spec.depth,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if spec.transient_local
                    else DurabilityPolicy.VOLATILE))


LOOP_QOS = qos_profile(contract.LOOP_QOS)
PUBLISH_QOS = qos_profile(contract.PUBLISH_QOS)
RECORD_QOS = qos_profile(contract.RECORD_QOS)
REFERENCE_QOS = qos_profile(contract.REFERENCE_QOS)
DIAGNOSTICS_QOS = qos_profile(contract.DIAGNOSTICS_QOS)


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

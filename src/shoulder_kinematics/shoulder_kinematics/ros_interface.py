"""rclpy helpers shared by the nodes: QoS profiles, parameter declaration, diagnostics, the
spin loop (run_node: the default namespace, --help, signals, exit codes). The contract itself
(names, types, QoS as data, message checks) is `shoulder_kinematics.contract`, which imports
no rclpy.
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
REFERENCE_STATUS_QOS = qos_profile(contract.REFERENCE_STATUS_QOS)


def heartbeat_timer(node, callback, period: float = contract.HEARTBEAT_PERIOD):
    """A steady-clock timer for the node's /diagnostics (its heartbeat): it keeps beating
    when ROS time stands still (use_sim_time with a paused or dead plant)."""
    from rclpy.clock import Clock, ClockType
    return node.create_timer(period, callback, clock=Clock(clock_type=ClockType.STEADY_TIME))


def diagnostic_status(name: str, level: int, message: str, values: dict, hardware_id: str = ''):
    from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
    st = DiagnosticStatus()
    st.level = level if isinstance(level, bytes) else bytes([level])
    st.name = name
    st.message = message
    st.hardware_id = hardware_id
    st.values = [KeyValue(key=str(k), value=str(v)) for k, v in values.items()]
    return st


MATCHED_KEY = 'matched'          # the /diagnostics value of endpoint_matches
_UNREPORTED = ('/rosout', '/parameter_events', '/diagnostics')


def endpoint_matches(node) -> str:
    """The node's data endpoints with what DDS has matched to each, for its /diagnostics:
    'pub:<topic>=<matched subscriptions>;sub:<topic>=<matched publishers>;...'. The graph
    (count_publishers, count_subscribers) can list an endpoint before the endpoints are
    matched, and a sample published in between is lost (volatile QoS): bringup starts the
    simulation only once these counts are complete (shoulder_sim.bringup)."""
    items = [f'pub:{p.topic_name}={p.get_subscription_count()}' for p in node.publishers
             if p.topic_name not in _UNREPORTED]
    items += [f'sub:{s.topic_name}={s.get_publisher_count()}' for s in node.subscriptions
              if s.topic_name not in _UNREPORTED]
    return ';'.join(sorted(items))


def parse_endpoint_matches(text: str) -> list[tuple[str, str, int]]:
    """(kind 'pub' | 'sub', topic, matched count) of an endpoint_matches value."""
    out = []
    for item in filter(None, text.split(';')):
        kind, _, rest = item.partition(':')
        topic, _, count = rest.rpartition('=')
        if kind not in ('pub', 'sub') or not topic or not count.isdigit():
            raise ValueError(f'not an endpoint_matches item: {item!r}')
        out.append((kind, topic, int(count)))
    return out


def float_range(lo: float, hi: float, step: float = 0.0):
    from rcl_interfaces.msg import FloatingPointRange
    return [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=float(step))]


def int_range(lo: int, hi: int, step: int = 1):
    from rcl_interfaces.msg import IntegerRange
    return [IntegerRange(from_value=int(lo), to_value=int(hi), step=int(step))]


def declare(node, name: str, default, description: str, *, float_range_=None, int_range_=None,
            read_only: bool = True, additional: str = '', dynamic_typing: bool = False):
    """Declare a parameter with a description (and range); returns its value.
    dynamic_typing: any type is accepted (the node checks the value itself)."""
    from rcl_interfaces.msg import ParameterDescriptor
    d = ParameterDescriptor(description=description, read_only=read_only,
                            additional_constraints=additional, dynamic_typing=dynamic_typing)
    if float_range_ is not None:
        d.floating_point_range = float_range(*float_range_)
    if int_range_ is not None:
        d.integer_range = int_range(*int_range_)
    return node.declare_parameter(name, default, d).value


class Throttled:
    """At most one log line per call site and `period` seconds, with the count left out.

    rclpy's `throttle_duration_sec` throttles only after it has identified the caller with
    `inspect` (a file-system lookup per call, about 0.1 ms): on a 1 kHz path that fails every
    sample, the throttled call itself overloads the loop. This checks the call site's clock
    first (sys._getframe, no file access) and calls the logger only when a line is due.
    One method per severity: rclpy refuses to change the severity of one call site.
    """

    def __init__(self, node, period: float = 1.0):
        import time
        self._logger = node.get_logger()
        self._period = float(period)
        self._clock = time.monotonic
        self._sites: dict = {}

    def _due(self, text: str):
        import sys
        f = sys._getframe(2)
        key = (f.f_code, f.f_lineno)
        now = self._clock()
        last, left_out = self._sites.get(key, (None, 0))
        if last is not None and now - last < self._period:
            self._sites[key] = (last, left_out + 1)
            return None
        self._sites[key] = (now, 0)
        if left_out:
            return f'{text} ({left_out} more like it in the last {now - last:.1f} s)'
        return text

    def info(self, text: str) -> None:
        line = self._due(text)
        if line is not None:
            self._logger.info(line)

    def warn(self, text: str) -> None:
        line = self._due(text)
        if line is not None:
            self._logger.warn(line)

    def error(self, text: str) -> None:
        line = self._due(text)
        if line is not None:
            self._logger.error(line)


def fatal(node, why: str) -> SystemExit:
    """Log why a node cannot run; raise the result: run_node exits with code 2."""
    node.get_logger().fatal(why)
    return SystemExit(2)


def load_description(params_file: str):
    from shoulder_description import load_parameters
    return load_parameters(params_file or None)


HELP_FLAGS = ('-h', '--help')
EXECUTOR_DESCRIPTION = ('rclpy executor: events (rclpy.experimental.EventsExecutor, several times '
                        'less overhead per message) or single_threaded')


def ros_arguments(argv) -> list[str]:
    """argv for rclpy.init: the user's arguments, then the default namespace.

    `--ros-args -r __ns:=DEFAULT_NAMESPACE` is appended at the end: rcl applies the first
    matching remap rule (rcl/src/rcl/remap.c, rcl_remap_first_match), so a user's own
    `-r __ns:=/other` (or `-r node:__ns:=/other`) comes earlier and wins, and a node started
    with no arguments, as `ros2 run` does, lives under the documented namespace.
    """
    return [*argv, '--ros-args', '-r', f'__ns:={contract.DEFAULT_NAMESPACE}']


def wants_help(argv) -> bool:
    """-h or --help among the program arguments (before any --ros-args)."""
    args = list(argv[1:])
    if '--ros-args' in args:
        args = args[:args.index('--ros-args')]
    return any(a in HELP_FLAGS for a in args)


def _literal(node, names=None) -> str:
    """A parameter default from the source: its value (a literal, a module-level name or
    list/tuple of one), else its source text."""
    import ast
    try:
        return repr(ast.literal_eval(node))
    except (ValueError, TypeError, SyntaxError, MemoryError, RecursionError):
        pass
    names = names or {}
    if isinstance(node, ast.Name) and node.id in names:
        return repr(names[node.id])
    if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
            and node.func.id in ('list', 'tuple') and len(node.args) == 1
            and isinstance(node.args[0], ast.Name) and node.args[0].id in names):
        return repr(list(names[node.args[0].id]))
    return ast.unparse(node)


def _text(node) -> str:
    import ast
    try:
        value = ast.literal_eval(node)
        return value if isinstance(value, str) else repr(value)
    except (ValueError, TypeError, SyntaxError, MemoryError, RecursionError):
        return ast.unparse(node)


def declared_parameters(source: str, names=None) -> list[tuple[str, str, str]]:
    """(name, default, description) of the parameters a node module declares, read from its
    source (no rclpy, no DDS): calls `declare(node, 'name', default, 'description', ...)`
    (also as `ri.declare` or an alias `d = ri.declare`) and
    `declare_parameter('name', default, ParameterDescriptor(description=...))`. A default that
    is not a literal nor in `names` (e.g. the module's globals) is shown as its source text."""
    import ast
    tree = ast.parse(source)
    aliases = {'declare'}
    for n in ast.walk(tree):     # d = ri.declare
        if (isinstance(n, ast.Assign) and len(n.targets) == 1
                and isinstance(n.targets[0], ast.Name)
                and isinstance(n.value, (ast.Attribute, ast.Name))
                and getattr(n.value, 'attr', getattr(n.value, 'id', None)) == 'declare'):
            aliases.add(n.targets[0].id)
    out = []
    for n in ast.walk(tree):
        if not isinstance(n, ast.Call):
            continue
        f = n.func
        fname = f.attr if isinstance(f, ast.Attribute) else getattr(f, 'id', None)
        if fname in aliases and fname != 'declare_parameter' and len(n.args) >= 3:
            name, default = n.args[1], n.args[2]
            desc = n.args[3] if len(n.args) > 3 else next(
                (k.value for k in n.keywords if k.arg == 'description'), None)
        elif fname == 'declare_parameter' and len(n.args) >= 1:
            name = n.args[0]
            default = n.args[1] if len(n.args) > 1 else None
            desc = None
            if len(n.args) > 2 and isinstance(n.args[2], ast.Call):
                desc = next((k.value for k in n.args[2].keywords if k.arg == 'description'),
                            None)
        else:
            continue
        if not (isinstance(name, ast.Constant) and isinstance(name.value, str)):
            continue
        out.append(((n.lineno, n.col_offset), name.value,
                    _literal(default, names) if default is not None else '(none)',
                    _text(desc) if desc is not None else ''))
    return [entry[1:] for entry in sorted(out)]      # in source order


def node_help(node_factory, prog: str) -> str:
    """The --help text of a node executable: its module docstring, the parameters it declares
    (with defaults and descriptions, read from the source), the executor parameter and how to
    pass ROS arguments. Starts neither rclpy nor DDS."""
    import inspect
    import os
    import textwrap
    module = inspect.getmodule(node_factory)
    prog = os.path.basename(prog or getattr(module, '__name__', 'node'))
    doc = inspect.getdoc(module) or ''
    # the node's module, and the modules of the stack's base classes it derives from (the
    # hardware side declares most of its parameters in shoulder_sim.hardware_interface)
    modules = [module]
    if inspect.isclass(node_factory):
        for cls in inspect.getmro(node_factory)[1:]:
            m = inspect.getmodule(cls)
            if m is not None and m.__name__.startswith('shoulder_') and m not in modules:
                modules.append(m)
    params, seen = [], set()
    for m in modules:
        try:
            found = declared_parameters(inspect.getsource(m), vars(m))
        except (OSError, TypeError, SyntaxError):
            found = []
        for entry in found:
            if entry[0] not in seen:
                seen.add(entry[0])
                params.append(entry)
    params.append(('executor', "'events'", EXECUTOR_DESCRIPTION))
    params += list(SCHEDULING_PARAMETERS)
    lines = [f'usage: {prog} [-h] [--ros-args [-r __ns:=/NAMESPACE] [-p NAME:=VALUE ...] '
             f'[--params-file FILE] ...]', '', doc, '', 'parameters (set at start with -p NAME:=VALUE or '
             '--params-file FILE; read from the source):']
    for name, default, desc in params:
        lines.append(f'  {name} (default: {default})')
        if desc:
            lines += textwrap.wrap(desc, width=92, initial_indent='      ',
                                   subsequent_indent='      ')
    lines += ['', 'ROS arguments:']
    lines += textwrap.wrap(
        f'the node runs in the namespace {contract.DEFAULT_NAMESPACE} (topics '
        f'{contract.DEFAULT_NAMESPACE}/...) unless remapped with --ros-args -r __ns:=/other. '
        'ROS_DOMAIN_ID and ROS_AUTOMATIC_DISCOVERY_RANGE select the DDS domain and the '
        'discovery range. On a running node: ros2 param describe <node> <parameter>.',
        width=92, initial_indent='  ', subsequent_indent='  ')
    return '\n'.join(lines)


# ---------------------------------------------------------------------------- start-up checks
def ros_argument_sources(argv) -> tuple[list[str], list[tuple[str, str]]]:
    """(params files, [(node prefix or '', name)] of -p/--param) among argv's --ros-args."""
    files, params = [], []
    inside = False
    args = list(argv)
    i = 0
    while i < len(args):
        a = args[i]
        if a == '--ros-args':
            inside = True
        elif a == '--':
            inside = False
        elif inside and a == '--params-file' and i + 1 < len(args):
            files.append(args[i + 1])
            i += 1
        elif inside and a in ('-p', '--param') and i + 1 < len(args):
            rule = args[i + 1].split(':=', 1)[0]
            node, _, name = rule.rpartition(':')
            params.append((node, name))
            i += 1
        elif inside and a in ('-r', '--remap', '-e', '--enclave', '--log-level',
                              '--log-config-file', '--log-file-name') and i + 1 < len(args):
            i += 1
        i += 1
    return files, params


def params_file_entries(path: str) -> list[tuple[str, list[str]]]:
    """(node key, parameter names) of a ROS 2 parameters file, as rcl_yaml_param_parser reads
    it: nested keys above `ros__parameters` are namespaces joined with '/', nested keys below
    it are parameter namespaces joined with '.'."""
    import yaml
    with open(path) as f:
        data = yaml.safe_load(f) or {}
    out = []

    def names(d, prefix=''):
        for k, v in d.items():
            n = f'{prefix}.{k}' if prefix else str(k)
            if isinstance(v, dict):
                yield from names(v, n)
            else:
                yield n

    def walk(prefix, d):
        if not isinstance(d, dict):
            return
        for k, v in d.items():
            if k == 'ros__parameters' or not isinstance(v, dict):
                continue
            key = f'{prefix}/{k}' if prefix else str(k)
            if isinstance(v.get('ros__parameters'), dict):
                out.append((key, list(names(v['ros__parameters']))))
            walk(key, v)
    walk('', data)
    return out


def node_key_matches(key: str, fqn: str) -> bool:
    r"""Whether a parameters-file node key applies to the node `fqn`, as rclpy decides it
    (rclpy/src/rclpy/_rclpy_pybind11 parameter overrides: a leading '/' is added, then
    '/*' becomes the regex (/\w+), so '/**' becomes (/\w+)*, and the key must match the
    whole fully qualified name)."""
    import re
    name = key if key.startswith('/') else '/' + key
    pattern = name.replace('/*', r'(/\w+)')          # no escaping, as rclpy does
    try:
        return re.fullmatch(pattern, fqn) is not None
    except re.error:
        return False


def check_parameter_overrides(node, argv) -> tuple[list[tuple[str, str]], bool]:
    """Report the parameters given to `node` that it does not declare, and the parameters
    files that do not apply to it. Returns ([(level, text)], fatal).

    Rules (a typo in a gain is dangerous on a hydraulic arm, so what is surely meant for
    this node is fatal):
    * `-p name:=value` (or `-p this_node:name:=value`) naming an undeclared parameter: ERROR,
      fatal;
    * a params-file key that names this node without wildcards (`/ns/node`, `ns: node:`):
      undeclared parameters under it are ERROR, fatal;
    * a key with wildcards (`/**`, `/ns/*`): undeclared parameters under it are WARN only (one
      file may serve several nodes);
    * a key without wildcards whose last name is this node's name but which resolves to
      another fully qualified name (e.g. `impedance_controller:` -> /impedance_controller for
      the node /shoulder/impedance_controller): ERROR, fatal (its parameters would be ignored);
    * a params file with no key for this node: WARN (it may serve other nodes: bringup passes
      the same files to every node).
    Undeclared overrides that none of these explains (rclpy's node._parameter_overrides):
    ERROR, fatal.
    """
    fqn = node.get_fully_qualified_name()
    base = node.get_name()
    declared = lambda n: node.has_parameter(n)  # noqa: E731
    out, fatal = [], False
    explained = set()
    files, cli = ros_argument_sources(argv)
    unknown_cli = sorted({n for prefix, n in cli
                          if (not prefix or prefix in (base, fqn)) and not declared(n)})
    if unknown_cli:
        out.append(('error', f'unknown parameter(s) {unknown_cli} given with -p: {fqn} '
                             f'declares no such parameter (ros2 param list {fqn})'))
        fatal = True
        explained.update(unknown_cli)
    for path in files:
        try:
            entries = params_file_entries(path)
        except Exception as exc:  # noqa: BLE001 - rcl parsed it already; say why we cannot
            out.append(('warn', f'params file {path}: cannot read it to check it: {exc}'))
            continue
        matching = [(k, names) for k, names in entries if node_key_matches(k, fqn)]
        for key, names in matching:
            unknown = sorted(n for n in names if not declared(n))
            explained.update(unknown)
            if not unknown:
                continue
            if '*' in key:
                out.append(('warn', f'params file {path}: key {key!r} gives parameter(s) '
                                    f'{unknown} that {fqn} does not declare (a wildcard key: '
                                    f'they may be meant for other nodes)'))
            else:
                out.append(('error', f'params file {path}: key {key!r} gives unknown '
                                     f'parameter(s) {unknown} to {fqn}'))
                fatal = True
        for key, names in entries:
            if '*' in key or node_key_matches(key, fqn):
                continue
            if key.rstrip('/').split('/')[-1] == base:
                resolved = key if key.startswith('/') else '/' + key
                out.append(('error', f'params file {path}: key {key!r} names this node but '
                                     f'resolves to {resolved}, not {fqn} (namespace?): its '
                                     f'parameters {names} would be ignored; key it {fqn!r} '
                                     f'or {"/**/" + base!r}'))
                fatal = True
        if not matching:
            out.append(('warn', f'params file {path} has no key for {fqn} (keys: '
                                f'{[k for k, _ in entries]})'))
    overrides = getattr(node, '_parameter_overrides', {}) or {}
    rest = sorted(n for n in overrides if not declared(n) and n not in explained)
    if rest:
        out.append(('error', f'unknown parameter(s) {rest} given to {fqn} by the ROS arguments'))
        fatal = True
    return out, fatal


SCHEDULING_PARAMETERS = (
    ('sched_priority', '0', 'realtime scheduling of the whole process (every thread, also '
     "Fast DDS's): SCHED_FIFO priority 1..98, 0 = normal scheduling. Needs root or "
     'CAP_SYS_NICE; if it cannot be set the node refuses to start (exit code 2)'),
    ('cpu_affinity', '[-1]', 'CPUs the process may run on, e.g. [1]; [-1] = any CPU (unchanged)'),
    ('nice', '0', 'niceness of the process under normal scheduling, -20..19 (e.g. 10 for the '
     'recorder so that it yields to the loop); 0 = unchanged; excludes sched_priority'),
)


def declare_scheduling(node):
    """Declare the scheduling parameters on node; returns a scheduling.Scheduling."""
    from shoulder_kinematics.scheduling import MAX_PRIORITY, Scheduling, SchedulingError
    desc = {n: d for n, _, d in SCHEDULING_PARAMETERS}
    prio = declare(node, 'sched_priority', 0, desc['sched_priority'],
                   int_range_=(0, MAX_PRIORITY))
    cpus = declare(node, 'cpu_affinity', [-1], desc['cpu_affinity'])
    nice = declare(node, 'nice', 0, desc['nice'], int_range_=(-20, 19))
    cpus = tuple(int(c) for c in cpus if int(c) >= 0)
    try:
        return Scheduling(int(prio), cpus, int(nice))
    except SchedulingError as exc:
        raise fatal(node, f'refusing to start: {exc}') from None


def run_node(node_factory, argv=None):
    """rclpy boilerplate shared by every node executable.

    * `-h`/`--help` (before any --ros-args): print node_help and return 0 without starting
      rclpy;
    * rclpy.init with ros_arguments(argv): the node runs in contract.DEFAULT_NAMESPACE unless
      the user remaps `__ns`; unparsable ROS arguments: message, return 2;
    * build the node with node_factory() (or several nodes, node_factory a list of factories:
      separate nodes, one process, one executor, as a component container runs them), declare
      `executor` (events | single_threaded) and the scheduling parameters (`sched_priority`,
      `cpu_affinity`, `nice`; shoulder_kinematics.scheduling), check the parameters each node
      was given (check_parameter_overrides: unknown names, params files that do not apply;
      exit 2 when fatal), apply the scheduling to the process (exit 2 if it cannot be
      applied), and spin until SIGINT/SIGTERM (logged as `stopped (SIGINT)`) or shutdown;
    * always call node.close() if a node has one (e.g. the recorder closes its file), then
      destroy the nodes and shut rclpy down.
    Returns the exit code: 0 after a normal stop, the code of a SystemExit raised by a node
    (ri.fatal: 2), 1 for any other exception (printed).
    """
    import sys

    import signal
    import threading

    argv = list(sys.argv if argv is None else argv)
    factories = list(node_factory) if isinstance(node_factory, (list, tuple)) else [node_factory]
    if wants_help(argv):
        print('\n\n'.join(node_help(f, argv[0] if argv else '') for f in factories), flush=True)
        return 0
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.signals import SignalHandlerOptions

    from shoulder_kinematics import scheduling
    # Our own SIGINT/SIGTERM handlers only set a flag that the spin loop checks: rclpy's handler
    # only wakes the wait-set executors, and shutting the context down from inside a signal
    # handler can deadlock on the context's lock or pull it away under a running callback.
    try:
        rclpy.init(args=ros_arguments(argv), signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:   # noqa: BLE001 - rclpy raises RCLError for unparsable --ros-args
        print(f'{argv[0] if argv else "node"}: refusing to start: bad ROS arguments: {exc}',
              file=sys.stderr, flush=True)
        return 2
    stop = threading.Event()
    received: list[str] = []

    def on_signal(signum, _frame):
        received.append(signal.Signals(signum).name)
        stop.set()
    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    nodes = []
    code = 0
    executor = None
    try:
        kinds, scheds = [], []
        for factory in factories:
            node = factory()
            nodes.append(node)
            kinds.append(declare(node, 'executor', 'events', EXECUTOR_DESCRIPTION,
                                 additional='one of: events, single_threaded'))
            scheds.append(declare_scheduling(node))
        node = nodes[0]
        kind = kinds[0]
        if len(set(kinds)) > 1 or len(set(scheds)) > 1:
            raise fatal(node, 'refusing to start: the nodes of one process must have the same '
                              f'executor and scheduling, got {kinds} and '
                              f'{[s.describe() for s in scheds]}')
        if kind == 'events':
            from rclpy.experimental import EventsExecutor
            executor = EventsExecutor()
        elif kind == 'single_threaded':
            from rclpy.executors import SingleThreadedExecutor
            executor = SingleThreadedExecutor()
        else:
            node.get_logger().fatal(f'executor must be events or single_threaded, got {kind!r}')
            raise SystemExit(2)
        fatal_params = False
        for n in nodes:
            problems, bad = check_parameter_overrides(n, argv)
            fatal_params = fatal_params or bad
            for level, text in problems:
                # one call site per severity (rclpy refuses to change it between calls)
                if level == 'error':
                    n.get_logger().error(text)
                else:
                    n.get_logger().warn(text)
        if fatal_params:
            node.get_logger().fatal('refusing to start: unknown parameters or a parameters '
                                    'file key that does not match this node (see above)')
            raise SystemExit(2)
        for n in nodes:
            executor.add_node(n)
        if len(nodes) > 1:
            node.get_logger().info(
                f'{len(nodes)} nodes in this process, one {kind} executor: '
                + ', '.join(n.get_fully_qualified_name() for n in nodes))
        if scheds[0].requested:
            try:
                threads = scheduling.apply(scheds[0])
            except scheduling.SchedulingError as exc:
                raise fatal(node, f'refusing to start: {exc}') from None
            node.get_logger().info(f'scheduling: {scheds[0].describe()} ({threads} threads)')
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
        if received:
            node.get_logger().info(f'stopped ({received[0]})')
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
    except Exception as exc:  # noqa: BLE001 - a node must say why it stops
        print(f'fatal: {type(exc).__name__}: {exc}', file=sys.stderr, flush=True)
        code = 1
    finally:
        try:
            if executor is not None:
                executor.shutdown()
        finally:
            for n in nodes:
                close = getattr(n, 'close', None)
                if close is not None:
                    close()
                n.destroy_node()
            if rclpy.ok():
                rclpy.shutdown()
            for s, h in previous.items():
                signal.signal(s, h)
    return code

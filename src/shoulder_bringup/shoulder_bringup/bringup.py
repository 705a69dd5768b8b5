"""
bringup: start the node graph as separate OS processes, run a scenario, stop everything.

The ROS launch package is not available, so this is plain Python, one unit per job: the
command line (shoulder_bringup.cli), the scenario turned into the nodes' parameters
(node_parameters), the DDS domain (shoulder_contract.domains), the processes (children), bringup's
own node (monitor), the supervision of the running graph (supervise) and the console. The
options, exit codes, supervision and hardware mode are described in docs/running.md.
"""
from __future__ import annotations

import json
import os
import shutil
import signal
import sys
import textwrap
import time

from shoulder_bringup import cli
from shoulder_bringup.children import BringupError, Child, ChildFault, executable, stop_all
from shoulder_bringup.console import Console
from shoulder_bringup.controller_lifecycle import activate_controller, configure_controller
from shoulder_bringup.monitor import Monitor
from shoulder_bringup.node_parameters import expected_endpoints, graph_nodes, node_parameters
from shoulder_bringup.outcome import EXIT_BAD_INPUT as EXIT_BAD_ARGUMENTS
from shoulder_bringup.outcome import EXIT_OK, EXIT_REPORT
from shoulder_bringup.recording_format import RecordingError
from shoulder_bringup.recording_recover import finished, recover_recording
from shoulder_bringup.ride_out import RideOut
from shoulder_bringup.scenario import list_scenarios, load_scenario, ScenarioError
from shoulder_bringup.supervise import (end_ride_out, on_fault, Run, supervise, watch_viewer,
                                        write_run_record)
from shoulder_bringup.supervision import HeartbeatMonitor
from shoulder_contract import contract, domains, scheduling
import yaml


def print_scenarios() -> int:
    """--list-scenarios: every installed scenario with its description."""
    try:
        for name in list_scenarios():
            try:
                description = ' '.join(load_scenario(name).description.split())
            except (ScenarioError, ValueError) as exc:
                description = f'(cannot be loaded: {exc})'
            print(name)
            print(textwrap.fill(description, width=92, initial_indent='    ',
                                subsequent_indent='    '))
    except ScenarioError as exc:
        print(f'bringup: {exc}', file=sys.stderr)
        return EXIT_BAD_ARGUMENTS
    return 0


def prepare_output(options, scenario) -> str:
    """
    Prepare the output directory: logs/, a copy of the scenario, the nodes' parameters file.

    Returns the parameters file's path.
    """
    out = options.output_dir
    os.makedirs(os.path.join(out, 'logs'), exist_ok=True)
    shutil.copyfile(scenario.source_file, os.path.join(out, 'scenario.yaml'))
    params_path = os.path.join(out, 'params.yaml')
    with open(params_path, 'w') as f:
        yaml.safe_dump(node_parameters(scenario, options), f, sort_keys=False)
    return params_path


def dds_environment(options):
    """Return (the children's environment, what to print about it, the domain's lock or None)."""
    env = dict(os.environ)
    env.setdefault('PYTHONUNBUFFERED', '1')
    if options.domain_id is not None:
        return (domains.isolated_env(env, options.domain_id),
                f'ROS_DOMAIN_ID={options.domain_id} (--domain-id), localhost discovery', None)
    if options.no_plant:
        return env, 'hardware mode, from the environment: ' + domains.discovery_settings(env), None
    domain, lock = domains.allocate_domain_id()
    return (domains.isolated_env(env, domain),
            f'isolated ROS_DOMAIN_ID={domain} (free, reserved in {domains.LOCK_DIR}), localhost '
            f'discovery; to watch: ROS_DOMAIN_ID={domain} ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST '
            'ros2 topic list', lock)


def make_children(options, params_path: str) -> list[Child]:
    ros_args = ['--ros-args', '-r', f'__ns:={options.namespace}', '--params-file', params_path]
    if options.params_file:
        ros_args += ['--params-file', os.path.abspath(options.params_file)]
    return [Child(n.name, [executable(n.package, n.executable)] + ros_args,
                  os.path.join(options.output_dir, 'logs', f'{n.name}.log'), nodes=n.nodes)
            for n in graph_nodes(options)]


def make_viewer(options, params_path: str, console) -> Child | None:
    """
    Return the viewer's process (--view), or None when it is not asked for or not installed.

    Not one of run.children: nothing of the run depends on it (supervise.watch_viewer).
    """
    if not options.view:
        return None
    try:
        path = executable('shoulder_viewer', 'viewer')
    except BringupError as exc:
        console.error(f'WARN --view: {exc}; the run goes on without the view')
        return None
    argv = [path, '--ros-args', '-r', f'__ns:={options.namespace}', '--params-file', params_path]
    if options.params_file:
        argv += ['--params-file', os.path.abspath(options.params_file)]
    return Child('viewer', argv, os.path.join(options.output_dir, 'logs', 'viewer.log'))


def start_graph(run: Run):
    """Start every child (and the viewer), then bringup's own node (and its priority)."""
    o = run.options
    for c in run.children:
        c.start(run.env)
        run.console.info(f'started {c.name} (pid {c.proc.pid}), log {c.log_path}')
    if run.viewer is not None:
        run.viewer.start(run.env)
        run.console.info(f'started viewer (pid {run.viewer.proc.pid}), log '
                         f'{run.viewer.log_path}')
    run.monitor = Monitor(o.namespace, run.env)   # wall time: it only watches and starts
    if o.rt_priority:
        # The supervisor above the loop: SCHED_FIFO loop processes that overrun would
        # otherwise starve it (and with it the heartbeat watch and the safe state).
        sup = scheduling.Scheduling(min(o.rt_priority + 1, scheduling.MAX_PRIORITY))
        try:
            scheduling.apply(sup)
        except scheduling.SchedulingError as exc:
            raise BringupError(f'--rt-priority {o.rt_priority}: {exc}') from None
        run.console.info(f'supervisor at {sup.describe()}')


def wait_connected(run: Run):
    """
    First the graph (every expected endpoint listed), then what DDS matched (it trails the graph).

    Every started node's own counts; each phase within --connect-timeout (the graph without a limit
    in hardware mode: bringup waits for a driver).
    """
    o, monitor = run.options, run.monitor
    expect = expected_endpoints(run.scenario, o)
    if o.no_plant:
        run.console.info('hardware mode: waiting for a driver publishing '
                         f'{contract.resolve(contract.ACTUATOR_STATES, o.namespace)} and '
                         f'{contract.resolve(contract.EXTERNAL_TORQUE, o.namespace)}')
    started = [run.key(n) for c in run.children for n in c.node_names]
    phases = [('graph did not connect', monitor.missing_connections, not o.no_plant),
              ('endpoints not matched', lambda e: monitor.unmatched_endpoints(e, started), True)]
    for what, find_missing, limited in phases:
        deadline = time.monotonic() + o.connect_timeout
        missing = ['(not checked yet)']
        while missing:
            run.check()
            if limited and time.monotonic() > deadline:
                raise BringupError(f'{what} within {o.connect_timeout:g} s: ' + '; '.join(missing))
            monitor.spin_for(0.05)
            missing = find_missing(expect)
    run.console.info('graph connected (every endpoint matched)')
    monitor.heartbeat = HeartbeatMonitor(o.heartbeat_timeout)
    now = time.monotonic()
    for name in started:
        monitor.heartbeat.start(name, now)


def send_reference(run: Run):
    """
    Send the scenario's reference and wait for the controller's first verdict on it.

    A reference sent before the first sample is 'pending' until that sample.
    """
    o = run.options
    if o.no_plant and not o.send_reference:
        run.console.info('hardware mode: no reference sent (--send-reference sends the '
                         "scenario's); the controller holds the pose it sees first and waits for "
                         f'a reference on {contract.resolve(contract.REFERENCE, o.namespace)} '
                         '(e.g. send_trajectory)')
        return
    run.monitor.ref_id = run.monitor.send_reference(run.scenario)
    verdict = run.monitor.wait_verdict(run.monitor.ref_id, 10.0, final=False, check=run.check)
    run.console.info(f'controller: {verdict.get("verdict")}: {verdict["_message"]}')


def start_simulation(run: Run):
    run.console.info(run.monitor.start_simulation(10.0))
    verdict = run.monitor.wait_verdict(run.monitor.ref_id, 10.0, final=True, check=run.check)
    run.console.info(f'controller: {verdict.get("verdict")}: {verdict["_message"]}')


def watch_statuses(run: Run):
    """
    Watch the node statuses from now on.

    Every node's transitions to WARN and ERROR go to the console and the outcome (before, they
    are start-up states: waiting for the graph).
    """
    def on_status(name, level, message, values, stamp, now):
        for line in run.outcome.update(name, level, message, values, stamp, now):
            (run.console.info if line.startswith('OK again') else run.console.error)(line)
    run.monitor.on_status = on_status


def refusal(child: Child) -> str:
    """Why a child refused to start (exit code 2): its log's refusing/fatal line."""
    try:
        with open(child.log_path) as f:
            lines = [ln.strip() for ln in f if 'refusing to start' in ln or 'FATAL' in ln]
    except OSError:
        lines = []
    return f'{child.name} refused to start (exit code 2): ' + (lines[-1] if lines else
                                                               f'see {child.log_path}')


def execute(run: Run) -> int:
    """
    Start, connect, reference, simulate, supervise; always stop every child.

    Returns the stop code (0, or 128 + signal); the faults are in run.outcome.
    """
    o = run.options

    def on_signal(signum, _frame):
        run.stop_requested.append(signum)
    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        start_graph(run)
        if not configure_controller(run):
            return 0                     # bad input: the outcome names it
        wait_connected(run)
        activate_controller(run)
        if o.no_plant:
            watch_statuses(run)
        send_reference(run)
        if not o.no_plant:
            start_simulation(run)
            watch_statuses(run)
        return supervise(run)
    except ChildFault as fault:
        if fault.child.proc is not None and fault.child.proc.returncode == EXIT_BAD_ARGUMENTS:
            run.outcome.bad_input = refusal(fault.child)
        else:
            on_fault(run, fault)
        return 0
    except BringupError as exc:
        run.console.error(f'ERROR: {exc}')
        run.outcome.run_error = str(exc)
        return 0
    except KeyboardInterrupt:
        if run.stop_requested:
            run.console.info(f'{signal.Signals(run.stop_requested[0]).name} received during '
                             'start-up, stopping')
        return 0 if o.no_plant else (128 + run.stop_requested[0] if run.stop_requested else 130)
    finally:
        if run.monitor is not None:
            run.monitor.close()
        watch_viewer(run)        # an exit not seen yet is said before the stop
        stop_all(run.children + ([run.viewer] if run.viewer is not None else []),
                 log=lambda text: print(text, flush=True))
        for s, h in old.items():
            signal.signal(s, h)
        run.console.info('all nodes stopped')


def finish_recording(run: Run):
    """Rewrite a recording the recorder did not finish (it died) as a finished file."""
    path = os.path.join(run.options.output_dir, 'recording.mcap')
    if run.child('recorder') is None or not os.path.isfile(path):
        return
    try:
        if finished(path):
            return
        got = recover_recording(path)
    except (RecordingError, OSError) as exc:
        run.console.error(f'ERROR: the recording could not be recovered: {exc}')
        run.outcome.recording = run.outcome.recording or f'recording lost: {exc}'
        return
    run.console.error(f'the recorder did not finish {path}: recovered {got["messages"]} '
                      f'messages ({got["dropped_bytes"]} bytes of an unfinished chunk dropped)')
    run.outcome.recording = run.outcome.recording or (
        f'recording cut: the recorder did not finish it ({got["messages"]} messages recovered)')


def conclude(run: Run, stop_code: int) -> int:
    """
    Return the exit code from what happened.

    Writes run.json, the report, summary.json and the last line.
    """
    o = run.options
    finish_recording(run)
    end_ride_out(run)
    code = run.outcome.exit_code(stop_code)
    if code == EXIT_OK and o.wants_report and not o.no_record:
        from shoulder_bringup import report
        if report.main([o.output_dir]) != 0:
            code = EXIT_REPORT
    record = run.outcome.record(code)
    plant = run.plant_final or (run.monitor.diag.get(run.key('plant'), {}) if run.monitor else {})
    write_run_record(run, plant, record)
    summary_path = os.path.join(o.output_dir, 'summary.json')
    if os.path.isfile(summary_path):           # the report's: it holds the outcome too
        with open(summary_path) as f:
            summary = json.load(f)
        summary['outcome'] = record
        summary['recorded'] = run.recorded
        with open(summary_path, 'w') as f:
            json.dump(summary, f, indent=2)
    line = run.outcome.summary_line()
    if code == EXIT_OK:
        run.console.info('outcome: ok (exit code 0)')
    else:
        run.console.error(f'outcome: exit code {code}: {line or "see above"}')
    return code


def run(argv=None) -> int:
    args = cli.parse_args(argv)
    if args.list_scenarios:
        return print_scenarios()
    console = Console()
    try:
        from shoulder_description import load_parameters
        scenario = load_scenario(args.scenario, angle_limits=load_parameters().angle_limits)
    except (ScenarioError, ValueError) as exc:
        console.error(str(exc))
        return EXIT_BAD_ARGUMENTS
    options = cli.run_options(args, scenario)
    params_path = prepare_output(options, scenario)
    try:
        env, discovery, domain_lock = dds_environment(options)
    except (domains.DomainError, OSError) as exc:
        console.error(str(exc))
        return EXIT_BAD_ARGUMENTS
    try:
        try:
            children = make_children(options, params_path)
        except BringupError as exc:
            console.error(str(exc))
            return EXIT_BAD_ARGUMENTS
        console.info(f'scenario {scenario.name} ({scenario.source_file}), {options.mode}, '
                     f'{options.rate:g} Hz, {options.duration:g} s simulated, namespace '
                     f'{options.namespace}, output {options.output_dir}')
        console.info(f'DDS: {discovery}')
        if options.composed_by_default:
            console.info('realtime: the plant, the estimator and the controller composed in '
                         'one process (the realtime default; --separate for one process each)')
        ride = RideOut(options.reactivate_after) if options.reactivate_after else None
        if ride is not None:
            console.info(f'--reactivate-after {ride.settle:g} s: a fault that may pass holds the '
                         'machine (controller deactivated) until it has been gone that long')
        the_run = Run(options, scenario, env, console, children, ride=ride,
                      viewer=make_viewer(options, params_path, console))
        stop_code = execute(the_run)
    finally:
        if domain_lock is not None:
            domain_lock.close()
    return conclude(the_run, stop_code)


def main(argv=None):
    sys.exit(run(argv if argv is not None else sys.argv[1:]))


if __name__ == '__main__':
    main()

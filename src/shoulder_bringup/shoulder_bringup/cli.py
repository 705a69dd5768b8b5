"""
bringup's command line.

The options, checked before anything starts (bad ones: exit code 2), and the options of one run
once its scenario is known (see docs/running.md).
"""
from __future__ import annotations

import argparse
from dataclasses import dataclass
import math
import os
import re

from shoulder_contract import contract
from shoulder_contract.domains import MAX_DOMAIN_ID

# a child silent for this long is hung; a stopped one (SIGSTOP, state T in /proc) is hung at
# once; 16 heartbeat periods: a loaded 2-core machine can starve a process for a second or more
HEARTBEAT_TIMEOUT = 4.0        # [s] wall


def _namespace(text: str) -> str:
    if not re.fullmatch(r'/|(/[A-Za-z_][A-Za-z0-9_]*)+', text):
        raise argparse.ArgumentTypeError(
            f'{text!r}: expected an absolute ROS namespace such as /shoulder')
    return text


class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """
    Shows '(default: X)' for options that have a default value.

    Flags (False) and options whose help says what their absence means (None) are left alone.
    """

    def _get_help_string(self, action):
        if action.default is None or isinstance(action.default, bool):
            return action.help
        return super()._get_help_string(action)


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog='bringup', description='start the node graph as separate processes, run a '
                                    'scenario, record, report',
        formatter_class=_HelpFormatter,
        epilog='Simulation runs use an isolated DDS domain with localhost discovery (printed '
               "at start); --no-plant uses and prints the environment's ROS_DOMAIN_ID and "
               'ROS_AUTOMATIC_DISCOVERY_RANGE. --list-scenarios shows the installed scenarios. '
               'See docs/running.md.')
    ap.add_argument('--scenario', default='contact_release',
                    help='installed scenario name or a scenario YAML file')
    ap.add_argument('--list-scenarios', action='store_true',
                    help='print the installed scenarios with their description and exit')
    ap.add_argument('--duration', type=float, default=None,
                    help="simulated seconds (default: the scenario's duration)")
    ap.add_argument('--mode', choices=('lockstep', 'realtime'), default='lockstep',
                    help='lockstep: the plant waits for each command; realtime: wall-clock '
                         'timer')
    ap.add_argument('--rate', type=float, default=None,
                    help="control rate [Hz] (default: the scenario's control_rate_hz)")
    ap.add_argument('--output-dir', default=None,
                    help='where the recording, logs, figures and summary go (default: '
                         'out/<scenario>)')
    ap.add_argument('--namespace', type=_namespace, default=contract.DEFAULT_NAMESPACE,
                    help='ROS namespace of every node (and of the contract topics)')
    ap.add_argument('--no-plant', action='store_true',
                    help='hardware mode: start only the estimator and controller (and recorder) '
                         "and wait for a driver on the plant's side of the contract")
    ap.add_argument('--domain-id', type=int, default=None,
                    help='run in this DDS domain (ROS_DOMAIN_ID) with localhost discovery '
                         '(default: a simulation picks a free isolated domain, --no-plant '
                         "uses the environment's)")
    ap.add_argument('--params-file', default=None,
                    help='extra ROS parameters YAML passed to every node after the generated one')
    ap.add_argument('--no-record', action='store_true', help='do not start the recorder')
    ap.add_argument('--one-control-process', action='store_true',
                    help='run the estimator and the controller as two nodes in one process '
                         '(shoulder_impedance control_pipeline; same topics) instead of two')
    ap.add_argument('--compose', action='store_true',
                    help='run the plant, the estimator and the controller composed in one '
                         'process and one loop thread (shoulder_bringup composed: the samples '
                         'pass in process, every topic still on DDS). With --no-plant: the '
                         'driver runs composed with them in its own process (composed '
                         '--hardware ...), started outside; bringup starts only the recorder. '
                         'The default in realtime with the simulated plant (--separate: not)')
    ap.add_argument('--separate', action='store_true',
                    help='one process per node (the default in lockstep and hardware mode; in '
                         'realtime with the simulated plant bringup composes them unless '
                         '--separate: the composed loop answers every sample where separate '
                         'processes take the safe state, docs/benchmarks.md). Needed by '
                         '--one-control-process and --reactivate-after in realtime')
    ap.add_argument('--rt-priority', type=int, default=0, metavar='N',
                    help='SCHED_FIFO priority N (1..98) for the plant, estimator and controller '
                         'processes (parameter sched_priority), the recorder at N-10 (below the '
                         'loop, above normal processes) and bringup at N+1 (the supervisor); '
                         'needs root or CAP_SYS_NICE (a node that cannot set it refuses to '
                         'start). 0: normal scheduling (default)')
    ap.add_argument('--pin-cpus', action='store_true',
                    help='pin the plant to CPU 0 and the estimator and controller to CPU 1 '
                         '(parameter cpu_affinity; needs 2 CPUs)')
    ap.add_argument('--no-report', action='store_true', help='do not write figures and summary')
    ap.add_argument('--connect-timeout', type=float, default=30.0,
                    help='wall seconds to wait for the graph to connect, and again for its '
                         'endpoints to be matched')
    ap.add_argument('--wall-timeout', type=float, default=0.0,
                    help='give up after this many wall seconds (0: no limit)')
    ap.add_argument('--heartbeat-timeout', type=float, default=HEARTBEAT_TIMEOUT,
                    help='wall seconds without /diagnostics from a child (its heartbeat, every '
                         f'{contract.HEARTBEAT_PERIOD:g} s) before it counts as hung')
    ap.add_argument('--reactivate-after', type=float, default=0.0, metavar='S',
                    help='hold through a fault that may pass (a hung child other than the '
                         "controller, a node's ERROR on /diagnostics): deactivate the controller "
                         '(the hardware holds) and activate it again once every child answers '
                         'and no node reports ERROR for S wall seconds; a dead child or a '
                         'latched safe state still ends the run (0: every fault ends it, the '
                         'default; docs/lifecycle.md)')
    ap.add_argument('--send-reference', action='store_true',
                    help="hardware mode: send the scenario's reference once connected (by "
                         'default hardware mode sends none)')
    ap.add_argument('--view', action='store_true',
                    help='also start the viewer bridge (shoulder_viewer viewer, needs the '
                         'optional foxglove-sdk): a live view in Foxglove or Lichtblick; the run '
                         'goes on without it if it cannot start (docs/viewer.md)')
    ap.add_argument('--view-host', default='127.0.0.1',
                    help="with --view: the address the viewer serves on (its 'host' parameter)")
    ap.add_argument('--view-port', type=int, default=8765,
                    help="with --view: the viewer's TCP port (0: any free one, printed)")
    ap.add_argument('--report', action='store_true',
                    help='hardware mode: write the report at the end (by default hardware mode '
                         'writes none)')
    return ap


def composed_by_default(a: argparse.Namespace) -> bool:
    """
    Tell whether bringup composes the nodes only because of the realtime default.

    Realtime with the simulated plant runs composed unless --separate (docs/running.md); a
    parsed but unchecked command line (parser().parse_args) is enough.
    """
    return a.mode == 'realtime' and not a.no_plant and not a.compose and not a.separate


def parse_args(argv) -> argparse.Namespace:
    """Return the command line, checked (argparse exits 2 with the usage on a bad one)."""
    ap = parser()
    a = ap.parse_args(argv)
    if a.domain_id is not None and not 0 <= a.domain_id <= MAX_DOMAIN_ID:
        ap.error(f'--domain-id must be within 0..{MAX_DOMAIN_ID}')
    if a.rate is not None and not 10.0 <= a.rate <= 10000.0:
        ap.error('--rate must be within 10..10000 Hz')
    if a.duration is not None and not a.duration > 0.0:
        ap.error('--duration must be positive')
    if not 0 <= a.rt_priority <= 98:
        ap.error('--rt-priority must be within 0..98 (0: normal scheduling)')
    if a.pin_cpus and (os.cpu_count() or 1) < 2:
        ap.error('--pin-cpus needs at least 2 CPUs')
    if not a.heartbeat_timeout > contract.HEARTBEAT_PERIOD:
        ap.error(f'--heartbeat-timeout must exceed the heartbeat period '
                 f'({contract.HEARTBEAT_PERIOD:g} s)')
    if a.compose and a.separate:
        ap.error('--compose and --separate exclude each other')
    a.composed_by_default = composed_by_default(a)
    for option, given in (('--one-control-process', a.one_control_process),
                          ('--reactivate-after', a.reactivate_after)):
        if given and a.composed_by_default:
            ap.error(f'{option} needs one process per node: in realtime bringup composes the '
                     f'plant, the estimator and the controller by default; add --separate')
    a.compose = a.compose or a.composed_by_default
    if a.compose and a.one_control_process:
        ap.error('--compose and --one-control-process exclude each other (--compose already '
                 'runs the estimator and the controller in one process, with the plant)')
    if not (a.reactivate_after >= 0.0 and math.isfinite(a.reactivate_after)):
        ap.error('--reactivate-after must be 0 (off) or a positive number of seconds')
    if a.reactivate_after and a.compose:
        ap.error('--reactivate-after needs the controller driven by bringup: not with --compose '
                 '(composed, it configures and activates itself)')
    if not 0 <= a.view_port <= 65535:
        ap.error('--view-port must be within 0..65535')
    if not a.no_plant and (a.send_reference or a.report):
        ap.error('--send-reference and --report are for hardware mode (--no-plant); a '
                 'simulation always sends its reference and reports unless --no-report')
    return a


@dataclass(frozen=True)
class RunOptions:
    """The options of one run: the command line with the scenario's defaults filled in."""

    scenario: str
    duration: float
    mode: str
    rate: float
    output_dir: str            # absolute
    namespace: str
    no_plant: bool
    domain_id: int | None
    params_file: str | None
    no_record: bool
    one_control_process: bool
    compose: bool
    rt_priority: int
    pin_cpus: bool
    no_report: bool
    connect_timeout: float
    wall_timeout: float
    heartbeat_timeout: float
    send_reference: bool
    report: bool
    reactivate_after: float = 0.0
    composed_by_default: bool = False    # realtime with the plant, no --separate
    view: bool = False
    view_host: str = '127.0.0.1'
    view_port: int = 8765

    @property
    def wants_report(self) -> bool:
        return self.report if self.no_plant else not self.no_report


def run_options(args: argparse.Namespace, scenario) -> RunOptions:
    values = {k: v for k, v in vars(args).items() if k in RunOptions.__dataclass_fields__}
    values['duration'] = args.duration if args.duration is not None else scenario.duration
    values['rate'] = args.rate if args.rate is not None else scenario.control_rate_hz
    values['output_dir'] = os.path.abspath(args.output_dir or os.path.join('out', scenario.name))
    return RunOptions(**values)

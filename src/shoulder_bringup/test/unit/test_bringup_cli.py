"""Tests of bringup's command line, nodes' parameters, domain choice, run.json (no ROS graph)."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest
from shoulder_bringup import bench, cli
from shoulder_bringup.monitor import json_value
from shoulder_bringup.node_parameters import node_parameters, torque_connections
from shoulder_contract import contract
from shoulder_contract import domains


def test_defaults_and_namespace_option():
    a = cli.parse_args([])
    assert a.namespace == contract.DEFAULT_NAMESPACE
    assert a.domain_id is None and not a.no_plant
    assert cli.parse_args(['--namespace', '/robot_2']).namespace == '/robot_2'


@pytest.mark.parametrize('argv, composed, by_default', [
    ([], False, False),                                       # lockstep: one process per node
    (['--compose'], True, False),
    (['--mode', 'realtime'], True, True),                     # realtime with the plant
    (['--mode', 'realtime', '--separate'], False, False),
    (['--mode', 'realtime', '--compose'], True, False),
    (['--mode', 'realtime', '--no-plant'], False, False),     # hardware mode
    (['--mode', 'realtime', '--separate', '--one-control-process'], False, False),
    (['--mode', 'realtime', '--separate', '--reactivate-after', '1'], False, False),
])
def test_realtime_with_the_plant_runs_composed_unless_separate(argv, composed, by_default):
    a = cli.parse_args(argv)
    assert (a.compose, a.composed_by_default) == (composed, by_default)


@pytest.mark.parametrize('argv, says', [
    (['--compose', '--separate'], '--compose and --separate exclude each other'),
    (['--mode', 'realtime', '--one-control-process'], '--one-control-process needs one '
                                                      'process per node'),
    (['--mode', 'realtime', '--reactivate-after', '1'], '--reactivate-after needs one process '
                                                        'per node'),
])
def test_options_that_need_separate_processes_say_so(argv, says, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.parse_args(argv)
    assert exc.value.code == 2
    err = ' '.join(capsys.readouterr().err.split())
    assert says in err and ('--separate' in err)


@pytest.mark.parametrize('label, extra', bench.LEVERS)
def test_bench_runs_its_separate_rows_separate(label, extra):
    """Every lever row is a command bringup takes once bench adds --separate where needed."""
    if extra[:1] == ['lockstep']:
        args = ['--mode', 'lockstep'] + extra[1:]
    else:
        args = ['--mode', 'realtime', '--rate', '1000'] + extra
    assert bench.separate_by_default(args) == (args[1] == 'realtime')
    if bench.separate_by_default(args):
        args = args + ['--separate']
    a = cli.parse_args(args)
    assert not a.compose, label


@pytest.mark.parametrize('bad', ['shoulder', '/2x', '/a//b', '/a-b', ''])
def test_bad_namespace_is_refused(bad, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.parse_args(['--namespace', bad])
    assert exc.value.code == 2
    assert '--namespace' in capsys.readouterr().err


def test_help_shows_defaults(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.parse_args(['--help'])
    assert exc.value.code == 0
    out = ' '.join(capsys.readouterr().out.split())
    for option, default in (('--scenario', 'contact_release'), ('--mode', 'lockstep'),
                            ('--namespace', contract.DEFAULT_NAMESPACE),
                            ('--connect-timeout', '30.0')):
        assert option in out and f'(default: {default})' in out, (option, out)
    assert '--list-scenarios' in out


def test_node_parameters_use_the_namespace(tmp_path):
    from shoulder_bringup.scenario import load_scenario
    scenario = load_scenario('contact_release')
    options = cli.run_options(
        cli.parse_args(['--namespace', '/robot_2', '--output-dir', str(tmp_path)]), scenario)
    keys = set(node_parameters(scenario, options))
    assert keys == {f'/robot_2/{n}' for n in ('plant', 'fk_estimator', 'impedance_controller',
                                              'recorder')}
    options = cli.run_options(
        cli.parse_args(['--namespace', '/', '--output-dir', str(tmp_path)]), scenario)
    assert '/plant' in node_parameters(scenario, options)


@pytest.mark.parametrize('name, source', [('contact_release', 'measured'),
                                          ('contact_release_estimated', 'estimated')])
def test_the_scenarios_torque_source_reaches_the_controller(tmp_path, name, source):
    from shoulder_bringup.scenario import load_scenario
    scenario = load_scenario(name)
    options = cli.run_options(cli.parse_args(['--output-dir', str(tmp_path)]), scenario)
    params = node_parameters(scenario, options)
    ctl = params[f'{contract.DEFAULT_NAMESPACE}/impedance_controller']['ros__parameters']
    assert ctl['external_torque_source'] == source


@pytest.mark.parametrize('source, torque_subs, estimate_subs', [
    ('measured', 2, 1), ('estimated', 1, 2), ('none', 1, 1)])
def test_torque_connections_follow_the_source(source, torque_subs, estimate_subs):
    """
    The plant publishes external_torque, the estimator external_torque_estimate.

    The controller subscribes to the one its source names; the recorder to both.
    """
    expect = torque_connections(source, 1)
    assert expect == {contract.EXTERNAL_TORQUE: (1, torque_subs),
                      contract.EXTERNAL_TORQUE_ESTIMATE: (1, estimate_subs)}
    assert torque_connections(source, 0)[contract.EXTERNAL_TORQUE][1] == \
        torque_subs - 1


def test_list_scenarios_prints_each_installed_scenario_with_its_description():
    from shoulder_bringup.scenario import list_scenarios, load_scenario
    p = subprocess.run([sys.executable, '-m', 'shoulder_bringup.bringup', '--list-scenarios'],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    out = ' '.join(p.stdout.split())
    names = list_scenarios()
    assert names, 'no installed scenarios'
    for name in names:
        assert name in p.stdout.splitlines(), p.stdout
        assert ' '.join(load_scenario(name).description.split()) in out


def test_json_value_turns_diagnostic_strings_into_numbers():
    d = {'steps': '15000', 'wall_time': '31.25', 'finished': 'True', 'started': 'False',
         'mode': 'lockstep', 'latency_median_ms': 'nan', 'last_error': ''}
    got = {k: json_value(v) for k, v in d.items()}
    assert got == {'steps': 15000, 'wall_time': 31.25, 'finished': True, 'started': False,
                   'mode': 'lockstep', 'latency_median_ms': 'nan', 'last_error': ''}
    assert type(got['steps']) is int and type(got['wall_time']) is float
    json.loads(json.dumps(got, allow_nan=False))      # strict JSON


def test_allocated_domain_is_reserved_until_released(tmp_path):
    first, lock = domains.allocate_domain_id(range(5, 8), str(tmp_path))
    try:
        # another process cannot take it while the lock is held
        code = ('import sys; from shoulder_contract import domains; '
                f'd, _ = domains.allocate_domain_id(range(5, 8), {str(tmp_path)!r}); print(d)')
        others = {int(subprocess.run([sys.executable, '-c', code], capture_output=True,
                                     text=True, check=True, timeout=60).stdout)
                  for _ in range(3)}
        assert first not in others and others <= {5, 6, 7}
        # nor this process, through another open file (flock is per open file)
        second, lock2 = domains.allocate_domain_id(range(5, 8), str(tmp_path))
        assert second != first
        lock2.close()
    finally:
        lock.close()
    again = [domains.allocate_domain_id([first], str(tmp_path))]
    assert again[0][0] == first
    again[0][1].close()


def test_no_free_domain_is_an_error(tmp_path):
    held = domains.allocate_domain_id([3], str(tmp_path))
    try:
        with pytest.raises(domains.DomainError, match='no free ROS_DOMAIN_ID'):
            domains.allocate_domain_id([3], str(tmp_path))
    finally:
        held[1].close()


def test_isolated_env_and_hardware_discovery_line():
    env = domains.isolated_env({'ROS_DOMAIN_ID': '0', 'ROS_STATIC_PEERS': '10.0.0.2',
                                'ROS_LOCALHOST_ONLY': '1', 'PATH': '/bin'}, 42)
    assert env == {'ROS_DOMAIN_ID': '42', 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
                   'PATH': '/bin'}
    line = domains.discovery_settings({'ROS_DOMAIN_ID': '7'})
    assert 'ROS_DOMAIN_ID=7' in line and 'ROS_AUTOMATIC_DISCOVERY_RANGE (unset: SUBNET)' in line


@pytest.mark.parametrize('argv, sim_time', [(['--view'], True),
                                            (['--no-plant', '--view'], False)])
def test_view_adds_the_viewer_beside_the_graph(tmp_path, argv, sim_time):
    from shoulder_bringup.bringup import make_viewer
    from shoulder_bringup.console import Console
    from shoulder_bringup.node_parameters import graph_nodes
    from shoulder_bringup.scenario import load_scenario
    scenario = load_scenario('contact_release')
    options = cli.run_options(cli.parse_args(
        [*argv, '--view-host', '0.0.0.0', '--view-port', '9001', '--output-dir',
         str(tmp_path)]), scenario)
    params = node_parameters(scenario, options)[f'{contract.DEFAULT_NAMESPACE}/viewer']
    assert params['ros__parameters'] == {'use_sim_time': False, 'sim_clock': sim_time,
                                         'host': '0.0.0.0', 'port': 9001}
    # not one of the supervised processes
    assert 'viewer' not in [n.name for n in graph_nodes(options)]
    viewer = make_viewer(options, str(tmp_path / 'params.yaml'), Console())
    assert viewer.argv[0].endswith('/lib/shoulder_viewer/viewer')
    assert viewer.argv[1:] == ['--ros-args', '-r', f'__ns:={contract.DEFAULT_NAMESPACE}',
                               '--params-file', str(tmp_path / 'params.yaml')]


def test_view_port_range(capsys):
    with pytest.raises(SystemExit) as e:
        cli.parse_args(['--view', '--view-port', '70000'])
    assert e.value.code == 2
    assert '--view-port must be within 0..65535' in capsys.readouterr().err

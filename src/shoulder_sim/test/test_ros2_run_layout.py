"""The installed layout that `ros2 run <pkg> <exe>` relies on, and the package manifests.

For every executable: <ament prefix of pkg>/lib/<pkg>/<exe> exists, is executable, names an
existing Python interpreter in its shebang, and starts: the command-line tools answer
--help, the nodes come up in an isolated domain (startup log line or node in the graph) and
exit within 10 s of SIGINT.
"""
from __future__ import annotations

import importlib.metadata
import importlib.util
import os
import re
import shutil
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import rosgraph_helpers as rg  # noqa: E402
from rosgraph_helpers import ros_graph  # noqa: E402,F401  (pytest fixture)

WORKSPACE = Path(__file__).resolve().parents[3]
PACKAGES = ('shoulder_description', 'shoulder_kinematics', 'shoulder_impedance', 'shoulder_sim')

# (package, executable, kind, node name, extra parameters)
EXECUTABLES = [
    ('shoulder_sim', 'plant', 'node', 'plant', {}),
    ('shoulder_sim', 'bringup', 'cli', None, None),
    ('shoulder_sim', 'recorder', 'node', 'recorder', {'output_path': '{tmp}/recording.mcap'}),
    ('shoulder_sim', 'report', 'cli', None, None),
    # a slow sample timer: this test is about starting and stopping, not load
    ('shoulder_sim', 'driver_template', 'node', 'driver', {'rate_hz': 10.0}),
    ('shoulder_kinematics', 'fk_estimator', 'node', 'fk_estimator', {}),
    ('shoulder_kinematics', 'benchmark', 'cli', None, None),
    ('shoulder_impedance', 'impedance_controller', 'node', 'impedance_controller', {}),
    ('shoulder_impedance', 'send_trajectory', 'cli', None, None),
]
# may not be written yet: skipped (not failed) while their module is missing
OPTIONAL = {'driver_template', 'send_trajectory'}
DISTRIBUTIONS = {'shoulder_sim': 'shoulder-sim', 'shoulder_kinematics': 'shoulder-kinematics',
                 'shoulder_impedance': 'shoulder-impedance'}
EXIT_TIMEOUT = 10.0


def entry_point_module(package: str, exe: str) -> str | None:
    """The module of the console_scripts entry point (from the installed metadata)."""
    try:
        dist = importlib.metadata.distribution(DISTRIBUTIONS[package])
    except importlib.metadata.PackageNotFoundError:
        return None
    for ep in dist.entry_points:
        if ep.group == 'console_scripts' and ep.name == exe:
            return ep.module
    return None


def resolved_executable(package: str, exe: str) -> str:
    """Check the installed executable; skip an optional one whose module is missing."""
    module = entry_point_module(package, exe)
    if exe in OPTIONAL and (module is None or importlib.util.find_spec(module) is None):
        pytest.skip(f'{package}/{exe}: module {module or "(no entry point)"} is not installed '
                    'yet (optional executable: skipped until it is written)')
    assert module is not None, f'no console_scripts entry point {exe!r} in {package}'
    assert importlib.util.find_spec(module) is not None, (
        f'{package}/{exe}: entry point module {module} is missing from the install')
    path = rg.executable_path(package, exe)
    assert os.path.isfile(path), f'{path} does not exist (ros2 run {package} {exe})'
    assert os.access(path, os.X_OK), f'{path} is not executable'
    with open(path, 'rb') as f:
        first = f.readline().decode(errors='replace').strip()
    assert first.startswith('#!'), f'{path}: no shebang ({first!r})'
    parts = first[2:].split()
    interp = parts[0]
    if os.path.basename(interp) == 'env':       # '#!/usr/bin/env python3'
        interp = shutil.which(parts[1]) or parts[1]
    assert os.path.isabs(interp) and os.path.isfile(interp), (
        f'{path}: shebang interpreter {interp!r} does not exist')
    assert os.access(interp, os.X_OK), f'{path}: shebang interpreter {interp} not executable'
    assert 'python' in os.path.basename(interp), f'{path}: {interp} is not a Python'
    return path


@pytest.mark.parametrize('package,exe', [pytest.param(p, e, id=e) for p, e, kind, _, _
                                         in EXECUTABLES if kind == 'cli'])
def test_cli_tool_answers_help(package, exe, tmp_path):
    path = resolved_executable(package, exe)
    domain, lock = rg.allocate_domain_id()      # --help should not touch ROS; isolated anyway
    try:
        p = subprocess.run([path, '--help'], stdin=subprocess.DEVNULL, capture_output=True,
                           text=True, env=rg.ros_env(domain), cwd=tmp_path, timeout=120)
    finally:
        lock.close()
    assert p.returncode == 0, f'{exe} --help: exit code {p.returncode}\n{p.stdout}\n{p.stderr}'
    assert 'usage' in p.stdout.lower(), f'{exe} --help printed no usage:\n{p.stdout}'


@pytest.mark.integration
@pytest.mark.parametrize('package,exe,node_name,extra', [
    pytest.param(p, e, n, x, id=e) for p, e, kind, n, x in EXECUTABLES if kind == 'node'])
def test_node_starts_and_stops_on_sigint(ros_graph, package, exe, node_name, extra, tmp_path):
    resolved_executable(package, exe)
    params = {k: (v.format(tmp=tmp_path) if isinstance(v, str) else v)
              for k, v in (extra or {}).items()}
    child = ros_graph.start(package, exe, params)
    ros_graph.init_ros()
    startup = re.compile(r'^\[(INFO|WARN)\] \[[0-9.]+\] \[shoulder\.' + re.escape(node_name)
                         + r'\]: ', re.MULTILINE)
    ros_graph.spin_until(
        lambda: startup.search(child.log_text()) or ros_graph.node_in_graph(node_name),
        rg.STARTUP_TIMEOUT, f'{exe}: its startup log line or /shoulder/{node_name} in the graph')
    # both should hold eventually: the node is constructed and discoverable
    ros_graph.wait_for_node(node_name)
    t0 = time.monotonic()
    child.signal_group(signal.SIGINT)
    rc = child.wait_exit(EXIT_TIMEOUT)
    elapsed = time.monotonic() - t0
    assert rc is not None, (f'{exe} still running {EXIT_TIMEOUT:g} s after SIGINT\n'
                            f'{ros_graph.logs()}')
    print(f'{exe}: exited {elapsed:.2f} s after SIGINT with code {rc}')
    if rc != 0:
        warnings.warn(f'{exe} exited with code {rc} after SIGINT (expected 0):\n{child.tail(12)}')


@pytest.mark.parametrize('package', PACKAGES)
def test_package_xml(package):
    from ament_index_python.packages import get_package_share_directory
    from catkin_pkg.package import parse_package
    for where, path in (('source', WORKSPACE / 'src' / package / 'package.xml'),
                        ('installed', Path(get_package_share_directory(package)) / 'package.xml')):
        assert path.is_file(), f'{where} {path} missing'
        with warnings.catch_warnings():
            warnings.simplefilter('error')      # parse_package warns about invalid content
            pkg = parse_package(str(path))
        assert pkg.name == package, f'{where} {path}: name {pkg.name!r}'
        assert pkg.package_format == 3, f'{where} {path}: format {pkg.package_format}'
        assert pkg.maintainers, f'{where} {path}: no maintainer'
        for m in pkg.maintainers:
            assert m.email and re.fullmatch(r'[^@\s]+@[^@\s]+\.[A-Za-z]{2,}', m.email), (
                f'{where} {path}: maintainer {m.name!r} has no valid email ({m.email!r})')
        assert pkg.get_build_type() == 'ament_python', f'{where} {path}: build type'
        assert pkg.licenses, f'{where} {path}: no license'

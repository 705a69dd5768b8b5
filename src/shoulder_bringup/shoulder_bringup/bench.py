"""
bench: measure the stack against its floor, in one run on one machine.

    ros2 run shoulder_bringup bench [--output-dir DIR] [--repeat N] [--quick] [--netns]

Prints a table and writes DIR/bench.json and DIR/bench_latency.png: the bare rclpy ring (the
floor), lockstep, realtime, the performance levers, realtime 1 kHz beside the viewer bridge
(without it, alone, with a connected client: its CPU share), the loop in one process, the
composed process beside the separate ones (shoulder_bringup.bench_composed), the library's
per-call costs, scaling and (with --netns) the loop across a network link. Each figure is
the median of --repeat runs, with min and max. See docs/benchmarks.md.
"""
from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import re
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np

from shoulder_contract import contract

PID_LINE = re.compile(r'started (\S+) \(pid (\d+)\)')
CLK_TCK = os.sysconf('SC_CLK_TCK')


# ------------------------------------------------------------------ helpers
def summary(values) -> dict:
    """{'median', 'min', 'max', 'runs'} of the finite values (None when there are none)."""
    v = [float(x) for x in values if x is not None and np.isfinite(x)]
    if not v:
        return {'median': None, 'min': None, 'max': None, 'runs': []}
    return {'median': statistics.median(v), 'min': min(v), 'max': max(v), 'runs': v}


def fmt(s: dict, unit: str = '', digits: int = 0) -> str:
    if s.get('median') is None:
        return 'n/a'
    f = f'{{:.{digits}f}}'
    return (f'{f.format(s["median"])}{unit} ({f.format(s["min"])}..{f.format(s["max"])})')


def cpu_seconds(pid: int) -> float | None:
    try:
        with open(f'/proc/{pid}/stat') as f:
            fields = f.read().rsplit(')', 1)[1].split()
    except (OSError, IndexError):
        return None
    return (int(fields[11]) + int(fields[12])) / CLK_TCK     # utime, stime (fields 14, 15)


def rss_kb(pid: int) -> int | None:
    try:
        with open(f'/proc/{pid}/status') as f:
            for line in f:
                if line.startswith('VmRSS:'):
                    return int(line.split()[1])
    except (OSError, ValueError, IndexError):
        return None
    return None


class CpuWatch:
    """Samples utime+stime of pids every 0.2 s in a thread; share = cpu / wall seen."""

    def __init__(self):
        self.first: dict[str, tuple[float, float]] = {}
        self.last: dict[str, tuple[float, float]] = {}
        self.pids: dict[str, int] = {}
        self.rss: dict[str, list[tuple[float, int]]] = {}
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def add(self, name: str, pid: int):
        self.pids[name] = pid

    def _run(self):
        while not self.stop.wait(0.2):
            for name, pid in list(self.pids.items()):
                c = cpu_seconds(pid)
                if c is None:
                    continue
                now = time.monotonic()
                self.first.setdefault(name, (now, c))
                self.last[name] = (now, c)
                r = rss_kb(pid)
                if r is not None:
                    self.rss.setdefault(name, []).append((now, r))

    def rss_growth(self) -> dict[str, dict]:
        """Resident memory [kB] of each process a quarter into its life and at the end."""
        out = {}
        for name, v in self.rss.items():
            if len(v) >= 4:
                t0, t1 = v[0][0], v[-1][0]
                quarter = next(r for t, r in v if t >= t0 + 0.25 * (t1 - t0))
                out[name] = {'rss_quarter_kb': quarter, 'rss_end_kb': v[-1][1],
                             'growth_kb': v[-1][1] - quarter}
        return out

    def shares(self) -> dict[str, float]:
        self.stop.set()
        self.thread.join()
        out = {}
        for name, (t1, c1) in self.last.items():
            t0, c0 = self.first[name]
            if t1 > t0:
                out[name] = (c1 - c0) / (t1 - t0)
        return out


def lock_domain():
    from shoulder_contract.domains import allocate_domain_id
    return allocate_domain_id()


def ros_env(domain: int) -> dict:
    from shoulder_contract.domains import isolated_env
    env = isolated_env(os.environ, domain)
    env['PYTHONUNBUFFERED'] = '1'
    return env


# ------------------------------------------------------------------ (1) ring
def fifo(priority: int):
    """preexec_fn: the child (and every thread it starts) at SCHED_FIFO priority."""
    def set_fifo():
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    return set_fifo


def run_ring(executor: str, loops: int, workdir: str, priority: int = 0) -> dict:
    domain, lock = lock_domain()
    env = ros_env(domain)
    out = os.path.join(workdir, f'ring_{executor}_{priority}.json')
    cmd = [sys.executable, '-m', 'shoulder_bringup.bench_ring']
    pre = fifo(priority) if priority else None
    try:
        relays = [subprocess.Popen(cmd + ['relay', '--index', str(i), '--executor', executor],
                                   env=env, start_new_session=True, stdin=subprocess.DEVNULL,
                                   preexec_fn=pre)
                  for i in (1, 2)]
    except (OSError, subprocess.SubprocessError) as exc:
        lock.close()
        return {'error': f'cannot start the ring at SCHED_FIFO {priority}: {exc}'}
    try:
        rc = subprocess.run(cmd + ['source', '--executor', executor, '--loops', str(loops),
                                   '--out', out], env=env, timeout=120,
                            preexec_fn=pre).returncode
        if rc != 0:
            return {'error': f'ring source exited with {rc}'}
        with open(out) as f:
            return json.load(f)
    except subprocess.TimeoutExpired:
        return {'error': 'ring timed out'}
    finally:
        stop_processes(relays)
        lock.close()


def stop_processes(procs, timeout: float = 5.0):
    for p in procs:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGINT)
    end = time.monotonic() + timeout
    for p in procs:
        try:
            p.wait(timeout=max(0.1, end - time.monotonic()))
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()


# ------------------------------------------------------------------ (2, 3, 6) bringup runs
def bringup_cmd(args: list[str]) -> list[str]:
    from shoulder_bringup.children import executable
    return [executable('shoulder_bringup', 'bringup')] + args


def separate_by_default(args: list[str]) -> bool:
    """
    Return True if bringup with args would compose by default but bench means separate.

    Asks cli's rule on the parsed flags, not parse_args: that refuses the flags which need
    --separate in realtime (--one-control-process, the levers' rows) before bench adds it.
    """
    from shoulder_bringup import cli
    return cli.composed_by_default(cli.parser().parse_args(args))


def run_bringup(workdir: str, name: str, extra: list[str], *,
                namespace: str = '/shoulder', domain=None, timeout: float = 300.0,
                wrap: list[str] | None = None, on_line=None) -> dict:
    """
    One bringup run; returns run.json's plant figures and the CPU shares.

    on_line(line): called with each line bringup prints, from a reader thread.
    """
    own_lock = None
    if domain is None:
        domain, own_lock = lock_domain()
    out = os.path.join(workdir, name)
    if separate_by_default(extra):
        extra = extra + ['--separate']     # bench's separate-process rows stay separate
    cmd = (wrap or []) + bringup_cmd(['--scenario', 'free_motion', '--no-report',
                                      '--domain-id', str(domain), '--output-dir', out,
                                      '--namespace', namespace] + extra)
    env = ros_env(domain)
    cpu = CpuWatch()
    try:
        with open(os.path.join(workdir, f'{name}.log'), 'w') as log:
            proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                    env=env, text=True, start_new_session=True)
            lines = []

            def reader():
                for line in proc.stdout:
                    log.write(line)
                    lines.append(line)
                    m = PID_LINE.search(line)
                    if m:
                        cpu.add(m.group(1), int(m.group(2)))
                    if on_line is not None:
                        on_line(line)
            t = threading.Thread(target=reader, daemon=True)
            t.start()
            end = time.monotonic() + timeout
            while proc.poll() is None:
                if time.monotonic() > end:
                    stop_processes([proc])
                    return {'error': f'{name}: timeout'}
                time.sleep(0.05)
            t.join(timeout=5.0)
        if proc.returncode != 0:
            return {'error': f'{name}: bringup exited with {proc.returncode}: '
                             + ''.join(lines[-3:]).strip()}
        with open(os.path.join(out, 'run.json')) as f:
            run = json.load(f)
        shares = cpu.shares()
        from shoulder_bringup.bench_composed import composition_figures
        return (plant_figures(run['plant'])
                | {'cpu_share': shares, 'memory': cpu.rss_growth(),
                   'composition': composition_figures(os.path.join(out, 'logs', 'composed.log'))})
    finally:
        if not cpu.stop.is_set():
            cpu.shares()
        if own_lock is not None:
            own_lock.close()


def hardware_run(workdir: str, name: str, flags: list[str], duration: float,
                 timeout: float = 120.0, driver: tuple[str, list[str]] | None = None) -> dict:
    """
    Hardware mode: driver_template (fake_hardware, 1 kHz) + `bringup --no-plant`.

    The driver runs as its own process (as on the machine's real-time computer); bringup
    starts the estimator, controller and recorder, sends the scenario's reference, and is
    stopped with SIGINT (its normal end in hardware mode) `duration` s after the controller
    accepted the reference. The figures are the driver's own counts and latencies, from its
    last /diagnostics in the recording. With --rt-priority the driver gets the same priority
    (and CPU 0 with --pin-cpus). driver: (its process's name, argv) instead of the template
    (bench_composed: the composed driver process, with bringup --compose).
    """
    from shoulder_bringup.children import executable
    domain, lock = lock_domain()
    out = os.path.join(workdir, name)
    env = ros_env(domain)
    drv_params = ['-p', 'fake_hardware:=true', '-p', 'rate_hz:=1000.0']
    if '--rt-priority' in flags:
        drv_params += ['-p', f'sched_priority:={flags[flags.index("--rt-priority") + 1]}']
    if '--pin-cpus' in flags:
        drv_params += ['-p', 'cpu_affinity:=[0]']
    cpu = CpuWatch()
    procs = []
    try:
        with open(os.path.join(workdir, f'{name}_driver.log'), 'w') as dlog, \
                open(os.path.join(workdir, f'{name}.log'), 'w') as blog:
            drv_name, drv_argv = driver or ('driver', [
                executable('shoulder_hardware', 'driver_template'), '--ros-args',
                '-r', f'__ns:={contract.DEFAULT_NAMESPACE}'] + drv_params)
            drv = subprocess.Popen(drv_argv, stdout=dlog, stderr=subprocess.STDOUT, env=env,
                                   text=True, start_new_session=True)
            procs.append(drv)
            cpu.add(drv_name, drv.pid)
            br = subprocess.Popen(bringup_cmd(['--no-plant', '--send-reference', '--no-report',
                                               '--scenario', 'free_motion', '--domain-id',
                                               str(domain), '--output-dir', out] + flags),
                                  stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env,
                                  text=True, start_new_session=True)
            procs.append(br)
            accepted = threading.Event()

            def reader():
                for line in br.stdout:
                    blog.write(line)
                    m = PID_LINE.search(line)
                    if m:
                        cpu.add(m.group(1), int(m.group(2)))
                    if 'accepted' in line:
                        accepted.set()
            t = threading.Thread(target=reader, daemon=True)
            t.start()
            end = time.monotonic() + timeout
            while not accepted.is_set():
                if time.monotonic() > end or br.poll() is not None or drv.poll() is not None:
                    why = ('bringup exited' if br.poll() is not None else
                           f'{drv_name} exited' if drv.poll() is not None else 'timeout')
                    return {'error': f'{name}: the controller did not accept the reference '
                                     f'({why})'}
                time.sleep(0.05)
            time.sleep(duration)
            stop_processes([br], timeout=30.0)
            stop_processes([drv], timeout=10.0)
            t.join(timeout=5.0)
        shares = cpu.shares()
        d = driver_figures(os.path.join(out, 'recording.mcap'))
        if d is None:
            return {'error': f'{name}: no driver diagnostics in the recording'}
        from shoulder_bringup.bench_composed import composition_figures
        return (plant_figures({**d, 'steps': d.get('samples')})
                | {'cpu_share': shares, 'composition': composition_figures(
                    os.path.join(workdir, f'{name}_driver.log'))})
    finally:
        stop_processes([p for p in procs if p.poll() is None])
        if not cpu.stop.is_set():
            cpu.shares()
        lock.close()


def driver_figures(recording: str) -> dict | None:
    """Return the driver's last /diagnostics values in a recording as numbers (None: none)."""
    from shoulder_bringup.monitor import json_value
    from shoulder_bringup.recording import read_recording
    last = None
    for topic, msgs in read_recording(recording).items():
        if topic.endswith('diagnostics'):
            for _, m in msgs:
                for st in m.status:
                    if st.name.endswith('/driver'):
                        last = {kv.key: kv.value for kv in st.values}
    if last is None:
        return None
    d = {k: _number(json_value(v)) for k, v in last.items()}
    d = {k: v for k, v in d.items() if v is not None}
    d['wall_time'] = None
    return d


def _number(v):
    """Return a number as float; anything else (bool, str, None) as None."""
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None


def plant_figures(p: dict) -> dict:
    """Return bench's figures from the plant's final diagnostics values (run.json 'plant')."""
    samples = p.get('samples') or p.get('steps')
    res = {'steps': p.get('steps'), 'wall_time': p.get('wall_time'),
           'steps_per_s': p['steps'] / p['wall_time'] if p.get('wall_time') else None,
           'real_time_factor': p.get('real_time_factor'),
           'loop_rate_hz': p.get('loop_rate_hz'), 'late': p.get('late'),
           'samples': samples, 'safe_state_entries': p.get('guard_safe_entries'),
           'answered': p['answered'] / samples if samples and 'answered' in p else None,
           'in_period': (p['answered_in_period'] / samples
                         if samples and 'answered_in_period' in p else None)}
    for q in ('median', 'p90', 'p99', 'max'):
        res[f'latency_{q}_ms'] = _number(p.get(f'latency_{q}_ms'))
    return res


def parallel_shoulders(workdir: str, n: int, duration: float, args: list[str] | None = None,
                       label: str = 'parallel') -> list[dict]:
    """Run n shoulders at once (default lockstep, no recorder), /shoulder_i each in its domain."""
    results: list[dict] = [{} for _ in range(n)]
    args = args or ['--mode', 'lockstep', '--no-record']

    def one(i):
        results[i] = run_bringup(workdir, f'{label}{n}_{i + 1}',
                                 args + ['--duration', str(duration)],
                                 namespace=f'/shoulder_{i + 1}')
    threads = [threading.Thread(target=one, args=(i,)) for i in range(n)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return results


# ------------------------------------------------------------------ (4) in process
def in_process_steps(duration: float, rate: float = 1000.0) -> dict:
    """Return the closed loop with library calls only; steps/s of wall time."""
    from shoulder_description import load_parameters
    from shoulder_impedance.controller import ImpedanceController, target_from_parameters
    from shoulder_kinematics.rotation import base_from_generalized_torque
    from shoulder_kinematics.estimator import PlausibleEstimator
    from shoulder_sim.plant import PlantSimulator
    from shoulder_kinematics.dynamics import hold_force
    from shoulder_bringup.scenario import load_scenario
    from shoulder_sim.torque_pulses import pulses_torque

    params = load_parameters()
    sc = load_scenario('free_motion', angle_limits=params.angle_limits)
    target = target_from_parameters(sc.natural_frequency_hz, sc.damping_ratio,
                                    sc.desired_inertia)
    ctl = ImpedanceController(params, target)
    period_ns = int(round(1e9 / rate))
    dt = period_ns * 1e-9
    ctl.set_reference(list(JOINTS), [(int(round(w.time * 1e9)), list(w.position), [])
                                     for w in sc.waypoints])
    sim = PlantSimulator(params, noise=sc.noise_enabled, seed=sc.noise_seed)
    sim.forces = hold_force(params, sim.theta)
    est = PlausibleEstimator(params, 250.0)     # the fk_estimator node's default cutoff
    steps = int(round(duration * rate))
    t0 = time.perf_counter()
    for k in range(steps):
        tau_gen = np.array(pulses_torque(sc.pulses, k * dt))
        s = sim.sense()
        e = est.update(k * period_ns, s.lengths)
        tau_base = base_from_generalized_torque(sim.theta, tau_gen)
        r = ctl.step(k * period_ns, e.theta, e.theta_dot, tau_base, s.forces)
        sim.step(r.forces, tau_gen, dt)
    wall = time.perf_counter() - t0
    return {'steps': steps, 'wall_time': wall, 'steps_per_s': steps / wall,
            'real_time_factor': duration / wall}


JOINTS = contract.JOINT_NAMES


# ------------------------------------------------------------------ (5) library
def library(quick: bool) -> list[dict]:
    from shoulder_description import load_parameters
    from shoulder_kinematics.benchmark import library_costs
    costs = library_costs(load_parameters(), calls=200 if quick else 2000,
                          repeat=3 if quick else 15)
    return [{'name': n, 'median_us': m, 'p90_us': p} for n, m, p in costs['rows']]


# ------------------------------------------------------------------ main
# (label, bringup flags) of the levers section; a leading 'lockstep' means a lockstep run
RT_PRIORITY = 50
_RT = ['--rt-priority', str(RT_PRIORITY)]
LEVERS = (
    ('one_process', ['--one-control-process']),
    ('fifo', _RT),
    ('fifo_one_process_pinned', _RT + ['--one-control-process', '--pin-cpus']),
    ('fifo_one_process_pinned_no_recorder',
     _RT + ['--one-control-process', '--pin-cpus', '--no-record']),
    ('lockstep_fifo_one_process', ['lockstep'] + _RT + ['--one-control-process']),
)


VIEW_LINE = re.compile(r'viewer: open (ws://\S+)')
# what the bench's client subscribes to: the 3D content and the fastest contract topics
VIEW_TOPICS = ('/tf', '/shoulder/viewer/scene', '/shoulder/platform_state',
               '/shoulder/actuator_states', '/shoulder/actuator_commands')


class ViewClient:
    """
    A Foxglove client of bringup --view (shoulder_viewer.probe), in its own thread.

    Connects when bringup prints the viewer's address (`on_line`), subscribes to VIEW_TOPICS and
    reads until the viewer stops; `received` counts the messages.
    """

    def __init__(self):
        self.received = 0
        self.error = ''
        self._thread = None

    def on_line(self, line: str) -> None:
        m = VIEW_LINE.search(line)
        if m and self._thread is None:
            self._thread = threading.Thread(target=self._run, args=(m.group(1),), daemon=True)
            self._thread.start()

    def _run(self, url: str) -> None:
        from shoulder_viewer.probe import Data, Probe
        try:
            probe = Probe(url)
            probe.wait_channels(VIEW_TOPICS, 30.0)
            probe.subscribe(VIEW_TOPICS)
            while True:
                got = probe.recv(1.0)
                if isinstance(got, Data):
                    self.received += 1
        except Exception as exc:   # noqa: BLE001 - the viewer stopping ends the client
            if not self.received:
                self.error = f'{type(exc).__name__}: {exc}'

    def join(self) -> dict:
        if self._thread is not None:
            self._thread.join(timeout=10.0)
        return {'received': self.received,
                **({'error': f'view client: {self.error or "never connected"}'}
                   if not self.received else {})}


def loop_summary(x: dict) -> str:
    """One log line of a closed-loop entry."""
    return (f'{fmt(x["achieved_hz"], " Hz")}, answered {fmt(x["answered"], "", 3)}, latency '
            f'median {fmt(x["latency_median_ms"], " ms", 2)}')


def realtime_entry(runs: list[dict], rate: float, duration: float) -> dict:
    """bench.json's entry for realtime runs at one rate."""
    good = [r for r in runs if 'error' not in r]
    cpu_names = sorted({n for r in good for n in r.get('cpu_share', {})})
    return {
        'rate_hz': rate, 'duration': duration,
        'achieved_hz': collect(runs, 'loop_rate_hz'),
        'answered': collect(runs, 'answered'), 'in_period': collect(runs, 'in_period'),
        'safe_state_entries': collect(runs, 'safe_state_entries'),
        **{f'latency_{q}_ms': collect(runs, f'latency_{q}_ms')
           for q in ('median', 'p90', 'p99', 'max')},
        'cpu_share': {n: summary([r['cpu_share'].get(n) for r in good]) for n in cpu_names},
        'errors': errors(runs)}


def collect(runs: list[dict], key: str) -> dict:
    return summary([r.get(key) for r in runs if 'error' not in r])


def errors(runs: list[dict]) -> list[str]:
    return [r['error'] for r in runs if 'error' in r]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='bench', description=__doc__.split('\n')[1])
    ap.add_argument('--output-dir', default='out/bench')
    ap.add_argument('--repeat', type=int, default=2, help='runs per figure (default 2)')
    ap.add_argument('--quick', action='store_true',
                    help='short runs, one repeat, no scaling beyond 2 shoulders (for tests)')
    ap.add_argument('--netns', action='store_true',
                    help='also the realtime loop across two network namespaces (root)')
    ap.add_argument('--growth', type=float, default=0.0, metavar='S',
                    help='also one realtime 1 kHz run of S seconds (e.g. 60) with the best '
                         'lever (fifo_one_process_pinned, recorder on): its figures beside the '
                         "short run, and each process's resident memory a quarter into the "
                         'run and at its end')
    ap.add_argument('--only',
                    default='ring,lockstep,realtime,levers,view,hardware,inprocess,composed,'
                            'library,scaling',
                    help='comma-separated sections to run')
    a = ap.parse_args(argv)
    if a.repeat < 1:
        ap.error('--repeat must be >= 1')
    rep = 1 if a.quick else a.repeat
    sections = set(a.only.split(','))
    out_dir = os.path.abspath(a.output_dir)
    os.makedirs(out_dir, exist_ok=True)
    work = tempfile.mkdtemp(prefix='bench_', dir=out_dir)
    t_start = time.monotonic()
    res: dict = {'date': datetime.datetime.now().astimezone().isoformat(timespec='seconds'),
                 'machine': {'cpus': os.cpu_count(), 'processor': _cpu_model(),
                             'kernel': platform.release(), 'python': platform.python_version(),
                             'load_average_at_start': os.getloadavg()},
                 'repeat': rep, 'quick': a.quick}
    dur_lock, dur_rt = (2.0, 3.0) if a.quick else (5.0, 10.0)
    loops = 500 if a.quick else 3000

    def log(text):
        print(f'bench [{time.monotonic() - t_start:6.1f} s] {text}', flush=True)

    if 'ring' in sections:
        res['ring'] = {}
        # the floor at normal priority (both executors), and at the priority of the
        # --rt-priority levers (their ratio is taken to it: SCHED_FIFO is not disturbed by
        # the rest of the machine's load, the bare ring at normal priority is)
        for ex in ('events', 'single_threaded', 'events_fifo'):
            kind, prio = ('events', RT_PRIORITY) if ex == 'events_fifo' else (ex, 0)
            runs = [run_ring(kind, loops, work, prio) for _ in range(rep)]
            good = [r for r in runs if 'error' not in r]
            periods = np.concatenate([r['periods_us'] for r in good]) if good else np.array([])
            res['ring'][ex] = {
                'loops_per_s': collect(runs, 'loops_per_s'), 'errors': errors(runs),
                'period_us': ({'median': float(np.median(periods)),
                               'p99': float(np.percentile(periods, 99)),
                               'max': float(periods.max())} if periods.size else {}),
                '_periods_us': periods.tolist()}
            log(f'ring {ex}: {fmt(res["ring"][ex]["loops_per_s"], " loops/s")}')
    floor = (res.get('ring', {}).get('events', {}).get('loops_per_s', {}).get('median'))
    floor_fifo = (res.get('ring', {}).get('events_fifo', {}).get('loops_per_s', {})
                  .get('median'))

    if 'lockstep' in sections:
        res['lockstep'] = {}
        for label, extra in (('with_recorder', []), ('without_recorder', ['--no-record'])):
            runs = [run_bringup(work, f'lockstep_{label}_{i}',
                                ['--mode', 'lockstep', '--duration', str(dur_lock)] + extra)
                    for i in range(rep)]
            s = collect(runs, 'steps_per_s')
            res['lockstep'][label] = {
                'steps_per_s': s, 'real_time_factor': collect(runs, 'real_time_factor'),
                'ratio_to_ring': (s['median'] / floor if floor and s['median'] else None),
                'duration': dur_lock, 'errors': errors(runs)}
            log(f'lockstep {label}: {fmt(s, " steps/s")}')

    if 'realtime' in sections:
        res['realtime'] = {}
        for rate in (1000, 500):
            runs = [run_bringup(work, f'realtime_{rate}_{i}',
                                ['--mode', 'realtime', '--rate', str(rate),
                                 '--duration', str(dur_rt)])
                    for i in range(rep)]
            res['realtime'][str(rate)] = realtime_entry(runs, rate, dur_rt)
            log(f'realtime {rate} Hz: {loop_summary(res["realtime"][str(rate)])}')

    if 'levers' in sections:
        # each lever alone and combined, realtime 1 kHz (recorder on unless said), and the
        # lockstep with the recorder; LEVERS documents the flags
        res['levers'] = {}
        dur_lv = 3.0 if a.quick else 6.0
        for label, extra in LEVERS:
            if extra[:1] == ['lockstep']:
                args_ = ['--mode', 'lockstep', '--duration', str(dur_lock)] + extra[1:]
            else:
                args_ = ['--mode', 'realtime', '--rate', '1000', '--duration', str(dur_lv)] + extra
            runs = [run_bringup(work, f'lever_{label}_{i}', args_) for i in range(rep)]
            if extra[:1] == ['lockstep']:
                st = collect(runs, 'steps_per_s')
                ref = floor_fifo if '--rt-priority' in extra else floor
                res['levers'][label] = {
                    'flags': extra[1:], 'steps_per_s': st,
                    'ratio_to_ring': (st['median'] / ref if ref and st['median'] else None),
                    'ring': 'events_fifo' if '--rt-priority' in extra else 'events',
                    'duration': dur_lock, 'errors': errors(runs)}
                log(f'lever {label}: {fmt(st, " steps/s")}')
            else:
                res['levers'][label] = {'flags': extra, **realtime_entry(runs, 1000, dur_lv)}
                log(f'lever {label}: {loop_summary(res["levers"][label])}')

    if 'view' in sections:
        # realtime 1 kHz with the recorder and the best lever (the loop at SCHED_FIFO, the
        # viewer at normal priority, as on the real machine): no viewer, the viewer alone, a
        # client connected
        res['view'] = {}
        dur_v = 3.0 if a.quick else 6.0
        args_ = (['--mode', 'realtime', '--rate', '1000', '--duration', str(dur_v)]
                 + dict(LEVERS)['fifo_one_process_pinned'])
        for label in ('no_viewer', 'viewer', 'viewer_with_client'):
            runs = []
            for i in range(rep):
                client = ViewClient() if label == 'viewer_with_client' else None
                extra = [] if label == 'no_viewer' else ['--view', '--view-port', '0']
                run = run_bringup(work, f'view_{label}_{i}', args_ + extra,
                                  on_line=client.on_line if client else None)
                if client is not None:
                    got = client.join()
                    run = {**run, 'client_received': got['received']}
                    if 'error' in got and 'error' not in run:
                        run['error'] = got['error']
                runs.append(run)
            res['view'][label] = {**realtime_entry(runs, 1000, dur_v),
                                  **({'client_received': collect(runs, 'client_received')}
                                     if label == 'viewer_with_client' else {})}
            log(f'view {label}: {loop_summary(res["view"][label])}')

    if 'hardware' in sections:
        # the same at the hardware side of hardware mode: a driver at 1 kHz
        res['hardware'] = {}
        dur_hw = 3.0 if a.quick else 5.0
        for label, flags in (('default', []), ('fifo_one_process_pinned',
                                               dict(LEVERS)['fifo_one_process_pinned'])):
            runs = [hardware_run(work, f'hardware_{label}_{i}', flags, dur_hw)
                    for i in range(rep)]
            res['hardware'][label] = {'flags': flags, **realtime_entry(runs, 1000, dur_hw)}
            log(f'hardware {label}: {loop_summary(res["hardware"][label])}')

    if a.growth > 0.0:
        flags = dict(LEVERS)['fifo_one_process_pinned']
        run = run_bringup(work, 'growth', ['--mode', 'realtime', '--rate', '1000', '--duration',
                                           str(a.growth)] + flags,
                          timeout=a.growth * 3 + 120.0)
        res['growth'] = {'flags': flags, **realtime_entry([run], 1000, a.growth),
                         'memory': run.get('memory', {})}
        x = res['growth']
        log(f'growth {a.growth:g} s: {loop_summary(x)}, memory growth '
            + ', '.join(f'{n} {m["growth_kb"]} kB' for n, m in x['memory'].items()))

    if 'inprocess' in sections:
        runs = [in_process_steps(dur_lock) for _ in range(rep)]
        s = collect(runs, 'steps_per_s')
        res['inprocess'] = {'steps_per_s': s,
                            'real_time_factor': collect(runs, 'real_time_factor'),
                            'ratio_to_ring': s['median'] / floor if floor else None,
                            'duration': dur_lock}
        log(f'in process: {fmt(s, " steps/s")}')

    if 'composed' in sections:
        from shoulder_bringup import bench_composed
        res['composed'] = bench_composed.section(work, rep, a.quick, log, res)

    if 'library' in sections:
        res['library'] = library(a.quick)
        log('library costs done')

    if 'scaling' in sections:
        lengths = (1.0, 2.0) if a.quick else (2.5, 5.0, 10.0)
        res['scaling'] = {'length': [], 'shoulders': []}
        for d in lengths:
            # one run per length (the lengths themselves are the repetition: cost linear?)
            runs = [run_bringup(work, f'length_{d:g}', ['--mode', 'lockstep', '--duration',
                                                        str(d), '--no-record'])]
            res['scaling']['length'].append({
                'duration': d, 'wall_time': collect(runs, 'wall_time'),
                'wall_per_sim_s': summary([r['wall_time'] / d for r in runs
                                           if 'error' not in r]),
                'errors': errors(runs)})
            log(f'length {d:g} s: wall {fmt(res["scaling"]["length"][-1]["wall_time"], " s", 1)}')
        for n in ((1, 2) if a.quick else (1, 2, 3)):
            per = []
            errs = []
            for _ in range(rep):
                rs = parallel_shoulders(work, n, dur_lock)
                errs += errors(rs)
                per += [r['steps_per_s'] for r in rs if 'error' not in r]
            res['scaling']['shoulders'].append({'shoulders': n, 'steps_per_s_each': summary(per),
                                                'errors': errs})
            each = res['scaling']['shoulders'][-1]['steps_per_s_each']
            log(f'{n} shoulder(s): {fmt(each, " steps/s each")}')

    if a.netns:
        from shoulder_bringup import bench_netns
        runs = [bench_netns.realtime_across(work, 500, dur_rt) for _ in range(rep)]
        res['netns'] = {'rate_hz': 500, 'duration': max(dur_rt, bench_netns.SCENARIO['duration']),
                        'achieved_hz': collect(runs, 'loop_rate_hz'),
                        'answered': collect(runs, 'answered'),
                        'in_period': collect(runs, 'in_period'),
                        'safe_state_entries': collect(runs, 'safe_state_entries'),
                        **{f'latency_{q}_ms': collect(runs, f'latency_{q}_ms')
                           for q in ('median', 'p90', 'p99', 'max')},
                        'errors': errors(runs)}
        log(f'netns 500 Hz: latency median {fmt(res["netns"]["latency_median_ms"], " ms", 2)}')

    res['bench_wall_time_s'] = time.monotonic() - t_start
    plot(res, os.path.join(out_dir, 'bench_latency.png'))
    public = strip_private(res)
    with open(os.path.join(out_dir, 'bench.json'), 'w') as f:
        json.dump(public, f, indent=2)
    print(table(public))
    print(f'bench: wrote {os.path.join(out_dir, "bench.json")} and bench_latency.png '
          f'({res["bench_wall_time_s"]:.0f} s)')
    shutil.rmtree(work, ignore_errors=True) if not os.environ.get('BENCH_KEEP') else None
    return 0


def _cpu_model() -> str:
    try:
        with open('/proc/cpuinfo') as f:
            for line in f:
                if line.startswith('model name'):
                    return line.split(':', 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def strip_private(d):
    """bench.json without the raw samples (keys starting with '_'); 'runs' are kept."""
    if isinstance(d, dict):
        return {k: strip_private(v) for k, v in d.items() if not k.startswith('_')}
    if isinstance(d, list):
        return [strip_private(v) for v in d]
    return d


def plot(res: dict, path: str):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ex, r in res.get('ring', {}).items():
        if r.get('_periods_us'):
            axes[0].hist(np.array(r['_periods_us']) * 1e-3, bins=100, histtype='step',
                         label=f'ring {ex}', range=(0, 5))
    qs = ('median', 'p90', 'p99', 'max')
    runs = [(f'{rate} Hz', r) for rate, r in res.get('realtime', {}).items()]
    if 'netns' in res:
        runs.append(('500 Hz, 2 netns', res['netns']))
    for j, (label, r) in enumerate(runs):
        med = [r[f'latency_{q}_ms']['median'] or 0.0 for q in qs]
        lo = [m - (r[f'latency_{q}_ms']['min'] or m) for q, m in zip(qs, med)]
        hi = [(r[f'latency_{q}_ms']['max'] or m) - m for q, m in zip(qs, med)]
        x = np.arange(len(qs)) + 0.8 * j / max(1, len(runs)) - 0.4
        axes[1].bar(x, med, width=0.8 / max(1, len(runs)), yerr=[lo, hi], label=label,
                    align='edge')
    axes[1].set_xticks(np.arange(len(qs)), qs)
    axes[0].set_xlabel('ring period [ms]')
    axes[0].set_ylabel('count')
    axes[0].set_yscale('log')
    axes[1].set_ylabel('sensor -> command latency at the plant [ms]')
    axes[1].set_yscale('log')
    for ax in axes:
        if ax.get_legend_handles_labels()[0]:
            ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def loop_rows(title: str, x: dict, *, rate=True, safe_state=True, cpu=True) -> list:
    """Return the table rows of one closed-loop entry (realtime_entry's keys)."""
    answered = f'{fmt(x["answered"], "", 3)} / {fmt(x["in_period"], "", 3)}'
    rows = ([(f'{title}: samples/s', fmt(x['achieved_hz'], '')),
             ('  answered with their stamp / before next sample', answered)] if rate else
            [(f'{title}: answered with their stamp / before next sample', answered)])
    rows.append(('  latency median / p99 / max [ms]',
                 ' / '.join(fmt(x[k], '', 2) for k in ('latency_median_ms', 'latency_p99_ms',
                                                       'latency_max_ms'))))
    if safe_state:
        rows.append(('  safe-state entries (command watchdog)', fmt(x['safe_state_entries'])))
    if cpu:
        rows.append(('  CPU share per process', ', '.join(
            f'{n} {s["median"]:.2f}' for n, s in x.get('cpu_share', {}).items()
            if s['median'] is not None)))
    return rows


def table(r: dict) -> str:
    rows = [('what', 'measured (median (min..max))')]
    for ex, x in r.get('ring', {}).items():
        rows.append((f'bare 3-process ring, {ex} executor', fmt(x['loops_per_s'], ' loops/s')))
    for label, x in r.get('lockstep', {}).items():
        ratio = f', {x["ratio_to_ring"]:.2f} x ring' if x.get('ratio_to_ring') else ''
        rows.append((f'lockstep free_motion {label.replace("_", " ")}',
                     fmt(x['steps_per_s'], ' steps/s') + ratio))
    for rate, x in r.get('realtime', {}).items():
        rows += loop_rows(f'realtime {rate} Hz + recorder', x)
    for label, x in r.get('levers', {}).items():
        if 'steps_per_s' in x:
            ratio = f', {x["ratio_to_ring"]:.2f} x ring' if x.get('ratio_to_ring') else ''
            rows.append((f'lever {label}', fmt(x['steps_per_s'], ' steps/s') + ratio))
        else:
            rows += loop_rows(f'lever {label}', x)
    for label, x in r.get('view', {}).items():
        rows += loop_rows(f'realtime 1000 Hz fifo_one_process_pinned + recorder, '
                          f'{label.replace("_", " ")}', x)
        if 'client_received' in x:
            rows.append(('  messages the client received', fmt(x['client_received'])))
    for label, x in r.get('hardware', {}).items():
        rows += loop_rows(f'hardware mode, driver 1 kHz, {label}', x, rate=False,
                          safe_state=False)
    if 'growth' in r:
        x = r['growth']
        rows += loop_rows(f'growth run {x["duration"]:g} s (fifo_one_process_pinned)', x,
                          safe_state=False, cpu=False)
        rows.append(('  resident memory, quarter -> end [MB]', ', '.join(
            f'{n} {m["rss_quarter_kb"] / 1024:.1f} -> {m["rss_end_kb"] / 1024:.1f}'
            for n, m in x['memory'].items())))
    if 'inprocess' in r:
        x = r['inprocess']
        ratio = f', {x["ratio_to_ring"]:.2f} x ring' if x.get('ratio_to_ring') else ''
        rows.append(('same loop in one process, no DDS',
                     fmt(x['steps_per_s'], ' steps/s') + ratio))
    if 'composed' in r:
        from shoulder_bringup.bench_composed import table_rows
        rows += table_rows(r['composed'])
    for x in r.get('library', []):
        rows.append((f'  {x["name"]}', f'{x["median_us"]:.2f} us'))
    sc = r.get('scaling', {})
    for x in sc.get('length', []):
        rows.append((f'lockstep {x["duration"]:g} s simulated: wall time',
                     fmt(x['wall_time'], ' s', 1)))
    for x in sc.get('shoulders', []):
        rows.append((f'{x["shoulders"]} shoulder(s) at once: steps/s each',
                     fmt(x['steps_per_s_each'])))
    if 'netns' in r:
        rows += loop_rows('two netns (veth, UDP), realtime 500 Hz', r['netns'], cpu=False)
    for section in ('lockstep', 'realtime', 'levers', 'view', 'hardware', 'netns'):
        items = r.get(section, {})
        for key, x in ({'': items}.items() if section == 'netns' else items.items()):
            for e in x.get('errors', []) if isinstance(x, dict) else []:
                rows.append((f'ERROR {section} {key}', e[:80]))
    w = max(len(a) for a, _ in rows)
    return '\n'.join(f'| {a:<{w}} | {b} |' for a, b in rows)


if __name__ == '__main__':
    sys.exit(main())

"""
Composition: the loop's nodes in one process, a sample passed between them in process.

As ros2_control runs the hardware's read(), the controllers' update() and the hardware's
write() in one thread, a composed process runs the hardware side, the estimator and the
controller (the same node classes as under `ros2 run`) in one loop thread. A message a node
publishes on a wired topic (WIRED_TOPICS: the loop's own) is handed, as the same object, to
the subscribers of that topic in this process, in order, from a FIFO queue; every message is
also published over DDS for the world outside (the recorder, tools, tests), after the loop's
work of the sample (the outbox), so that no outside subscriber slows the loop. The hardware's
cycle timer becomes the loop's clock (LoopTimer). Outside a composed process the helpers
return plain rclpy endpoints. See docs/architecture.md ("Composition").
"""
from __future__ import annotations

from collections import deque
import gc
import time
import traceback

from shoulder_contract import contract

# the topics of the loop, passed in process between composed nodes (contract names), and /clock
# (the simulated hardware's time for the others' use_sim_time)
WIRED_TOPICS = frozenset((contract.ACTUATOR_STATES, contract.EXTERNAL_TORQUE,
                          contract.PLATFORM_STATE, contract.EXTERNAL_TORQUE_ESTIMATE,
                          contract.ACTUATOR_COMMANDS, contract.CLOCK))
# the data topics a composed node publishes through the outbox (not its diagnostics, nor the
# reference verdicts: those go out at once)
DATA_TOPICS = frozenset(t.name for t in contract.TOPICS
                        if t.name not in (contract.DIAGNOSTICS, contract.REFERENCE,
                                          contract.REFERENCE_STATUS))
# messages: beyond this many, each message put in the outbox has its oldest one published at once
# (in realtime the outbox is published between deadlines; when the loop has no slack it pays
# for its own messages as it makes them, never in a burst; about 20 samples at 10 messages each)
OUTBOX_LIMIT = 200
GRAPH_CACHE = 0.01         # [s]: a local subscription asks the graph for its publishers this often
SLICE = 0.002              # [s] wall: a run of the queue, then the loop looks at its timer
# [s] wall: the executor gets a turn at least this often, even when the loop is behind or in
# lockstep (a turn costs ~0.1 ms: after every 1 kHz iteration it would take a tenth of it)
EXECUTOR_TURN = 0.01

_bus: 'LocalBus | None' = None


def active() -> 'LocalBus | None':
    """Return the process's LocalBus when it runs composed, else None."""
    return _bus


def activate(bus: 'LocalBus | None'):
    """Make bus the process's (before its nodes are created); None ends the composition."""
    global _bus
    _bus = bus


class LocalPublisher:
    """A DDS publisher whose messages also go to the process's subscribers (wired topics)."""

    def __init__(self, bus: 'LocalBus', publisher, wired: bool, node):
        self.bus = bus
        self.node = node
        self.publisher = publisher
        self.wired = wired
        self.topic_name = publisher.topic_name
        self.sent = 0                     # messages published over DDS

    def publish(self, msg):
        self.bus.publish(self, msg)

    def get_subscription_count(self) -> int:
        """DDS subscriptions matched, plus the process's own subscribers of the topic."""
        return self.publisher.get_subscription_count() + self.bus.local_count(self.topic_name)


class LocalSubscription:
    """A subscription served by the process's publishers of its topic (no DDS reader)."""

    def __init__(self, node, topic_name: str, callback):
        self.node = node
        self.topic_name = topic_name
        self.callback = callback
        self._count = (0, -1.0)          # (publishers, when asked)

    def get_publisher_count(self) -> int:
        """
        Return the publishers of the topic in the DDS graph (this process's one included).

        The graph is asked at most every GRAPH_CACHE seconds (a query costs ~20 us; a foreign
        publisher is seen within that time).
        """
        n, when = self._count
        now = time.monotonic()
        if now - when > GRAPH_CACHE:
            n = self.node.count_publishers(self.topic_name)
            self._count = (n, now)
        return n


class StageTimes:
    """Where a composed loop's time goes: total time and count per stage (for the figures)."""

    def __init__(self):
        self.total: dict[str, float] = {}
        self.count: dict[str, int] = {}

    def add(self, stage: str, seconds: float, n: int = 1):
        self.total[stage] = self.total.get(stage, 0.0) + seconds
        self.count[stage] = self.count.get(stage, 0) + n

    def describe(self) -> str:
        """Return 'stage mean us x count' per stage, the most expensive first."""
        order = sorted(self.total, key=self.total.get, reverse=True)
        return ', '.join(f'{s} {1e6 * self.total[s] / self.count[s]:.0f} us x {self.count[s]}'
                         for s in order)


class LocalBus:
    """The in-process delivery of one composed process: subscribers, queue, outbox, counts."""

    def __init__(self):
        self.subscribers: dict[str, list[LocalSubscription]] = {}
        self.queue: deque = deque()
        self.outbox: deque = deque()
        self.timer: LoopTimer | None = None
        self.loop: CompositionLoop | None = None     # set by the node runtime
        self.delivered = 0
        self.forced_flushes = 0           # messages sent from a full outbox (no slack)
        self.stages = StageTimes()
        self.callback_errors: dict[str, int] = {}
        self.last_error = ''

    # ------------------------------------------------------------------ endpoints
    def subscribe(self, node, topic_name: str, callback) -> LocalSubscription:
        sub = LocalSubscription(node, topic_name, callback)
        sub.stage = f'{node.get_name()} on {topic_name.rsplit("/", 1)[-1]}'
        self.subscribers.setdefault(topic_name, []).append(sub)
        return sub

    def unsubscribe(self, sub: LocalSubscription) -> bool:
        subs = self.subscribers.get(sub.topic_name, [])
        if sub in subs:
            subs.remove(sub)
            return True
        return False

    def local_count(self, topic_name: str) -> int:
        return len(self.subscribers.get(topic_name, ()))

    def local_subscriptions(self, node) -> list[LocalSubscription]:
        return [s for subs in self.subscribers.values() for s in subs if s.node is node]

    # ------------------------------------------------------------------ delivery
    def publish(self, pub: LocalPublisher, msg):
        if pub.wired:
            self.queue.append((pub.topic_name, msg))
        self.outbox.append((pub, msg))
        if len(self.outbox) > OUTBOX_LIMIT:
            self.forced_flushes += 1
            self.flush(limit=len(self.outbox) - OUTBOX_LIMIT)

    def flush(self, until: float | None = None, limit: int | None = None):
        """
        Publish the outbox over DDS, in the order the messages were published.

        until: a time.monotonic() after which no further message is begun (at least one is
        published); limit: at most this many; None: all. A publisher never waits for its
        readers: its history (contract.PUBLISH_QOS) holds what a reader that falls behind
        (the recorder) has not read yet.
        """
        out = self.outbox
        begin = time.perf_counter()
        n = 0
        while out and (limit is None or n < limit):
            pub, msg = out.popleft()
            pub.publisher.publish(msg)
            pub.sent += 1
            n += 1
            if until is not None and time.monotonic() >= until:
                break
        if n:
            self.stages.add('dds_publish', time.perf_counter() - begin, n)

    def run(self, budget: float | None = None, flush: bool = True) -> bool:
        """
        Deliver the queue in order (a delivery may publish more), then flush the outbox.

        budget [s] wall: stop after it (the executor gets a turn), else until the queue is
        empty. flush False: leave the outbox for later (the realtime loop publishes it in
        the time before the next deadline). A subscriber that raises is counted and logged;
        the others still get the message. Returns True when the queue is empty.
        """
        end = None if budget is None else time.monotonic() + budget
        q = self.queue
        while q:
            topic, msg = q.popleft()
            for sub in self.subscribers.get(topic, ()):
                begin = time.perf_counter()
                try:
                    sub.callback(msg)
                except Exception as exc:  # noqa: BLE001 - counted, reported, the loop goes on
                    self.callback_failed(sub, topic, exc)
                self.stages.add(sub.stage, time.perf_counter() - begin)
            self.delivered += 1
            if end is not None and time.monotonic() > end:
                break
        if flush:
            self.flush()
        return not q

    def callback_failed(self, sub: LocalSubscription, topic: str, exc: Exception):
        name = sub.node.get_fully_qualified_name()
        n = self.callback_errors.get(name, 0) + 1
        self.callback_errors[name] = n
        self.last_error = (f'{name}: its callback on {topic} raised {type(exc).__name__}: '
                           f'{exc} (message dropped; {n} so far)')
        if n == 1 or n % 1000 == 0:
            sub.node.get_logger().error(self.last_error + '\n' + traceback.format_exc())


class LoopTimer:
    """The hardware's cycle timer in a composed process: run by CompositionLoop at deadlines."""

    def __init__(self, period: float, callback):
        self.period = float(period)
        self.callback = callback
        self.next = time.monotonic() + self.period
        self.canceled = False

    def cancel(self):
        self.canceled = True

    def reset(self):
        self.canceled = False
        self.next = time.monotonic() + self.period

    def is_canceled(self) -> bool:
        return self.canceled


class ComposableNode:
    """
    Mixin (first among the bases) of a node class that may run composed.

    Outside a composed process it changes nothing. Composed, a publisher of a contract data
    topic (DATA_TOPICS) publishes through the LocalBus (to the process's subscribers of a wired
    topic, and over DDS after the loop's work), and a subscription to a wired topic, /clock
    included (rclpy's TimeSource creates it for use_sim_time), is served in process instead of
    by a DDS reader.
    """

    def create_publisher(self, msg_type, topic, qos_profile, **kwargs):
        pub = super().create_publisher(msg_type, topic, qos_profile, **kwargs)
        bus = active()
        if bus is None or topic not in DATA_TOPICS:
            return pub
        return LocalPublisher(bus, pub, topic in WIRED_TOPICS, self)

    def create_subscription(self, msg_type, topic, callback, qos_profile, **kwargs):
        bus = active()
        if bus is None or topic not in WIRED_TOPICS:
            return super().create_subscription(msg_type, topic, callback, qos_profile, **kwargs)
        return bus.subscribe(self, self.resolve_topic_name(topic), callback)

    def destroy_subscription(self, subscription) -> bool:
        if isinstance(subscription, LocalSubscription):
            bus = active()
            return bus is not None and bus.unsubscribe(subscription)
        return super().destroy_subscription(subscription)


def cycle_timer(node, period: float, callback):
    """Create the hardware's cycle timer (the loop's clock when composed)."""
    bus = active()
    if bus is None:
        return node.create_timer(period, callback)
    if bus.timer is not None:
        raise RuntimeError('a composed process runs one hardware cycle (a second cycle timer '
                           f'from {node.get_fully_qualified_name()})')
    bus.timer = LoopTimer(period, callback)
    return bus.timer


def local_subscriptions(node) -> list[LocalSubscription]:
    """Return the node's in-process subscriptions (none outside a composed process)."""
    bus = active()
    return [] if bus is None else bus.local_subscriptions(node)


SPIN_GUARD = 0.0003        # [s]: the executor's wait ends this long before a deadline
KEEP = 4000                # iterations kept for the work-time figures


class CompositionLoop:
    """
    The loop thread of a composed process: deadlines, the queue, then the executor.

    At each deadline of the hardware's LoopTimer it runs the cycle (write, read, publish)
    and the queue it fills (estimate, control, the command back to the hardware); the
    outbox goes out over DDS in the time left before the next deadline. A deadline passed
    by more than a period is skipped and counted (missed), an iteration that ends after the
    next deadline is an overrun. Without a timer (lockstep: the hardware steps on the
    command) it runs the queue in slices of SLICE seconds. The executor runs the nodes'
    other callbacks (timers, services, references, parameters) in the time left before the
    next deadline (never past it unless a callback itself is long) and, when there is none,
    at least every EXECUTOR_TURN seconds.
    """

    def __init__(self, bus: LocalBus, executor, should_stop):
        self.bus = bus
        self.executor = executor
        self.should_stop = should_stop
        self.iterations = 0
        self.missed = 0
        self.overruns = 0
        self.turns = 0                              # executor.spin_once calls
        self.last_turn = time.monotonic()
        self.work: deque = deque(maxlen=KEEP)       # [s] per iteration: cycle + queue + outbox
        self.window = dict.fromkeys(self.totals(), 0)   # the totals at the last report

    def run(self):
        # what start-up made stays: the collector no longer walks it in the loop's time
        gc.collect()
        gc.freeze()
        bus = self.bus
        while not self.should_stop():
            t = bus.timer
            now = time.monotonic()
            if t is not None and not t.canceled and now >= t.next:
                self.iteration(t, now)
                self.starved()
            elif bus.queue:
                bus.run(SLICE)
                self.starved()
            elif bus.outbox and t is not None and not t.canceled:
                # DDS after the loop's work: in the time left before the next deadline
                bus.flush(until=t.next - SPIN_GUARD)
            else:
                bus.flush()             # what the executor's callbacks published meanwhile
                wait = 0.1 if t is None or t.canceled else t.next - now
                if wait > SPIN_GUARD:
                    self.spin(wait - SPIN_GUARD)
                else:
                    time.sleep(max(0.0, wait))

    def starved(self):
        """
        Give the executor its turn if it had none for EXECUTOR_TURN.

        Diagnostics, parameters and references are never starved by a loop that is behind.
        """
        if time.monotonic() - self.last_turn >= EXECUTOR_TURN:
            begin = time.perf_counter()           # the executor's turn in the loop's time
            self.spin(0.0)
            self.bus.stages.add('executor turn', time.perf_counter() - begin)

    def spin(self, timeout: float):
        self.turns += 1
        self.executor.spin_once(timeout_sec=timeout)
        self.last_turn = time.monotonic()

    def iteration(self, t: LoopTimer, now: float):
        late = now - t.next
        if late >= t.period:
            skipped = int(late // t.period)
            self.missed += skipped
            t.next += skipped * t.period
        t.next += t.period
        start = time.monotonic()
        t.callback()
        self.bus.stages.add('hardware cycle', time.monotonic() - start)
        self.bus.run(flush=False)
        end = time.monotonic()
        self.work.append(end - start)
        self.iterations += 1
        if end > t.next:
            self.overruns += 1

    def totals(self) -> dict:
        """Return the loop's counts since it started (status() reports their increase)."""
        return {'iterations': self.iterations, 'missed': self.missed,
                'overruns': self.overruns, 'errors': sum(self.bus.callback_errors.values()),
                'forced': self.bus.forced_flushes}

    def summary_line(self) -> str:
        """Return the loop's summary since it started (logged at its end; bench reads it)."""
        _, text, v = self.status(since_start=True)
        return (f'composition: {text}; work per iteration median {v["work_median_ms"]} ms, '
                f'p99 {v["work_p99_ms"]} ms, max {v["work_max_ms"]} ms; executor turns '
                f'{v["executor_turns"]}; mean per stage: {v["stages"]}')

    def status(self, since_start: bool = False) -> tuple[int, str, dict]:
        """
        Return (level, message, values) for /diagnostics (0 OK, 1 WARN, 2 ERROR).

        The level and message count what happened since the last report (since_start: since
        the loop started, for the summary at its end).
        """
        totals = self.totals()
        w = dict.fromkeys(totals, 0) if since_start else self.window
        new = {k: v - w[k] for k, v in totals.items()}
        if not since_start:
            self.window = totals
        errors = totals['errors']
        work = sorted(1e3 * x for x in self.work)
        values = {'iterations': self.iterations, 'missed_deadlines': self.missed,
                  'overruns': self.overruns, 'delivered': self.bus.delivered,
                  'callback_errors': errors, 'executor_turns': self.turns,
                  'outbox': len(self.bus.outbox), 'outbox_forced_flushes': self.bus.forced_flushes,
                  'callback_errors_by_node': ','.join(f'{n}={c}' for n, c in
                                                      sorted(self.bus.callback_errors.items())),
                  'last_error': self.bus.last_error, 'stages': self.bus.stages.describe()}
        for name, q in (('median', 0.5), ('p99', 0.99), ('max', 1.0)):
            # the nearest-rank percentile of the last KEEP iterations
            values[f'work_{name}_ms'] = (f'{work[min(len(work) - 1, int(q * len(work)))]:.3f}'
                                         if work else '')
        if new['errors']:
            return 2, f'{new["errors"]} callback errors since the last report: ' \
                      f'{self.bus.last_error}', values
        if new['missed'] or new['overruns'] or new['forced']:
            return 1, (f'{new["overruns"]} iterations overran their period, '
                       f'{new["missed"]} deadlines were missed and {new["forced"]} messages '
                       f'went out from a full DDS outbox since the last report'), values
        return 0, f'composed: {self.iterations} iterations, {self.bus.delivered} deliveries', \
            values

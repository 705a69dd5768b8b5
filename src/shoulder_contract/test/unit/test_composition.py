"""
The composed process's bus and loop (shoulder_contract.composition), without ROS.

Order of delivery, the same object handed on, a raising subscriber counted while the others
still get the message, the outbox's order and bound, the loop's deadlines, misses and
overruns, and the executor's turn when the loop is behind.
"""
from __future__ import annotations

import time

import pytest
from shoulder_contract import composition


class Logger:

    def __init__(self):
        self.errors = []

    def error(self, text):
        self.errors.append(text)


class Node:

    def __init__(self, name):
        self.name = name
        self.logger = Logger()

    def get_name(self):
        return self.name

    def get_fully_qualified_name(self):
        return f'/shoulder/{self.name}'

    def get_logger(self):
        return self.logger


class DdsPublisher:

    def __init__(self, topic, wire):
        self.topic_name = topic
        self.wire = wire

    def publish(self, msg):
        self.wire.append((self.topic_name, msg))


@pytest.fixture
def bus():
    return composition.LocalBus()


def publisher(bus, topic, wire, wired=True):
    return composition.LocalPublisher(bus, DdsPublisher(topic, wire), wired, Node('pub'))


def test_a_message_reaches_the_subscribers_in_order_as_the_same_object(bus):
    wire, got = [], []
    a = publisher(bus, '/shoulder/actuator_states', wire)
    b = publisher(bus, '/shoulder/platform_state', wire)
    est, ctl = Node('fk_estimator'), Node('impedance_controller')
    # the estimator answers a sample with a state; the controller records both
    bus.subscribe(est, '/shoulder/actuator_states', lambda m: b.publish(('state', m[1])))
    bus.subscribe(ctl, '/shoulder/actuator_states', lambda m: got.append(m))
    bus.subscribe(ctl, '/shoulder/platform_state', lambda m: got.append(m))
    samples = [('sample', k) for k in range(3)]
    for s in samples:
        a.publish(s)
    assert bus.run()
    assert got[0] is samples[0]                     # no copy, no serialization
    assert got == [samples[0], samples[1], samples[2], ('state', 0), ('state', 1),
                   ('state', 2)]
    # over DDS too, in the order published, each once
    assert wire == [('/shoulder/actuator_states', s) for s in samples] + [
        ('/shoulder/platform_state', ('state', k)) for k in range(3)]
    assert bus.delivered == 6 and a.sent == 3 and b.sent == 3


def test_a_raising_subscriber_is_counted_and_logged_and_the_others_still_get_it(bus):
    wire, got = [], []
    pub = publisher(bus, '/shoulder/actuator_states', wire)
    bad = Node('fk_estimator')

    def raises(_msg):
        raise ValueError('broken')
    bus.subscribe(bad, '/shoulder/actuator_states', raises)
    bus.subscribe(Node('impedance_controller'), '/shoulder/actuator_states', got.append)
    for k in range(3):
        pub.publish(k)
    bus.run()
    assert got == [0, 1, 2]
    assert bus.callback_errors == {'/shoulder/fk_estimator': 3}
    assert 'ValueError: broken' in bus.last_error and '3 so far' in bus.last_error
    assert len(bad.logger.errors) == 1              # the first one logged, then every 1000th
    level, message, values = composition.CompositionLoop(bus, None, lambda: True).status()
    assert level == 2 and '3 callback errors' in message
    assert values['callback_errors'] == 3


def test_an_unwired_topic_goes_only_over_dds(bus):
    wire, got = [], []
    pub = publisher(bus, '/shoulder/impedance_error', wire, wired=False)
    bus.subscribe(Node('x'), '/shoulder/impedance_error', got.append)
    pub.publish('e')
    bus.run()
    assert got == [] and wire == [('/shoulder/impedance_error', 'e')]


def test_the_outbox_waits_for_the_loop_and_is_bounded(bus):
    wire = []
    pub = publisher(bus, '/shoulder/actuator_states', wire)
    for k in range(10):
        pub.publish(k)
    bus.run(flush=False)
    assert wire == [] and len(bus.outbox) == 10     # the realtime loop publishes it later
    bus.flush(until=time.monotonic() - 1.0)         # no time left: still one message
    assert len(wire) == 1
    bus.flush()
    assert [m for _, m in wire] == list(range(10))
    wire.clear()
    for k in range(composition.OUTBOX_LIMIT + 3):
        pub.publish(k)
    # beyond the limit each new message sends the oldest one: no burst, the order kept
    assert bus.forced_flushes == 3 and len(bus.outbox) == composition.OUTBOX_LIMIT
    assert [m for _, m in wire] == [0, 1, 2]


class Executor:

    def __init__(self, loop_stop):
        self.turns = []
        self.loop_stop = loop_stop

    def spin_once(self, timeout_sec):
        self.turns.append(timeout_sec)
        if timeout_sec > 0:
            time.sleep(timeout_sec)


def run_loop(bus, period, work, iterations):
    """Run a CompositionLoop whose cycle takes `work` seconds, for `iterations` cycles."""
    done = []

    def cycle():
        done.append(time.monotonic())
        end = time.monotonic() + work
        while time.monotonic() < end:
            pass
    composition.activate(bus)
    try:
        timer = composition.cycle_timer(None, period, cycle)
    finally:
        composition.activate(None)
    ex = Executor(None)
    loop = composition.CompositionLoop(bus, ex, lambda: len(done) >= iterations)
    loop.run()
    return loop, ex, timer


def test_the_loop_runs_the_cycle_at_its_deadlines(bus):
    loop, ex, _ = run_loop(bus, 0.005, 0.0, 20)
    assert loop.iterations == 20
    # idle between deadlines: the executor had the time left (it waited, timeout > 0), and
    # never a wait past the next deadline
    waits = [t for t in ex.turns if t > 0]
    assert waits and max(waits) <= 0.005
    level, _, values = loop.status(since_start=True)
    assert values['iterations'] == 20 and float(values['work_median_ms']) < 5.0


def test_a_cycle_longer_than_its_period_overruns_and_misses_deadlines_counted(bus):
    # work of 2.5 periods: every iteration overruns, and about 1.5 deadlines go by each time
    loop, ex, _ = run_loop(bus, 0.002, 0.005, 10)
    assert loop.overruns == 10
    assert loop.missed >= 9                         # each iteration after the first: >= 1
    # the executor still had its turn, at least every EXECUTOR_TURN of the loop's 50 ms
    assert ex.turns.count(0.0) >= int(10 * 0.005 / composition.EXECUTOR_TURN) - 1
    level, message, _ = loop.status()
    assert level == 1 and 'overran' in message
    level, _, _ = loop.status()                     # nothing new since the last report
    assert level == 0


def test_one_cycle_timer_per_process(bus):
    composition.activate(bus)
    try:
        composition.cycle_timer(None, 0.001, lambda: None)
        with pytest.raises(RuntimeError, match='one hardware cycle'):
            composition.cycle_timer(Node('second'), 0.001, lambda: None)
    finally:
        composition.activate(None)


def test_stage_times_name_where_the_time_goes():
    st = composition.StageTimes()
    st.add('plant on actuator_commands', 300e-6)
    st.add('plant on actuator_commands', 100e-6)
    st.add('dds_publish', 300e-6, 10)
    # the largest total first, each with its mean per call
    assert st.describe() == 'plant on actuator_commands 200 us x 2, dds_publish 30 us x 10'

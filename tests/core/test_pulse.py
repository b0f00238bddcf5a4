# The pulse timer: exact on-times, tick wrap-around, settle, abort, cap.

from shared.compat import ticks_add, ticks_diff
from shared.pulse import IDLE, PULSE, SETTLE, PulseTimer
from shared.valves import CHARGE, DISCHARGE
from tests.core.fixtures import Lcg

TICK_US = 1000


def open_ticks(timer, start, ticks):
    # Drive the timer at 1 ms ticks from start; count the ticks a valve was open.
    n = 0
    now = start
    for _ in range(ticks):
        if timer.update(now):
            n += 1
        now = ticks_add(now, TICK_US)
    return n


def test_on_time_exact_to_the_tick():
    for on_ms in (1, 2, 20, 137, 400, 5000):
        timer = PulseTimer(10 ** 7)
        timer.start(0, CHARGE, on_ms * TICK_US, 0)
        assert open_ticks(timer, 0, on_ms + 50) == on_ms


def test_partial_tick_rounds_up_to_the_next_tick():
    timer = PulseTimer(10 ** 7)
    timer.start(0, DISCHARGE, 20500, 0)
    assert open_ticks(timer, 0, 60) == 21
    assert timer.state == IDLE


def test_across_tick_wrap():
    # Start a few ticks before the interpreter's own wrap (2**30 on a board and on CPython).
    for before_us in (1, 999, 5000, 19999, 20000, 20001):
        start = ticks_add(0, -before_us)
        timer = PulseTimer(10 ** 7)
        timer.start(start, CHARGE, 20000, 3000)
        assert open_ticks(timer, start, 21) == 20
        assert timer.state == SETTLE
        assert ticks_diff(timer.deadline, start) == 23000
        assert open_ticks(timer, ticks_add(start, 21 * TICK_US), 5) == 0
        assert timer.state == IDLE


def test_settle_then_idle():
    timer = PulseTimer(10 ** 7)
    timer.start(0, CHARGE, 5000, 10000)
    assert timer.update(4999) == CHARGE and timer.state == PULSE
    assert timer.update(5000) == 0 and timer.state == SETTLE
    assert timer.update(14999) == 0 and timer.state == SETTLE
    assert timer.update(15000) == 0 and timer.state == IDLE


def test_abort_closes_at_once():
    timer = PulseTimer(10 ** 7)
    timer.start(0, CHARGE, 50000, 0)
    assert timer.update(1000) == CHARGE
    timer.abort()
    assert timer.update(2000) == 0 and timer.state == IDLE


def test_hard_cap():
    timer = PulseTimer(30000)
    assert timer.start(0, CHARGE, 10 ** 6, 0) == 30000
    assert open_ticks(timer, 0, 100) == 30


def test_retime_moves_the_end_of_the_pulse_under_way_and_rearms_the_hardware_timer():
    timer, told = PulseTimer(30000), []
    timer.hw = lambda valve, on_us: told.append((valve, on_us))
    start = ticks_add(0, -2500)  # across the tick wrap
    timer.start(start, CHARGE, 5000, 0)
    assert timer.retime(ticks_add(start, 2000), 9000)  # longer: 7 ms left
    assert timer.retime(ticks_add(start, 3000), 6000)  # shorter, not yet past: 3 ms left
    assert told == [(CHARGE, 5000), (CHARGE, 7000), (CHARGE, 3000)]
    assert timer.on_us == 6000 and open_ticks(timer, start, 20) == 6
    assert not timer.retime(ticks_add(start, 7000), 9000)  # no pulse under way
    timer.start(start, DISCHARGE, 5000, 0)
    assert not timer.retime(ticks_add(start, 4000), 4000)  # its new end has passed: unchanged
    assert timer.retime(ticks_add(start, 1000), 10 ** 6) and timer.on_us == 30000  # the hard cap
    assert len(told) == 5 and told[-1] == (DISCHARGE, 29000)


def test_rejects_bad_commands():
    timer = PulseTimer(10 ** 6)
    assert timer.start(0, 3, 1000, 0) == 0 and timer.update(0) == 0
    assert timer.start(0, CHARGE, 0, 0) == 0 and timer.state == IDLE
    assert timer.start(0, CHARGE, -5, 0) == 0


def test_interlock_under_random_commands():
    rng = Lcg(7)
    timer = PulseTimer(200000)
    now = ticks_add(0, -3000000)
    for _ in range(20000):
        k = rng.below(10)
        if k == 0:
            timer.start(now, 1 + rng.below(3), rng.below(300000) - 1000, rng.below(50000))
        elif k == 1:
            timer.abort()
        out = timer.update(now)
        assert out in (0, CHARGE, DISCHARGE)
        assert out == 0 or timer.state == PULSE
        now = ticks_add(now, 1 + rng.below(3000))

# Pulse timer: one timed valve pulse, then a settle wait, as a polled state machine.
#   IDLE --start()--> PULSE (valve open until deadline) --> SETTLE (until deadline) --> IDLE
# update(now_us) returns the valve bits to drive (CHARGE, DISCHARGE or 0).  Deadlines are
# ticks_add values compared only with ticks_diff, so tick wrap-around is harmless.  On a board
# whose valves have one-shot timers, hw(valve, on_us) is told of every pulse as it starts, so
# the timer ends it on time whatever the loop does (firmware/channel.py); the loop's own end,
# at the first tick past the deadline, then finds the valve already closed.

from shared.compat import const, ticks_add, ticks_diff
from shared.valves import CHARGE, DISCHARGE

IDLE = const(0)
PULSE = const(1)
SETTLE = const(2)


class PulseTimer:
    def __init__(self, max_on_us):
        self.max_on_us = max_on_us  # hard cap on any pulse
        self.state = IDLE
        self.valve = 0  # CHARGE or DISCHARGE while a pulse is on, else 0
        self.deadline = 0  # end of the pulse, then end of the settle wait (ticks)
        self.settle_us = 0
        self.started = 0  # tick the current pulse began
        self.on_us = 0  # length of the current (or last) pulse, after the cap
        self.hw = None  # hw(valve, on_us), told of each pulse as it starts, or None

    def start(self, now_us, valve, on_us, settle_us):
        # Begin a pulse now; replaces whatever was running.  Returns the capped on-time.
        if (valve != CHARGE and valve != DISCHARGE) or on_us <= 0:
            self.abort()
            return 0
        if on_us > self.max_on_us:
            on_us = self.max_on_us
        self.valve = valve
        self.on_us = on_us
        self.started = now_us
        self.deadline = ticks_add(now_us, on_us)
        self.settle_us = settle_us
        self.state = PULSE
        if self.hw is not None:
            self.hw(valve, on_us)
        return on_us

    def retime(self, now_us, on_us):
        # The pulse under way lasts on_us from its start instead (capped), and the hardware
        # timer is re-armed for what is left.  False, and nothing changes, past that end.
        if on_us > self.max_on_us:
            on_us = self.max_on_us
        left = on_us - ticks_diff(now_us, self.started)
        if self.state != PULSE or left <= 0:
            return False
        self.on_us = on_us
        self.deadline = ticks_add(self.started, on_us)
        if self.hw is not None:
            self.hw(self.valve, left)
        return True

    def abort(self):
        self.state = IDLE
        self.valve = 0

    def settle(self, now_us, settle_us):
        # Close now and wait settle_us before reporting IDLE (a pulse cut short still relaxes).
        self.valve = 0
        self.state = SETTLE
        self.deadline = ticks_add(now_us, settle_us)

    def update(self, now_us):
        if self.state == PULSE and ticks_diff(now_us, self.deadline) >= 0:
            self.valve = 0
            self.state = SETTLE
            self.deadline = ticks_add(self.deadline, self.settle_us)
        if self.state == SETTLE and ticks_diff(now_us, self.deadline) >= 0:
            self.state = IDLE
        return self.valve

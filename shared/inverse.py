# The paper's inverse controller (Sec. III, V-A): one timed pulse per pressure error.
# A reference change fires at once (reference tracking is asynchronous); otherwise, every
# decision period, an idle and settled loop fires again if the error is above the table's
# resolution at that pressure (the lookup returns 0 inside the dead zone).  No gains.
# Between decisions, with the valves closed and no limit in play, a tick changes nothing:
# update() returns at once until the next decision or the end of the timer's wait.

from shared.compat import ticks_add, ticks_diff
from shared.pulse import IDLE, PulseTimer
from shared.safety import OK
from shared.valves import CHARGE, DISCHARGE

PERIOD_US = 10000  # the paper's 10 ms decision period


class Inverse:
    def __init__(self, lut, safety, period_us=PERIOD_US):
        self.lut = lut
        self.safety = safety
        self.period_us = period_us
        self.timer = PulseTimer(min(lut.max_on_us, safety.max_on_us))
        self.lo_pa = safety.min_pa  # readings the limits pass unchanged
        self.hi_pa = safety.max_pa
        self.reset()

    def reset(self):
        self.timer.abort()
        self.primed = False  # the first update counts as a reference change
        self.last_ref = 0
        self.next_decision = 0  # ticks
        self.pulses = 0  # pulses fired since reset
        self.boring = False  # ticks change nothing until wake (same reference, reading in limits)
        self.wake = 0

    def _fire(self, now_us, p_pa, err):
        on_us = self.lut.on_time_us(p_pa, err)
        if on_us > 0:
            self.timer.start(now_us, CHARGE if err > 0 else DISCHARGE, on_us, self.lut.settle_us)
            self.pulses += 1
            return True
        return False

    def update(self, now_us, p_pa, ref_pa):
        if self.boring and ref_pa == self.last_ref and ticks_diff(now_us, self.wake) < 0 \
                and self.lo_pa <= p_pa <= self.hi_pa:
            return 0
        bits = self._update(now_us, p_pa, ref_pa)
        # Closed, no limit in play, the timer idle or waiting: nothing changes before the next
        # decision or the wait's end, whichever is first.
        t = self.timer
        self.boring = bits == 0 and self.safety.state == OK and t.valve == 0
        self.wake = self.next_decision
        if t.state != IDLE and ticks_diff(t.deadline, self.wake) < 0:
            self.wake = t.deadline
        return bits

    def _update(self, now_us, p_pa, ref_pa):
        self.timer.update(now_us)
        if not self.primed or ref_pa != self.last_ref:
            self.primed = True
            self.last_ref = ref_pa
            self.next_decision = ticks_add(now_us, self.period_us)
            busy = self.timer.state != IDLE
            if not self._fire(now_us, p_pa, ref_pa - p_pa) and busy:
                # The old pulse no longer fits the new reference: close, let it relax.
                self.timer.settle(now_us, self.lut.settle_us)
        elif ticks_diff(now_us, self.next_decision) >= 0:
            self.next_decision = ticks_add(now_us, self.period_us)
            if self.timer.state == IDLE:
                self._fire(now_us, p_pa, ref_pa - p_pa)
        return self.safety.limit(now_us, p_pa, self.timer.valve)

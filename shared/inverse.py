# The paper's inverse controller (Sec. III, V-A): one timed pulse per pressure error.
# A reference change fires at once (reference tracking is asynchronous); otherwise, every
# decision period, an idle and settled loop fires again if the error is above the table's
# resolution at that pressure (the lookup returns 0 inside the dead zone).  No gains.
# Between decisions, with no limit in play, a tick changes nothing, whether the valves are closed
# or a pulse runs: update() returns the same valve bits from its quiet window (shared/window.py)
# until the next decision, the end of the pulse or of the timer's wait, or the safety cap on the
# opening, whichever is first.

from shared.compat import ticks_add, ticks_diff
from shared.pulse import IDLE, PulseTimer
from shared.safety import OK
from shared.valves import CHARGE, DISCHARGE
from shared.window import hold, shut, until, window
from shared.windowed import Windowed

PERIOD_US = 10000  # the paper's 10 ms decision period


class Inverse(Windowed):
    def __init__(self, lut, safety, period_us=PERIOD_US):
        self.lut = lut
        self.safety = safety
        self.period_us = period_us
        self.timer = PulseTimer(min(lut.max_on_us, safety.max_on_us))
        self.lo_pa = safety.min_pa  # readings the limits pass unchanged
        self.hi_pa = safety.max_pa
        self.q = window()  # the ticks on which update() changes nothing (shared/window.py)
        self.reset()

    def reset(self):
        self.timer.abort()
        self.primed = False  # the first update counts as a reference change
        self.last_ref = 0
        self.next_decision = 0  # ticks
        self.pulses = 0  # pulses fired since reset
        shut(self.q)

    def _fire(self, now_us, p_pa, err):
        on_us = self.lut.on_time_us(p_pa, err)
        if on_us > 0:
            self.timer.start(now_us, CHARGE if err > 0 else DISCHARGE, on_us, self.lut.settle_us)
            self.pulses += 1
            return True
        return False

    def full(self, now_us, p_pa, ref_pa):
        # The full update, and the quiet window it leaves (shared/window.py).
        bits = self._update(now_us, p_pa, ref_pa)
        self._plan(bits)
        return bits

    def _plan(self, bits):
        # No limit in play, and the valves as the timer has them (closed, or its pulse on):
        # nothing changes before the next decision, the timer's deadline or the safety cap.
        t = self.timer
        if self.safety.state != OK or bits != t.valve:
            shut(self.q)
            return
        wake = self.next_decision
        if t.state != IDLE and ticks_diff(t.deadline, wake) < 0:
            wake = t.deadline
        if bits:
            cap = ticks_add(self.safety.opened_at, self.safety.max_on_us)
            if ticks_diff(cap, wake) < 0:
                wake = cap
        hold(self.q, bits, self.lo_pa, self.hi_pa)
        until(self.q, wake, self.last_ref)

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

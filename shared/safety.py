# Safety limits that every controller's output passes through, in this order:
#   over the ceiling -> vent (discharge), whatever the controller asked;
#   under the floor  -> both valves closed;
#   one valve open continuously for max_on_us -> closed until the command changes;
#   charge and discharge together -> both closed.

from shared.compat import const, ticks_add, ticks_diff
from shared.valves import CHARGE, CLOSED, DISCHARGE

OK = const(0)
OVER = const(1)
UNDER = const(2)
CAPPED = const(3)
_LONG_US = const(1 << 28)  # "a long while": a tick difference is only valid up to 2**29 us


class Safety:
    def __init__(self, max_pa, min_pa, max_on_us):
        self.max_pa = max_pa
        self.min_pa = min_pa
        self.max_on_us = max_on_us
        self.state = OK  # why the last output was overridden (OK when it was not)
        self.open_valve = CLOSED  # the valve commanded open continuously ...
        self.opened_at = 0  # ... since this tick
        self.capped = False  # that command hit max_on_us and is held closed

    def limit(self, now_us, p_pa, bits):
        if p_pa > self.max_pa:
            self.state = OVER
            self.open_valve = CLOSED
            return DISCHARGE
        if p_pa < self.min_pa:
            self.state = UNDER
            self.open_valve = CLOSED
            return CLOSED
        if bits != CHARGE and bits != DISCHARGE:
            self.state = OK
            self.open_valve = CLOSED
            self.capped = False
            return CLOSED
        if bits != self.open_valve:
            self.open_valve = bits
            self.opened_at = now_us
            self.capped = False
        elif self.capped or ticks_diff(now_us, self.opened_at) >= self.max_on_us:
            self.capped = True
            self.state = CAPPED
            return CLOSED
        self.state = OK
        return bits

    def quiet_until(self, now_us, bits):
        # Until when an output that passed unchanged (state OK) can pass again without a look:
        # an opening until its cap, closed valves for a long while (a controller's quiet window
        # also ends on a reading outside the limits).
        if bits == CLOSED:
            return ticks_add(now_us, _LONG_US)
        return ticks_add(self.opened_at, self.max_on_us)

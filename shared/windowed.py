# The update() every controller shares: its quiet window first (shared/window.py), its full()
# update on the other ticks.  A board's tick (firmware/tick.py) does the same without this call.

from shared.window import BOOKS, quiet

_ON = BOOKS[0]  # the window's open flag


class Windowed:
    # A controller with a quiet window q and a full update full(now_us, p_pa, ref_pa).
    def update(self, now_us, p_pa, ref_pa):
        if self.q[_ON]:  # (a shut window costs no call)
            r = quiet(self.q, now_us, p_pa, ref_pa)
            if r:
                return r - 1
        return self.full(now_us, p_pa, ref_pa)

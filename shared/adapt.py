# Online table adaptation (inverse-plus): every settled pulse is an observation (initial
# pressure, on-time, settled change).  The table moves towards it, in place in the LUT buffer
# (a bytearray), in integer math:
#   ratio = observed on-time / the table's on-time for the observed change, bounded to
#           1 +- max_step/256, then halved (one noisy observation moves the table half way);
#   the two pressure rows around it share the step by distance.  Along the error axis the
#   weight ramps over KERNEL cells to full at the observed change and stays full on the side
#   the drift carries over to: larger changes when the table lengthens (a weaker supply needs
#   more time for every change beyond), smaller ones when it shortens.  Non-decreasing weights
#   times a ratio above 1 (non-increasing below 1) keep a monotone row monotone.
# Whatever the step, a row left non-monotone along the error axis is undone and refused.
# Persisting is the caller's: blob.reseal() then an atomic write (firmware/store.py).

import array

from shared.compat import const
from shared.valves import CHARGE

KERNEL = const(3)

# why an observation was not used (observe() returns it; 0 when it was used)
OUTSIDE = const(1)  # the change lies outside the table's error axis, or the on-time is 0
NONMONO = const(2)  # the step would break monotonicity; undone


class Adapter:
    def __init__(self, lut, max_step=64):
        self.lut = lut
        self.max_step = max_step  # bound on |ratio - 1|, in 1/256
        self.updates = 0  # observations that moved the table
        self.refused = 0
        self.dirty = 0  # updates since the table was last persisted
        n = max(lut.infl.ne, lut.defl.ne)
        self.undo = array.array("H", [0] * (2 * n))  # the two rows a step touches

    def observe(self, valve, p0_pa, on_units, dp_pa):
        lut = self.lut
        if valve == CHARGE:
            t = lut.infl
            e = dp_pa
        else:
            t = lut.defl
            e = -dp_pa
        if on_units <= 0 or e <= t.e0_pa or e >= t.e_end_pa:
            return self._refuse(OUTSIDE)
        lut._locate(t, p0_pa)
        lut._locate_e(t, e)
        pred = lut._units(t)
        if pred <= 0:
            return self._refuse(OUTSIDE)
        if on_units > 65535:
            on_units = 65535
        r = (on_units << 8) // pred - 256
        if r > self.max_step:
            r = self.max_step
        elif r < -self.max_step:
            r = -self.max_step
        r = r // 2 if r >= 0 else -((-r) // 2)
        if r == 0:
            return 0
        dp = t.dp_pa
        w1 = (lut._fp * 8 + (dp >> 1)) // dp  # weight of the upper row, in 1/8
        row = lut._i
        jc = lut._j + (1 if 2 * lut._fe >= lut._de else 0)
        ok0 = self._step(t, row, 8 - w1, jc, r, 0)
        ok1 = self._step(t, row + 1, w1, jc, r, t.ne)
        if not (ok0 and ok1):
            self._restore(t, row, 0)
            self._restore(t, row + 1, t.ne)
            return self._refuse(NONMONO)
        self.updates += 1
        self.dirty += 1
        return 0

    def _refuse(self, why):
        self.refused += 1
        return why

    def _step(self, t, row, w, jc, r, u):
        # Move one row; False if it is then non-monotone.
        buf = t.buf
        base = t.table_off + 2 * row * t.ne
        prev = -1
        ok = True
        for j in range(t.ne):
            o = base + 2 * j
            c = buf[o] | (buf[o + 1] << 8)
            self.undo[u + j] = c
            d = j - jc
            if r < 0:
                d = -d
            wk = KERNEL + 1 + d if d < 0 else KERNEL + 1  # ramp up to jc, full beyond
            if wk > 0 and w > 0:
                x = c * r * wk * w  # |x| <= 65535 * 128 * 4 * 8 < 2**28
                c += (x + 4096) >> 13 if x >= 0 else -((4096 - x) >> 13)  # / (256 * 4 * 8)
                if c < 1:
                    c = 1
                elif c > t.t_max:
                    c = t.t_max
                buf[o] = c & 0xFF
                buf[o + 1] = c >> 8
            if c < prev:
                ok = False
            prev = c
        return ok

    def _restore(self, t, row, u):
        buf = t.buf
        base = t.table_off + 2 * row * t.ne
        for j in range(t.ne):
            c = self.undo[u + j]
            o = base + 2 * j
            buf[o] = c & 0xFF
            buf[o + 1] = c >> 8

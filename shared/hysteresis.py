# The baseline: the paper's hysteresis controller (Eqs. 1-2).
#   charge on when error > band_infl, off when error <= 0;
#   discharge on when error < -band_defl, off when error >= 0.

from shared.safety import OK
from shared.valves import CHARGE, CLOSED, DISCHARGE
from shared.window import hold, shut, until, window
from shared.windowed import Windowed

# Table I: the largest change in 20 ms of open valve, per orifice (um): inflation, deflation, Pa.
TABLE_I_BANDS_PA = {350: (1380, 620), 600: (7740, 3470), 900: (14420, 6560)}


class Hysteresis(Windowed):
    def __init__(self, band_infl_pa, band_defl_pa, safety):
        self.band_infl_pa = band_infl_pa
        self.band_defl_pa = band_defl_pa
        self.safety = safety
        self.out = CLOSED  # the valve this controller holds open
        self.q = window()  # the ticks on which update() changes nothing (shared/window.py)

    def reset(self):
        self.out = CLOSED
        shut(self.q)

    def full(self, now_us, p_pa, ref_pa):
        err = ref_pa - p_pa
        out = self.out
        if (out == CHARGE and err <= 0) or (out == DISCHARGE and err >= 0):
            out = CLOSED
        if out == CLOSED:
            if err > self.band_infl_pa:
                out = CHARGE
            elif err < -self.band_defl_pa:
                out = DISCHARGE
        self.out = out
        return self._limit(now_us, p_pa, ref_pa)

    def _limit(self, now_us, p_pa, ref_pa):
        # The safety limits, then the quiet window.
        bits = self.safety.limit(now_us, p_pa, self.out)
        if self.safety.state == OK:
            self._hold(now_us, ref_pa, bits)
        else:
            shut(self.q)
        return bits

    def _hold(self, now_us, ref_pa, bits):
        # The same output while the error stays on the same side of its switching points
        # (closed: within both bands; a valve on: short of zero error), within the limits.
        lo = self.safety.min_pa
        hi = self.safety.max_pa
        if bits == CHARGE:
            hi = min(hi, ref_pa - 1)
        elif bits == DISCHARGE:
            lo = max(lo, ref_pa + 1)
        else:
            lo = max(lo, ref_pa - self.band_infl_pa)
            hi = min(hi, ref_pa + self.band_defl_pa)
        hold(self.q, bits, lo, hi)
        lo = self.safety.quiet_until(now_us, bits)  # the window's end (one local more: a heap frame)
        until(self.q, lo, ref_pa)

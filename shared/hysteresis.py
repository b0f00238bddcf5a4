# The baseline: the paper's hysteresis controller (Eqs. 1-2).
#   charge on when error > band_infl, off when error <= 0;
#   discharge on when error < -band_defl, off when error >= 0.

from shared.valves import CHARGE, CLOSED, DISCHARGE

# Table I: the largest change in 20 ms of open valve, per orifice (um): inflation, deflation, Pa.
TABLE_I_BANDS_PA = {350: (1380, 620), 600: (7740, 3470), 900: (14420, 6560)}


class Hysteresis:
    def __init__(self, band_infl_pa, band_defl_pa, safety):
        self.band_infl_pa = band_infl_pa
        self.band_defl_pa = band_defl_pa
        self.safety = safety
        self.out = CLOSED  # the valve this controller holds open

    def reset(self):
        self.out = CLOSED

    def update(self, now_us, p_pa, ref_pa):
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
        return self.safety.limit(now_us, p_pa, out)

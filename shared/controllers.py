# The controllers behind one interface, built from a plain config dict of integers:
#     ctl = make(name, cfg, lut)        ctl.update(now_us, p_pa, ref_pa) -> valve bits
# Board firmware, the simulator and the replay tool all build controllers here, so the same
# config gives the same controller on every interpreter.

from shared.hysteresis import Hysteresis
from shared.inverse import PERIOD_US, Inverse
from shared.inverse_plus import ALL, DEFAULT, InversePlus
from shared.safety import OK, Safety
from shared.valves import CLOSED
from shared.window import hold, shut, small_moves, until, window
from shared.windowed import Windowed

NAMES = ("off", "hysteresis", "inverse", "inverse-plus")
NEEDS_LUT = ("inverse", "inverse-plus")
DEFAULTS = {
    "max_pa": 70000,  # ceiling: above it the controller vents
    "min_pa": -5000,  # floor: below it both valves stay closed
    "max_on_us": 8000000,  # hard cap on any one opening
    "period_us": PERIOD_US,
    "band_infl_pa": 14420,
    "band_defl_pa": 6560,
    "plus_opts": DEFAULT,  # inverse-plus: the refinements switched on (bits of shared/inverse_plus.py)
    "band_pa": 0,  # inverse-plus TRACK: band around a moving reference (0: from the table)
    "open_lag_us": 5000,  # ... and the valves' lags it allows for: command to flow,
    "close_lag_us": 5000,  # ... and command to no flow (the run-on it predicts at a close: 5 ms
    # beat the paper valve's 7 ms, its 6 ms delay and half its stroke, across the zoo, and the
    # measured run-on was worse still: docs/controllers.md, "The lags"; a charge's cap at the
    # safety ceiling counts 7 ms at least, _CAP_LAG_MS in shared/inverse_plus.py)
    "adapt_step": 64,  # inverse-plus ADAPT: largest relative table step, in 1/256 (<= 256)
}


class Off(Windowed):
    # Valves closed; the safety ceiling still vents.
    def __init__(self, safety):
        self.safety = safety
        self.q = window()  # the ticks on which update() changes nothing (shared/window.py)
        small_moves(self.q, 1 << 29)  # whatever the reference does: off follows none

    def reset(self):
        shut(self.q)

    def full(self, now_us, p_pa, ref_pa):
        bits = self.safety.limit(now_us, p_pa, CLOSED)
        self._hold(now_us, ref_pa, bits)
        return bits

    def _hold(self, now_us, ref_pa, bits):
        # The same while the reading stays within the limits.
        s = self.safety
        if s.state != OK:
            shut(self.q)
            return
        hold(self.q, bits, s.min_pa, s.max_pa)
        wake = s.quiet_until(now_us, bits)
        until(self.q, wake, ref_pa)


def config(overrides=None):
    cfg = dict(DEFAULTS)
    if overrides:
        for k in overrides:
            if k not in DEFAULTS:
                raise ValueError("unknown controller setting '%s'" % k)
            cfg[k] = int(overrides[k])
    return cfg


def make(name, cfg, lut=None):
    safety = Safety(cfg["max_pa"], cfg["min_pa"], cfg["max_on_us"])
    if name == "off":
        return Off(safety)
    if name == "hysteresis":
        return Hysteresis(cfg["band_infl_pa"], cfg["band_defl_pa"], safety)
    if name in NEEDS_LUT and lut is None:
        raise ValueError("the %s controller needs a LUT" % name)
    if name == "inverse":
        return Inverse(lut, safety, cfg["period_us"])
    if name == "inverse-plus":
        if cfg["plus_opts"] & ~ALL or not 1 <= cfg["adapt_step"] <= 256:
            raise ValueError("plus_opts must be bits of %d and adapt_step in 1..256" % ALL)
        return InversePlus(lut, safety, cfg["plus_opts"], cfg["period_us"], cfg["band_pa"], cfg["open_lag_us"],
                           cfg["close_lag_us"], cfg["adapt_step"])
    raise ValueError("unknown controller '%s' (choose from %s)" % (name, ", ".join(NAMES)))

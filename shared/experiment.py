# The calibration experiment: one settled pulse, as a polled state machine (paper Sec. III-B).
#   SEEK   bring the actuator near a target pressure (optional) and let it settle
#   PRE    wait until settled; p_before is the mean of the newest half-window
#   PULSE  one valve open for on_us (closed early if the pressure passes max_pa: "clipped")
#   POST   wait until settled again (or max_wait_us); p_after as above
#   DONE   results in the fields below
# Settled means: over a window of WINDOW samples taken every sample_us, the means of the older
# and newer halves differ by at most thr_pa.  On a board the firmware runs this; on the host
# the in-process rig runs the same code against a plant.

import array

from shared.compat import const, ticks_add, ticks_diff
from shared.valves import CHARGE, CLOSED, DISCHARGE

WINDOW = const(50)
_HALF = const(25)
SEEK_TOL_PA = const(1000)  # a seek ends this close to its target

IDLE = const(0)
SEEK = const(1)
SEEK_SETTLE = const(2)
PRE = const(3)
PULSE = const(4)
POST = const(5)
DONE = const(6)

# status bits of a finished experiment
CLIPPED = const(1)  # the pulse was cut short at max_pa
TIMEOUT = const(2)  # POST reached max_wait_us before it settled
SEEK_MISS = const(4)  # the seek ran out of attempts outside its tolerance


class Experiment:
    def __init__(self, sample_us=10000, slope_pa_per_s=100, min_wait_us=500000, max_wait_us=8000000,
                 max_pa=102000, seek_tol_pa=SEEK_TOL_PA, seek_tries=6):
        self.sample_us = sample_us
        # Settled: |mean(newer half) - mean(older half)| <= slope x half-window duration.
        self.thr_sum = slope_pa_per_s * _HALF * sample_us // 1000000 * _HALF
        self.min_wait_us = min_wait_us
        self.max_wait_us = max_wait_us
        self.max_pa = max_pa
        self.seek_tol_pa = seek_tol_pa
        self.seek_tries = seek_tries
        self.ring = array.array("i", [0] * WINDOW)  # the settle window, overwritten in place
        self.phase = IDLE
        self.valve = CLOSED  # the valve the current phase holds open
        self.hw = None  # hw(valve, on_us), told of the timed pulse as it starts (shared/pulse.py)
        self.reset_results()

    def reset_results(self):
        self.p_before = 0
        self.p_after = 0
        self.p_peak = 0
        self.settle_us = 0
        self.status = 0
        self.elapsed_us = 0  # rig time the whole experiment took

    def start(self, now_us, valve, on_us, target_pa=None, settled_pa=None):
        # target_pa None: start from wherever the actuator is (chained plans).  settled_pa: the
        # caller vouches the actuator is settled there (it just ended an experiment), so the
        # pulse fires at once.
        self.reset_results()
        self.pulse_valve = valve
        self.on_us = on_us
        self.target = target_pa
        self.tries = 0
        self.begun = now_us
        if target_pa is None and settled_pa is not None:
            self._fire(now_us, settled_pa)
        else:
            self._phase(now_us, SEEK if target_pa is not None else PRE)

    def _fire(self, now_us, p_before):
        self.p_before = p_before
        self.p_peak = p_before
        self._phase(now_us, PULSE)
        self.valve = self.pulse_valve
        self.deadline = ticks_add(now_us, self.on_us)
        if self.hw is not None:
            self.hw(self.valve, self.on_us)

    def abort(self):
        self.phase = IDLE
        self.valve = CLOSED

    def _phase(self, now_us, phase):
        self.phase = phase
        self.valve = CLOSED
        self.since = now_us
        self.next_sample = now_us
        self.n = 0
        self.sum_new = 0

    def _sample(self, now_us, p_pa):
        # Sample the window every sample_us; True when it is full and flat.
        if ticks_diff(now_us, self.next_sample) < 0:
            return False
        self.next_sample = ticks_add(self.next_sample, self.sample_us)
        self.ring[self.n % WINDOW] = p_pa
        self.n += 1
        if self.n < WINDOW or ticks_diff(now_us, self.since) < self.min_wait_us:
            return False
        old = new = 0
        k = self.n - WINDOW
        for i in range(_HALF):
            old += self.ring[(k + i) % WINDOW]
            new += self.ring[(k + _HALF + i) % WINDOW]
        self.sum_new = new
        d = new - old
        return -self.thr_sum <= d <= self.thr_sum

    def _mean(self):
        return (self.sum_new + _HALF // 2) // _HALF

    def update(self, now_us, p_pa):
        # Advance with the latest pressure; returns the valve bits to drive.
        ph = self.phase
        if ph == IDLE or ph == DONE:
            return CLOSED
        if ph == SEEK:
            err = self.target - p_pa
            if self.valve == CLOSED:
                if -self.seek_tol_pa <= err <= self.seek_tol_pa or self.tries >= self.seek_tries:
                    if err < -self.seek_tol_pa or err > self.seek_tol_pa:
                        self.status |= SEEK_MISS
                    self._phase(now_us, PRE)
                    return CLOSED
                self.tries += 1
                self.valve = CHARGE if err > 0 else DISCHARGE
            elif (self.valve == CHARGE and (err <= 0 or p_pa > self.max_pa)) or (self.valve == DISCHARGE and err >= 0):
                self._phase(now_us, SEEK_SETTLE)
            return self.valve
        if ph == SEEK_SETTLE:
            if self._sample(now_us, p_pa) or ticks_diff(now_us, self.since) >= self.max_wait_us:
                self.phase = SEEK
            return CLOSED
        if ph == PRE:
            if self._sample(now_us, p_pa) or ticks_diff(now_us, self.since) >= self.max_wait_us:
                self._fire(now_us, self._mean() if self.n >= WINDOW else p_pa)
                return self.valve
            return CLOSED
        if self.pulse_valve == CHARGE:
            if p_pa > self.p_peak:
                self.p_peak = p_pa
        elif p_pa < self.p_peak:
            self.p_peak = p_pa
        if ph == PULSE:
            clipped = self.pulse_valve == CHARGE and p_pa > self.max_pa
            if clipped or ticks_diff(now_us, self.deadline) >= 0:
                if clipped:
                    self.status |= CLIPPED
                self._phase(now_us, POST)
                return CLOSED
            return self.valve
        # POST
        settled = self._sample(now_us, p_pa)
        waited = ticks_diff(now_us, self.since)
        if settled or waited >= self.max_wait_us:
            if not settled:
                self.status |= TIMEOUT
            self.p_after = self._mean() if self.n >= WINDOW else p_pa
            self.settle_us = waited
            self.elapsed_us = ticks_diff(now_us, self.begun)
            self.phase = DONE
        return CLOSED

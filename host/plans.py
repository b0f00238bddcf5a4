"""Calibration plans: which experiment to run next, as a pure function of the samples so far.

Because ``next_request(samples)`` depends on nothing but the recorded samples, a sweep that was
interrupted and resumed asks for exactly the experiments an uninterrupted one would have.

``paper``: the paper's grid (Sec. IV-B).  Initial pressures 0, 2.5, 5, 10 ... 55 kPa and 51
on-times from 20 ms to the valve maximum, for both valves, each from a seek to its initial
pressure.

``fast`` (the default): chained experiments (each starts where the last one settled: no seek,
no venting back) on a geometric on-time ladder that is refined where the settled change jumps
most between neighbouring rungs, so it is densest where dP changes fastest, and extended past
the nominal valve maximum while longer pulses still change the settled pressure (a slow wall).  A greedy walk
picks, from the present pressure, the pulse that fills an unmeasured (valve, on-time, pressure)
cell, landing where most cells are still open, and keeps the actuator inside the calibrated
range; a charge that ran into the pressure limit rules out every charge as long from as high.
The pressure cells are 2.5 kPa apart (every other row of the table): the settled change moves
fast with the start pressure, more than with the on-time.  Cells are filled coarse to
fine: the ladder's geometric rungs at the paper's pressures, then its refinements there, then
the pressures between, so a budget that runs out leaves gaps between measured cells, not whole
regions unmeasured (when this order came in, at 250 experiments, 0.9 mm: held-out p95 0.74 kPa,
against 4.3 filling all of a pressure's rungs first).  It stops at its budget of experiments, or
once it has spent a tenth of the rig time the paper's grid would take on this rig, estimated as
it goes from its own samples (``PaperPlan.rig_time_estimate_s``) over the on-times the valves
need: where settle waits are short, or the paper's experiments cheap, 500 chained experiments
are more than a tenth.  For that estimate each valve, once in 50 experiments, repeats its last
pulse from where it started, seeking back there as the paper plan's next experiment would: the
seeks' waits (a seek tries again where the wall gives back past its tolerance) are measured, not
modelled (without them the estimate was 0.54 of the paper plan run on slow-wall-0.6).

Below the paper's 20 ms the fast plan measures the valve as it is: it first finds, for each valve,
the shortest pulse, to a quarter millisecond, that changes the settled pressure at all (bisection
on the rig, from wherever the chain is), or to 50 us where that pulse changes it by more than
twice what counts as a change (the valve opens steeply there), then adds short rungs from there
(0.5, 1, 2 and 4 ms past it, where a valve that opens partly makes its change rise fastest, one
between those and 20 ms, and up to two midpoints where neighbouring short rungs' changes differ
by more than the ladder's gap: zoo:15's charge goes from 0.2 kPa at 3.75 ms to 5 kPa at 4.25),
measured at every third paper pressure. The table's dead zone is then the valve's true smallest
change, not the 20 ms pulse's.
"""

import math
from dataclasses import dataclass

from shared.experiment import CLIPPED, SEEK_TOL_PA
from shared.valves import CHARGE, DISCHARGE

PAPER_PRESSURES_PA = (0, 2500, 5000, 10000, 15000, 20000, 25000, 30000, 35000, 40000, 45000, 50000, 55000)
FINE_PRESSURES_PA = tuple(range(0, 55001, 2500))  # every other row of the table
PAPER_ON_TIMES = 51
T_MIN_US = 20000
# The paper's valve maximum on-time per orifice (Sec. IV-B).
PAPER_T_MAX_US = {0.35: 5000000, 0.6: 900000, 0.9: 400000}
DEFAULT_T_MAX_US = 5000000
RANGE_PA = (0, 55000)
REFINE_AT_PA = 25000
EDGE_PA = 3000  # samples started this close to the range's edge compare as started there
CAP_US = 6000000  # the firmware's default maximum on-time
# Experiments of a fast sweep, the short pulses' included (a search of about 5 a valve, 5 rungs at
# 5 pressures): at 590 the default plant's 0.6 mm sweep took 8.6x less rig time than the paper's,
# short of the 10x goal; at 510, 10.1x at 0.6 mm and 11.5x at 0.9 mm (seed 1), held-out median /
# p95 0.048 / 0.33 kPa and 0.063 / 0.33 kPa with a quarter of the pulses short; 500 for a margin
# (BENCHMARKS.md has the medians over seeds).
FAST_BUDGET = 500
# The fast plan also stops at this fraction of the paper plan's rig time, estimated on the rig as
# it goes (PaperPlan.rig_time_estimate_s): #4's goal of 10x less, and 15 % for the estimate's
# worst over-estimate (against the paper plan run on the 25 zoo plants: 0.84 .. 1.15 when chosen;
# with pulses timed to the microsecond 0.84 .. 1.28, zoo:12, whose ratio still came out 11.0x:
# BENCHMARKS.md).
RIG_TIME_RATIO = 11.5
ESTIMATE_EVERY = 25  # samples between estimates (one takes ~0.1 s)
SEEK_EVERY = 50  # each valve seeks back once in this many experiments: the paper plan's seeks measured
SHORT_MOVE_PA = 100  # a settled change this large is the valve's (the sensor's noise is ~20 Pa rms)
# The shortest pulse that moves is searched to a quarter millisecond: a board times its pulses in
# hardware to the microsecond, and a valve can go from no change to kilopascals within 1 ms
# (zoo:15's charge: nothing at 3 ms, 4.3 kPa at 4 ms, so a 4.3 kPa dead zone; 0.25 kPa with this).
# Two more experiments a valve than whole ms.  Where the shortest pulse found so moves more than
# 2 * SHORT_MOVE_PA, the table's dead zone would be that (zoo:15's charge: 0.03 kPa at 3.75 ms,
# 3.16 kPa at 4.0 ms), and the search goes on to SHORT_FINE_US (0.26 kPa at 3.80 ms).  Everywhere:
# 50 us took the worst step from 1.41x to 1.05x the oracle's RMSE, but the step openings from
# 1.20x to 1.24x the oracle's, on plants whose dead zone was already 0.1-0.2 kPa; only where
# it is steep: 1.06x and 1.20x (issue #22, 3 noise seeds).
SHORT_STEP_US = 250
SHORT_FINE_US = 50  # the search's step where the valve opens steeply
SHORT_RUNGS_US = (0, 500, 1000, 2000, 4000)  # past the shortest pulse that moves the pressure
SHORT_PRESSURES_PA = PAPER_PRESSURES_PA[::3]  # 0, 10, 25, 40, 55 kPa
SHORT_REFINE = 2  # at most this many midpoints between short rungs whose changes differ by > gap_pa
SHORT_NEAR_PA = 1250  # a short rung's sample this close to one of SHORT_PRESSURES_PA counts as measured there


@dataclass(frozen=True)
class Request:
    valve: int
    on_us: int
    target_pa: int | None = None


def t_max_for(orifice_mm):
    """The valve maximum on-time for an orifice: the paper's at its three, log-log between and
    beyond them (the time to fill the range goes about as the orifice area), the longest when the
    orifice is unknown (a fast plan stops lengthening once the settled change stops growing)."""
    if not orifice_mm:
        return DEFAULT_T_MAX_US
    d = float(orifice_mm)
    pts = sorted(PAPER_T_MAX_US.items())
    (d0, t0), (d1, t1) = pts[:2] if d < pts[1][0] else pts[1:]
    slope = math.log(t1 / t0) / math.log(d1 / d0)
    return int(min(DEFAULT_T_MAX_US, round(t0 * (d / d0) ** slope, -3)))


class PaperPlan:
    name = "paper"

    def __init__(self, t_max_us, t_min_us=T_MIN_US):
        step = (t_max_us - t_min_us) / (PAPER_ON_TIMES - 1)
        times = [int(round(t_min_us + k * step)) for k in range(PAPER_ON_TIMES)]
        self.requests = [Request(v, t, p) for v in (CHARGE, DISCHARGE) for p in PAPER_PRESSURES_PA for t in times]

    def next_request(self, samples):
        return self.requests[len(samples)] if len(samples) < len(self.requests) else None

    def remaining(self, samples):
        return len(self.requests) - len(samples)

    def rig_time_estimate_s(self, samples):
        """The rig time this grid would take on the rig that recorded ``samples`` (of any plan),
        or None before each valve has a sample.  Each experiment costs its pulse and the settle
        of the nearest sample (nearest on-time, then start pressure).  Unless that sample's change
        is within the seek's tolerance, it also costs the seek back to its start, which the next
        experiment needs: the other valve's shortest sampled pulse from about there that moves
        back as far, and the waits around it (its settle, each further try's, and the window
        before firing), as the seeks among the samples took them, on the mean (the estimate is
        of a sum).  Before a valve has seeked, its pulse's settle and a window no longer than the
        shortest settle measured: low where a wall gives back past the seek's tolerance and the
        seek tries again (0.54 of the paper plan run on slow-wall-0.6)."""
        own = {v: _own(samples, v) for v in (CHARGE, DISCHARGE)}
        if not own[CHARGE] or not own[DISCHARGE]:
            return None

        def seek_pulse(valve, start_pa, d_pa):
            near = [o for o in own[valve] if abs(o.p_before_pa - start_pa) <= 5000] or own[valve]
            back = [o for o in near if abs(o.dp_pa) >= d_pa]
            return min(back, key=lambda o: o.on_us) if back else max(near, key=lambda o: abs(o.dp_pa))

        window_ms = min(s.settle_ms for s in samples)
        waits = {CHARGE: [], DISCHARGE: []}  # the seeking valve -> what its seeks waited
        for prev, s in zip(samples, samples[1:]):
            valve = _seek_valve(prev, s)
            if valve is not None:
                d = abs(s.target_pa - prev.p_after_pa)
                waits[valve].append(s.rig_ms - s.on_us / 1000 - s.settle_ms
                                    - seek_pulse(valve, prev.p_after_pa, d).on_us / 1000)
        by_t = {v: {} for v in own}
        for v, got in own.items():
            for s in got:
                by_t[v].setdefault(s.on_us, []).append(s)
        total_ms = 0
        for r in self.requests:
            t = min(by_t[r.valve], key=lambda t: abs(math.log(t / r.on_us)))
            s = min(by_t[r.valve][t], key=lambda s: abs(s.p_before_pa - r.target_pa))
            total_ms += r.on_us / 1000 + s.settle_ms
            if abs(s.dp_pa) <= SEEK_TOL_PA:
                total_ms += window_ms
                continue
            valve = DISCHARGE if r.valve == CHARGE else CHARGE
            o = seek_pulse(valve, r.target_pa + s.dp_pa, abs(s.dp_pa))
            w = waits[valve]
            total_ms += o.on_us / 1000 + (sum(w) / len(w) if w else o.settle_ms + window_ms)
        return total_ms / 1000


class FastPlan:
    name = "fast"

    def __init__(self, t_max_us, t_min_us=T_MIN_US, rungs=7, max_rungs=12, gap_pa=2500, top_pa=60000,
                 budget=FAST_BUDGET, cap_us=CAP_US, time_ratio=RIG_TIME_RATIO):
        self.t_max_us = t_max_us
        self.time_ratio = time_ratio  # stop at 1 / time_ratio of the paper plan's rig time (None: never)
        self._paper_s = None  # ((samples it came from), the paper plan's estimated rig time)
        ratio = (t_max_us / t_min_us) ** (1.0 / (rungs - 1))
        self.base = [int(round(t_min_us * ratio**k)) for k in range(rungs)]
        self.max_rungs = max_rungs
        self.cap_us = cap_us  # the ladder never grows past this on-time
        self.gap_pa = gap_pa  # refine a ladder until neighbouring rungs differ by less than this
        self.top_pa = top_pa  # never aim a pulse above this
        self.budget = budget
        self.bins = FINE_PRESSURES_PA

    # -- derived state, recomputed from the samples every time -------------------------------
    def _shortest(self, samples, valve):
        """(found, on_us): the shortest pulse (to SHORT_STEP_US, or SHORT_FINE_US where it moves more
        than twice SHORT_MOVE_PA) below the base that moves the settled pressure, or (False, the next
        on-time to try): bisection over the samples so far.  An on-time's jump is its first
        sample's: the short rungs measure the found one again at other pressures, and a larger
        change there must not reopen the search."""
        moved, jump = {}, {}
        for s in _own(samples, valve):
            if s.on_us < self.base[0]:
                moved[s.on_us] = moved.get(s.on_us, False) or abs(s.dp_pa) > SHORT_MOVE_PA
                jump.setdefault(s.on_us, abs(s.dp_pa))
        lo = max([t for t, m in moved.items() if not m], default=0)
        hi = min([t for t, m in moved.items() if m and t > lo], default=self.base[0])
        step = SHORT_STEP_US if jump.get(hi, 0) <= 2 * SHORT_MOVE_PA else SHORT_FINE_US
        if hi - lo <= step:
            return True, hi
        mid = (lo + hi) // 2 // SHORT_STEP_US * SHORT_STEP_US  # on the coarse grid while it splits
        return False, mid if lo < mid < hi else (lo + hi) // 2 // SHORT_FINE_US * SHORT_FINE_US

    def _short_rungs(self, samples, valve):
        """The rungs below the base: the shortest pulse that moves, rungs past it, and midpoints
        where the change between neighbouring short rungs jumps most (a valve can go from a
        fraction of a kilopascal to kilopascals within half a millisecond as it opens)."""
        found, t = self._shortest(samples, valve)
        if not found:
            return []
        rungs = sorted({t + k for k in SHORT_RUNGS_US}
                       | {int(round(math.sqrt((t + SHORT_RUNGS_US[-1]) * self.base[0]), -3))})
        rungs = [r for r in rungs if r < self.base[0]]
        own = [s for s in _own(samples, valve) if s.on_us < self.base[0]]
        for _ in range(SHORT_REFINE):
            gaps = []
            for at in SHORT_PRESSURES_PA:
                dps = [_nearest_dp(own, r, at, SHORT_NEAR_PA) for r in rungs]
                gaps += [(abs(dps[i + 1] - dps[i]), i) for i in range(len(rungs) - 1)
                         if dps[i] is not None and dps[i + 1] is not None
                         and rungs[i + 1] - rungs[i] >= 2 * SHORT_STEP_US]  # a midpoint on the search's grid
            if not gaps or max(gaps)[0] <= self.gap_pa:
                break
            i = max(gaps)[1]
            rungs.insert(i + 1, (rungs[i] + rungs[i + 1]) // 2 // SHORT_STEP_US * SHORT_STEP_US)
        return rungs

    def _ladder(self, samples, valve):
        """On-times for a valve: the reach (below), plus midpoints where dP jumps most.

        The jump between neighbouring rungs is judged from the samples of exactly those
        on-times started nearest a mid-range pressure, each of the paper's pressures and the
        range edge."""
        own = _own(samples, valve)
        ladder = self._reach(samples, own, valve)
        edge = _edge(valve)
        cap = self.max_rungs + len(ladder) - len(self.base)  # refinements besides any extension
        # Judged at a mid-range pressure from samples near it, and, from samples started close to
        # them (the change moves fast with pressure), at each of the paper's pressures (their
        # rungs are measured first) and at the edge the longest pulses start from.  At 0.35 mm
        # the steepest jump is in long deflations from 30-40 kPa (7 kPa between 4 and 5 s),
        # which neither mid-range nor the edge show.
        judges = ((REFINE_AT_PA, 10000), (edge, EDGE_PA)) + tuple((p, 1250) for p in PAPER_PRESSURES_PA)
        while len(ladder) < cap:
            gaps = []
            for at, within in judges:
                dps = [_nearest_dp(own, t, at, within) for t in ladder]
                gaps += [(abs(dps[i + 1] - dps[i]), i) for i in range(len(ladder) - 1)
                         if dps[i] is not None and dps[i + 1] is not None and ladder[i + 1] > 1.15 * ladder[i]]
            if not gaps:
                break
            gap, i = max(gaps)
            if gap <= self.gap_pa:
                break
            a = ladder[i]
            mid = int(round(math.sqrt(a * ladder[i + 1])))
            # A midpoint that overruns the range from the edge would never be measured, and the
            # on-times below it with it: move it towards the shorter rung until it fits.
            for _ in range(3):
                shorter = int(round(math.sqrt(a * mid)))
                if self._feasible(samples, valve, mid, edge) or shorter <= 1.15 * a:
                    break
                mid = shorter
            ladder.insert(i + 1, mid)
        return self._short_rungs(samples, valve) + ladder

    def _reach(self, samples, own, valve):
        """The geometric base, extended beyond the nominal valve maximum while the longest rung
        still keeps growing: the table must reach across the whole range from the bottom
        (charge) or top (discharge)."""
        ladder = list(self.base)
        edge = _edge(valve)
        while ladder[-1] * 2 <= self.cap_us:
            # Compared from (nearly) the same start: the change there moves fast with pressure.
            last, prev = _nearest_dp(own, ladder[-1], edge, EDGE_PA), _nearest_dp(own, ladder[-2], edge, EDGE_PA)
            if last is None or prev is None or abs(last) >= 0.9 * (RANGE_PA[1] - RANGE_PA[0]):
                break
            if abs(last) - abs(prev) < self.gap_pa:
                break
            # Double it, or a smaller step if double would overrun the range from the edge:
            # a rung that no experiment can use leaves the on-times below it unmeasured.
            longer = ladder[-1] * 2
            ladder.append(longer if self._feasible(samples, valve, longer, edge) else int(longer / math.sqrt(2)))
        return ladder

    def _bin(self, p_pa):
        """The pressure cell of p_pa.  A chain can end above the range: the top cell stops where
        the reach stops comparing samples with the edge, or the plan would count a cell filled
        by a sample the reach cannot use, and the reach would never grow.  Above it, None."""
        if p_pa > RANGE_PA[1] + EDGE_PA:
            return None
        return min(range(len(self.bins)), key=lambda i: abs(self.bins[i] - p_pa))

    def _predict(self, samples, valve, on_us, p_pa):
        """Expected dP of a pulse, from same-valve samples started near p_pa.

        Between measured on-times it interpolates in log on-time; beyond the longest it grows
        as on_us**0.6 (filling slows as the pressures meet); below the shortest, linearly."""
        own = _own(samples, valve)
        if on_us >= self.base[0]:  # the short pulses say nothing of long ones
            own = [s for s in own if s.on_us >= self.base[0]]
        if not own:
            return None
        near = [s for s in own if abs(s.p_before_pa - p_pa) <= 7500] or own
        by_t = {}
        for s in sorted(near, key=lambda s: abs(s.p_before_pa - p_pa)):
            by_t.setdefault(s.on_us, s.dp_pa)  # the sample started nearest p_pa, per on-time
        if on_us in by_t:
            return by_t[on_us]
        shorter = [t for t in by_t if t < on_us]
        longer = [t for t in by_t if t > on_us]
        if shorter and longer:
            a, b = max(shorter), min(longer)
            w = math.log(on_us / a) / math.log(b / a)
            return by_t[a] + w * (by_t[b] - by_t[a])
        if shorter:
            a = max(shorter)
            return by_t[a] * (on_us / a) ** 0.6
        b = min(longer)
        return by_t[b] * on_us / b

    def _feasible(self, samples, valve, on_us, p_pa):
        if valve == DISCHARGE and self._bin(p_pa) == 0:  # nothing left to vent
            return False
        if valve == CHARGE and _clips(samples, on_us, p_pa):
            return False
        dp = self._predict(samples, valve, on_us, p_pa)
        if dp is None:
            return on_us == self.base[0]
        end = p_pa + dp
        return end <= self.top_pa if valve == CHARGE else end >= -1000

    def _open_cells(self, samples):
        filled = {(s.valve, s.on_us, self._bin(s.p_before_pa)) for s in samples}
        cells = []
        for valve in (CHARGE, DISCHARGE):
            for t in self._ladder(samples, valve):
                for b, centre in enumerate(self.bins):
                    if t < self.base[0] and centre not in SHORT_PRESSURES_PA:
                        continue  # short pulses change little with pressure: every other paper row
                    if (valve, t, b) not in filled and self._feasible(samples, valve, t, centre):
                        cells.append((valve, t, b))
        return cells

    # -- the plan interface ----------------------------------------------------------------
    def next_request(self, samples):
        if len(samples) >= self.budget:
            return None
        p = samples[-1].p_after_pa if samples else 0
        cells = self._open_cells(samples)
        if not cells:
            return None
        # First the longest rung from the edge it starts at: that sample decides whether the
        # ladder must reach further (a full deflation from the top takes seconds).  Then, coarse
        # to fine, the geometric rungs (and any extension) at the paper's pressures, the
        # refinements there, and the pressures between: a budget that runs out then leaves
        # gaps between measured cells, not whole regions unmeasured.
        reaches = {v: self._reach(samples, _own(samples, v), v) for v in (CHARGE, DISCHARGE)}
        if self._out_of_time(samples, max(r[-1] for r in reaches.values())):
            return None
        if self._seek_due(samples):
            # The last pulse again, from where it started, as the paper plan's next experiment
            # would: the seek it takes is what the rig-time estimate needs.
            return Request(samples[-1].valve, samples[-1].on_us, samples[-1].p_before_pa)
        longest = {(v, reaches[v][-1], self._bin(_edge(v))) for v in (CHARGE, DISCHARGE)}
        if not any(c in longest for c in cells):
            # Then the shortest pulse that moves each valve, found from wherever the chain is (a
            # discharge needs something to vent).
            for valve in (CHARGE, DISCHARGE):
                found, t = self._shortest(samples, valve)
                if not found and (valve == CHARGE or p > 10000):
                    return Request(valve, t)
        paper = [c for c in cells if self.bins[c[2]] in PAPER_PRESSURES_PA]
        cells = ([c for c in cells if c in longest] or [c for c in paper if c[1] in reaches[c[0]]] or paper
                 or cells)
        here = self._bin(p)
        per_bin = {}
        for _, _, b in cells:
            per_bin[b] = per_bin.get(b, 0) + 1

        def landing_score(valve, t):
            dp = self._predict(samples, valve, t, p) or 0.0
            return per_bin.get(self._bin(p + dp), 0)

        local = [(v, t) for v, t, b in cells if b == here and self._feasible(samples, v, t, p)]
        if local:
            # Fill a cell here; among them, land where most cells are still open.
            valve, t = max(local, key=lambda c: (landing_score(*c), -c[1]))
            return Request(valve, t)
        # Nothing left here: move towards the nearest pressure with open cells.
        goal = self.bins[min(per_bin, key=lambda b: (abs(self.bins[b] - p), b))]
        valve = CHARGE if goal > p else DISCHARGE
        options = [t for t in self._ladder(samples, valve) if self._feasible(samples, valve, t, p)] or [self.base[0]]

        def miss(t):
            dp = self._predict(samples, valve, t, p)
            return abs(p + (dp or 0.0) - goal)

        return Request(valve, min(options, key=lambda t: (miss(t), t)))

    def _seek_due(self, samples):
        """True when the seek back from the last pulse is one its valve is owed: each valve seeks
        once in every SEEK_EVERY experiments."""
        if self.time_ratio is None or not samples:
            return False
        last = samples[-1]
        if last.target_pa is not None or last.status & CLIPPED or abs(last.dp_pa) <= SEEK_TOL_PA:
            return False
        back = DISCHARGE if last.dp_pa > 0 else CHARGE
        seeks = sum(1 for prev, s in zip(samples, samples[1:]) if _seek_valve(prev, s) == back)
        return seeks < len(samples) // SEEK_EVERY

    def _out_of_time(self, samples, reach_us):
        """True once the rig time spent is 1 / time_ratio of what the paper's grid would take on
        this rig, over the on-times the valves need (the ladder's reach, where that is past the
        nominal maximum: the paper's grid over less would not cover the range)."""
        if self.time_ratio is None:
            return False
        # Estimated from the samples up to the last multiple of ESTIMATE_EVERY (a pure function
        # of the samples still, as a resumed sweep needs), and kept: it moves slowly.
        k = len(samples) - len(samples) % ESTIMATE_EVERY
        if not k:
            return False
        key = (k, reach_us, samples[k - 1])
        if self._paper_s is None or self._paper_s[0] != key:
            self._paper_s = key, PaperPlan(max(self.t_max_us, reach_us)).rig_time_estimate_s(samples[:k])
        paper = self._paper_s[1]
        return paper is not None and sum(s.rig_ms for s in samples) / 1000 * self.time_ratio >= paper

    def remaining(self, samples):
        return min(len(self._open_cells(samples)), self.budget - len(samples))


def _own(samples, valve):
    """A valve's samples whose pulse ran its full on-time (not clipped at the pressure limit)."""
    return [s for s in samples if s.valve == valve and not s.status & CLIPPED]


def _clips(samples, on_us, p_pa):
    """True when a charge of on_us from p_pa is known to reach the pressure limit: one at most as
    long, from at most as high, was clipped there (a charge from higher stays higher).  _predict
    reads only pulses that ran their full time, and without this it took such a pulse for one
    that lands inside the range: zoo:46, a large soft bellows, ran the same clipped charge and
    the discharge back over a hundred times."""
    return any(s.valve == CHARGE and s.status & CLIPPED and s.on_us <= on_us and s.p_before_pa <= p_pa
               for s in samples)


def _seek_valve(prev, s):
    """The valve that seeked sample s back from where prev settled, or None (no seek, or one within
    the tolerance, which opens nothing)."""
    d = 0 if s.target_pa is None else s.target_pa - prev.p_after_pa
    if abs(d) <= SEEK_TOL_PA:
        return None
    return CHARGE if d > 0 else DISCHARGE


def _edge(valve):
    """The pressure a valve's longest pulses start from: the bottom for charge, the top for discharge."""
    return RANGE_PA[0] if valve == CHARGE else RANGE_PA[1]


def _nearest_dp(samples, on_us, p_pa, within_pa=10000):
    """dP of the sample of this on-time started nearest p_pa (None if none is within reach)."""
    cands = [s for s in samples if s.on_us == on_us and abs(s.p_before_pa - p_pa) <= within_pa]
    return min(cands, key=lambda s: abs(s.p_before_pa - p_pa)).dp_pa if cands else None


def make_plan(name, t_max_us, budget=None):
    if name == "paper":
        return PaperPlan(t_max_us)
    if name == "fast":  # a budget given is the user's: it replaces both default limits
        return FastPlan(t_max_us, budget=budget, time_ratio=None) if budget else FastPlan(t_max_us)
    raise ValueError(f"unknown plan {name!r} (choose paper or fast)")

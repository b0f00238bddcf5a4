"""The time potential of a valve: how long an open valve takes between two pressures.

While a valve is open long enough for its opening transient not to matter, the pressure moves
as dp/dt = f(p): the flow through the valve at that pressure into (or out of) the volume the
actuator has there.  The time from p_a to p_b is then S(p_b) - S(p_a) for one function S,
whatever pressure the pulse started at, and a settled change is the same trajectory run for
the on-time, less a constant (the valve's delays and the relaxation after it closes).  Fitted
to the long pulses of a calibration (least squares over S's slopes, which are kept positive,
and a smoothness term), S carries each sample along the trajectory it lies on: between two
on-times a row has measured, and from one start pressure to the next, the pressure moves along
S, not along a line.  On zoo:0 the inversion along lines read 50 -> 5 kPa as 3.23 s, where the
valve takes 3.29 s (the pressure falls faster once the piston is back on its stop); S fitted to
that calibration's long pulses predicts 3.287 s.
"""

import numpy as np

from shared.valves import CHARGE

NODE_PA = 1000  # S is piecewise linear between nodes this far apart
# Past the table's range: a charge from its top settles above it.  A pulse that settled higher
# ran towards the supply, where the pressure stalls; S cannot tell its time, and fitted it bent
# S far below (zoo:21's charges: 90 % within 0.84 kPa with such pulses, 0.11 without).
TOP_PA = 70000
LONG_US = 50000  # pulses this long are mostly the valve held open (its delays: the fit's constant)
MIN_DP_PA = 1000  # a change this large moves the pressure along S (smaller ones: the sensor's noise)
VENT_END_PA = 2000  # a deflation that ends below this has run into the vent floor, not along S
# Weight of neighbouring slopes' difference, in units of one sample's equation: the best of
# 0.1, 0.3, 1 and 3 at predicting one half of a calibration's long pulses from the other, over
# the 14 plants tried (3 tells a noisy vent better, 0.3 a sharp knee).
SMOOTH = 1.0
MIN_SAMPLES = 10  # long pulses in each half of the check, at the least (S has 70 slopes)
# S holds where, fitted to every other long pulse, it tells 90 % of the rest where they settled
# within this: the lines' own landing error on long pulses (p90 0.04-0.15 kPa on 9 plants).
# Timing them within 5 % let paper-0.6's charges in, 1.3 kPa off (a 1 ms error is 0.3 kPa there).
FIT_P90_PA = 150
MIN_SLOPE = 0.01  # of the median slope: where the samples leave S flat it still grows


class Potential:
    """S(p) in us, increasing with p: a charge takes S(p1) - S(p0), a deflation S(p0) - S(p1)."""

    def __init__(self, nodes_pa, s_us):
        self.nodes_pa, self.s_us = nodes_pa, s_us

    def at(self, p_pa):
        return np.interp(p_pa, self.nodes_pa, self.s_us)

    def pressure(self, s_us):
        return np.interp(s_us, self.s_us, self.nodes_pa)

    def duration(self, p0_pa, dp_pa, valve):
        """S-time of a change of |dp_pa| from p0_pa: the trajectory's own clock."""
        p1 = p0_pa + dp_pa if valve == CHARGE else p0_pa - dp_pa
        return np.abs(self.at(p1) - self.at(p0_pa))

    def change(self, p0_pa, duration_us, valve):
        """|dP| after duration_us of S-time from p0_pa (the inverse of duration)."""
        s0 = self.at(p0_pa)
        p1 = self.pressure(s0 + duration_us if valve == CHARGE else s0 - duration_us)
        return np.abs(p1 - p0_pa)


def on_path(p0_pa, dp_pa, valve):
    """Where a settled change of |dp_pa| from p0_pa stays on the trajectory: any charge, and a
    deflation that ends at VENT_END_PA or above."""
    p0_pa, dp_pa = np.broadcast_arrays(np.asarray(p0_pa, float), np.asarray(dp_pa, float))
    return np.ones(p0_pa.shape, bool) if valve == CHARGE else p0_pa - dp_pa >= VENT_END_PA


def fit(samples, valve):
    """The Potential of a valve from the long pulses of a calibration, or None where there are
    too few of them or S does not describe them: fitted to every other pulse, S must tell 90 %
    of the rest where they settled within FIT_P90_PA, and the same the other way round (in
    sample it would fit the noise of a valve that no one trajectory describes)."""
    own = [s for s in samples if s.valve == valve and not s.status and s.on_us >= LONG_US
           and abs(s.dp_pa) >= MIN_DP_PA and on_path(s.p_before_pa, abs(s.dp_pa), valve)
           and max(s.p_before_pa, s.p_after_pa) < TOP_PA]
    if len(own) < 2 * MIN_SAMPLES:
        return None
    p0 = np.array([s.p_before_pa for s in own], float)
    p1 = np.array([s.p_after_pa for s in own], float)
    t = np.array([s.on_us for s in own], float)
    lo, hi = np.minimum(p0, p1), np.maximum(p0, p1)
    half = np.arange(len(own)) % 2 == 0
    err = []
    for part in (half, ~half):
        pot, c = _solve(lo[part], hi[part], t[part])
        if pot is None:
            return None
        q = ~part
        err += list(np.abs(pot.change(p0[q], t[q] - c, valve) - np.abs(p1[q] - p0[q])))
    if np.percentile(err, 90) > FIT_P90_PA:
        return None
    return _solve(lo, hi, t)[0]


def _solve(lo, hi, t):
    """(Potential, constant) by least squares over the pulses spanning lo..hi in t us each."""
    n = TOP_PA // NODE_PA
    edges = np.arange(n + 1) * NODE_PA
    # Each pulse: the sum over the intervals it crossed of slope x the span it crossed, plus the
    # constant, is its on-time; weighted by 1/sqrt(on-time), as the sensor's noise in its end
    # is a time error that grows with the slope there, not with the pulse.
    a = np.clip(np.minimum(edges[1:], hi[:, None]) - np.maximum(edges[:-1], lo[:, None]), 0, None)
    w = 1.0 / np.sqrt(t)
    rows = np.hstack([a, np.ones((len(t), 1))]) * w[:, None]
    smooth = np.zeros((n - 1, n + 1))
    smooth[np.arange(n - 1), np.arange(n - 1)] = 1.0
    smooth[np.arange(n - 1), np.arange(1, n)] = -1.0
    smooth *= SMOOTH * NODE_PA * float(np.median(w))
    m = np.vstack([rows, smooth])
    y = np.concatenate([t * w, np.zeros(n - 1)])
    free = np.ones(n + 1, bool)
    x = np.zeros(n + 1)
    for _ in range(n):  # least squares, slopes that come out negative pinned to zero
        x[:] = 0.0
        x[free] = np.linalg.lstsq(m[:, free], y, rcond=None)[0]
        neg = free[:n] & (x[:n] <= 0.0)
        if not neg.any():
            break
        free[:n] &= ~neg
    slopes, c = x[:n], x[n]
    covered = a.sum(axis=0) > 0
    if not covered.any() or np.median(slopes[covered]) <= 0:
        return None, 0.0
    slopes = np.maximum(slopes, MIN_SLOPE * np.median(slopes[covered]))
    return Potential(edges.astype(float), np.concatenate(([0.0], np.cumsum(slopes * NODE_PA)))), c

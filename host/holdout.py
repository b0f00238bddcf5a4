"""Held-out accuracy: random pulses on the rig, settled change against the table's prediction."""

import random

import numpy as np

from shared.valves import CHARGE, DISCHARGE

TOP_PA = 55000


def predicted_dp(lut, p_pa, valve, on_us, e_max=60000):
    """The change the table says on_us makes from p_pa: the smallest |error| it answers with on_us.

    None when on_us lies beyond what the table covers from there."""
    sign = 1 if valve == CHARGE else -1
    if lut.on_time_us(p_pa, sign * e_max) < on_us:
        return None
    lo, hi = 0, e_max
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if lut.on_time_us(p_pa, sign * mid) >= on_us:
            hi = mid
        else:
            lo = mid
    return sign * hi


SHORT_US = 20000  # the paper's shortest on-time; below it the valve opens partly


def run(rig, lut, n, seed=0, t_min_us=SHORT_US, progress=None, t_max_us=None, short_share=0.25):
    """Fire n random pulses (seeded); return a list of (sample, predicted_pa, error_pa).

    progress(done, n, rig_s), when given, follows the pulses and the rig time they take.

    On-times are uniform from t_min_us to what the table says reaches 55 kPa up or 90 % of the
    way down, capped at t_max_us when given (to compare tables on a common range).  A share of
    them (short_share) are shorter than that, from the shortest the table knows at that pressure:
    the valve's partial openings, where the change rises fastest.  They are timed to the
    microsecond, as a board's hardware timer ends them, so they fall between the calibration's
    on-times as a controller's do."""
    rng = random.Random(seed)
    out = []
    rig_s = 0.0
    while len(out) < n:
        valve = rng.choice((CHARGE, DISCHARGE))
        p0 = rng.uniform(5000 if valve == DISCHARGE else 0, 50000)
        reach = TOP_PA - p0 if valve == CHARGE else -0.9 * p0
        t_reach = lut.on_time_us(int(p0), int(reach))
        if t_max_us is not None:
            t_reach = min(t_reach, t_max_us)
        if t_reach <= t_min_us:
            continue
        on_us = int(rng.uniform(t_min_us, t_reach))
        if rng.random() < short_share:
            sign = 1 if valve == CHARGE else -1
            shortest = lut.on_time_us(int(p0), sign * max(1, lut.resolution_pa(int(p0), sign)))
            if not 0 < shortest < t_min_us:
                continue
            on_us = rng.randint(shortest, t_min_us - 1)
        s = rig.experiment(valve, on_us, int(p0))
        rig_s += s.rig_ms / 1000.0
        out += judge(lut, [s])
        if progress:
            progress(len(out), n, rig_s)
    return out


def judge(lut, samples):
    """(sample, predicted_pa, error_pa) for the measured samples the table covers."""
    out = []
    for s in samples:
        pred = predicted_dp(lut, s.p_before_pa, s.valve, s.on_us)
        if pred is not None:
            out.append((s, pred, s.dp_pa - pred))
    return out


def summary_kpa(results):
    err = np.abs([e for _, _, e in results]) / 1000.0
    return {"median_kpa": float(np.median(err)), "p95_kpa": float(np.percentile(err, 95)), "n": len(err)}

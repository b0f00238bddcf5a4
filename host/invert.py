"""Invert calibration samples into the two tables of the LUT blob (paper Sec. III-B).

For each valve and on-time, the settled changes measured at scattered initial pressures are
interpolated onto the uniform pressure rows that they bracket or lie close to (a pulse shorter
than 20 ms across the fast plan's 15 kPa between its short-rung pressures; past the first
or last sample, along the secant to a sample at least SECANT_PA away; a deflation as the
fraction of the pressure above the vent floor that it releases, which hardly moves with the
start pressure, where the change itself falls to zero with it); between such
on-times a row is left to interpolate along on-time (the change moves fast with the start
pressure, so copying a sample from kilopascals away is worse), and only past them does it take
the nearest samples up to FAR_PA away.  Along each row, dP(t_on) is made monotone by
isotonic regression (pool-adjacent-violators), then inverted onto the error axis by linear
interpolation.  The error axis is fine over the changes of the pulses shorter than the paper's
20 ms (where a valve that opens partly makes its change bend) and coarse beyond.  Where a row's
pulses start to move the pressure, a still pulse that moved a little lies on the valve's ramp
and the line to the first that moved holds; one that moved nothing may sit under a cliff, and
the row starts where the next segment, drawn back, reaches zero.  Pulses of 50 ms or more move
the pressure along one trajectory per valve (host/potential.py): where its time potential fits
the calibration, a long pulse's samples carry to other rows along it, not along a line in
pressure, and a row interpolates between its on-times, and past its longest, in the
trajectory's own time, not in pressure.  The change of the shortest
on-time, or the plan's smallest move if larger, is the row's dead zone; errors below it keep
the on-time of that change in the cells (the lookup returns 0 there, and interpolates from
them).  Beyond the largest measured change the on-time is extrapolated along the last
segment, up to the valve maximum; a row whose change stopped growing (vented to the floor)
answers larger errors with the shortest on-time that gets there.
"""

from dataclasses import dataclass

import numpy as np

from host import potential
from host.plans import SHORT_MOVE_PA, SHORT_NEAR_PA, SHORT_PRESSURES_PA, T_MIN_US
from shared.blob import build
from shared.experiment import CLIPPED
from shared.valves import CHARGE, DISCHARGE

# Rows twice as dense as the fast plan's pressure cells: the lookup interpolates the inverse
# linearly between rows, and near a full vent the on-time for an error moves steeply with the
# start pressure (held-out p95 0.46-0.62 -> 0.31-0.46 kPa, the same samples).
P_AXIS = (0, 1250, 45)  # p0, step, points: 0 .. 55 kPa
E_AXIS = (0, 1375, 41)  # e0, step, points: 0 .. 55 kPa, the coarse segment
# The fine segment: this many steps up to the largest change measured with a pulse shorter than
# the paper's 20 ms, where a valve that opens partly bends the change (on paper-0.6 at 41 kPa the
# coarse axis read a -0.5 kPa error as 6.1 ms where 4 ms makes it).  On 6 plants x 4 references,
# against the coarse axis alone: inverse-plus SS RMSE x0.95 and openings x0.98 in the median,
# paper-0.6 large-step 37 -> 14 openings; a 275 Pa axis all over gave x0.91 / x0.97 at 5x the
# blob, and 40 steps here no more than 20.
FINE_STEPS = 20
NEAR_PA = 2500  # an on-time's samples tell a row this close to one of them, or between two of
SPAN_PA = 7500  # them this far apart; a row interpolates other on-times from its neighbours in
FAR_PA = 7500  # on-time, and past its first or last takes the nearest samples up to this far
# The fast plan measures its rungs under 20 ms at SHORT_PRESSURES_PA only, 15 kPa apart (each
# within SHORT_NEAR_PA): between two of them, a short pulse's share of the 20 ms rung's change
# moves smoothly with the start pressure (forward_grid), and the row's neighbours in on-time are
# milliseconds away, where the change bends (zoo:3 at 35 kPa: 4.75 ms 3.06 kPa, then nothing
# told to 20 ms; along on-time the row read a 5 kPa error as 7 ms, where 6 ms makes it, and
# small steps overshot by 1.7 kPa).
SHORT_SPAN_PA = max(np.diff(SHORT_PRESSURES_PA)) + 2 * SHORT_NEAR_PA
SECANT_PA = 2000  # a slope to extrapolate along spans at least this much (noise stays small)
UNREACHABLE_PA = 65535
SATURATED_PA = 200  # a row's change that grows less than this has stopped growing
# A settled change this large is the valve's, not the sensor's: the change is the difference of
# two means of 25 readings, 5.7 Pa rms at the sensor's ~20 Pa; this is 4.4 of those.
RAMP_PA = SHORT_MOVE_PA // 4
LAG_DP_PA = 2000  # charges this large tell how far the pressure runs ahead of the wall


class InversionError(ValueError):
    """The samples cannot give a valid table; str() says why."""


@dataclass
class ValveTable:
    valve: int
    e_axis: tuple  # (e0, step, points, fine step, fine steps): error_axis()
    on_times_us: np.ndarray  # the calibrated on-times, ascending
    forward_pa: np.ndarray  # rows x on-times: monotone settled |dP| (NaN where no data)
    cells_us: np.ndarray  # rows x errors: the inverse, on-time in us
    dead_zone_pa: np.ndarray  # rows
    along_trajectory: bool = False  # long pulses inverted along the time potential (host/potential.py)


def pava(y, w):
    """Isotonic (non-decreasing) least-squares fit of y with weights w."""
    vals, wts, cnt = [], [], []
    for yi, wi in zip(y, w):
        vals.append(float(yi))
        wts.append(float(wi))
        cnt.append(1)
        while len(vals) > 1 and vals[-2] > vals[-1]:
            tw = wts[-2] + wts[-1]
            v = (vals[-2] * wts[-2] + vals[-1] * wts[-1]) / tw
            c = cnt[-2] + cnt[-1]
            vals[-2:], wts[-2:], cnt[-2:] = [v], [tw], [c]
    return np.repeat(vals, cnt)


def pchip(x, xs, ys):
    """Monotone piecewise-cubic (Fritsch-Carlson) interpolation of increasing xs, ys at x."""
    h = np.diff(xs)
    delta = np.diff(ys) / h
    m = np.zeros_like(ys)
    m[0], m[-1] = delta[0], delta[-1]
    for i in range(1, len(xs) - 1):
        if delta[i - 1] * delta[i] > 0:
            w1, w2 = 2 * h[i] + h[i - 1], h[i] + 2 * h[i - 1]
            m[i] = (w1 + w2) / (w1 / delta[i - 1] + w2 / delta[i])
    x = np.clip(x, xs[0], xs[-1])
    k = np.clip(np.searchsorted(xs, x) - 1, 0, len(xs) - 2)
    t = (x - xs[k]) / h[k]
    h00, h10, h01, h11 = 2 * t**3 - 3 * t**2 + 1, t**3 - 2 * t**2 + t, -2 * t**3 + 3 * t**2, t**3 - t**2
    return h00 * ys[k] + h10 * h[k] * m[k] + h01 * ys[k + 1] + h11 * h[k] * m[k + 1]


def rows_pa(p_axis=P_AXIS):
    p0, dp, n = p_axis
    return p0 + dp * np.arange(n)


def error_axis(times, grid, e_axis=E_AXIS):
    """(e0, step, points, fine step, fine steps) over e_axis's span: FINE_STEPS steps up to the
    largest change of the on-times shorter than T_MIN_US (in grid, rows x times), then e_axis's
    step; uniform where no such on-time was measured or its changes are too large to refine."""
    e0, de, n = e_axis
    short = np.flatnonzero(times < T_MIN_US)
    knee = np.nanmax(grid[:, short]) if len(short) and not np.all(np.isnan(grid[:, short])) else 0.0
    fine = int(np.ceil(knee / FINE_STEPS))
    if fine < 1 or fine >= de:
        return (e0, de, n, 0, 0)
    coarse = int(np.ceil((de * (n - 1) - fine * FINE_STEPS) / de))
    return (e0, de, FINE_STEPS + coarse + 1, fine, FINE_STEPS)


def errors_pa(e_axis):
    """The errors of an error_axis()'s columns."""
    e0, de, n, fine, n_fine = e_axis
    j = np.arange(n)
    return e0 + np.where(j <= n_fine, fine * j, fine * n_fine + de * (j - n_fine))


def forward_grid(samples, valve, p_axis=P_AXIS, pot=None):
    """(on-times, rows x on-times |dP| with NaN where unknown, counts) for one valve.  With a
    time potential (host/potential.py), a long pulse's samples carry to other rows along it."""
    rows = rows_pa(p_axis)
    own = [s for s in samples if s.valve == valve and not s.status & CLIPPED]
    times = np.array(sorted({s.on_us for s in own}), dtype=float)
    grid = np.full((len(rows), len(times)), np.nan)
    counts = np.zeros_like(grid)
    sign = 1.0 if valve == CHARGE else -1.0
    # A deflation is interpolated as the fraction it vents of the pressure above the floor
    # the valve vents to (the lowest settled end seen); a charge as the change itself.
    floor = min(s.p_after_pa for s in own) if own and valve == DISCHARGE else None

    def across(p, d):
        # The change along the rows, from an on-time's (start pressure, change) points.
        if floor is None:
            return extend(rows, p, d)
        vented = np.minimum(extend(rows, p, d / np.maximum(p - floor, 500.0)), 1.0)
        return vented * np.maximum(rows - floor, 0.0)

    def points(t):
        return _merge(sorted((s.p_before_pa, sign * s.dp_pa) for s in own if s.on_us == t))

    # The shortest rung from T_MIN_US on is measured every 2.5 kPa (the plan's pressure cells), a
    # shorter pulse at SHORT_PRESSURES_PA only: across those, its share of that rung's change is
    # carried (the volume the actuator has at a pressure turns the same flow into the same share
    # of pressure).  Across a soft wall's knee the share stays within 0.24-0.35 where the change
    # moves 4x (held-out zoo:25's vents, 5 to 7.5 kPa; docs/lut-format.md).
    base_t = times[times >= T_MIN_US]
    base = across(*points(base_t[0])) if len(base_t) else None
    told = np.zeros(grid.shape, bool)  # the on-time's samples tell this row (else only FAR_PA away)
    for k, t in enumerate(times):
        p, d = points(t)
        near = np.min(np.abs(rows[:, None] - p[None, :]), axis=1)
        if base is not None and t < T_MIN_US:
            b = np.interp(p, rows, base)
            share = base * extend(rows, p, d / np.maximum(b, SHORT_MOVE_PA))
            # where the 20 ms pulse moves further than a row's neighbours tell (SPAN_PA), its
            # change is no longer the wall's there (paper-0.9's charges cross a knee at 40 kPa)
            est = np.where(base <= SPAN_PA, share, across(p, d))
        else:
            est = across(p, d)
        # A long pulse's samples carry along the time potential (host/potential.py), down to
        # VENT_END_PA: a deflation that ended nearer the floor left the trajectory it fitted.
        kept = potential.on_path(p, d, valve)
        if pot is not None and t >= potential.LONG_US and kept.any():
            moved = pot.change(rows, extend(rows, p[kept], pot.duration(p[kept], d[kept], valve)), valve)
            est = np.where(potential.on_path(rows, moved, valve), moved, est)
        told[:, k] = near <= NEAR_PA
        if len(p) > 1:
            hi = np.clip(np.searchsorted(p, rows), 1, len(p) - 1)
            told[:, k] |= (rows >= p[0]) & (rows <= p[-1]) & (p[hi] - p[hi - 1] <= (SHORT_SPAN_PA if t < T_MIN_US else SPAN_PA))
        ok = (near <= FAR_PA) | told[:, k]  # told midway between two short-rung samples 17 kPa apart too
        grid[ok, k] = est[ok]
        counts[ok, k] = 1.0 / (1.0 + near[ok] / 1000.0)
    # Between on-times that tell a row, interpolating along the row beats copying a sample from
    # kilopascals away (dP moves fast with the start pressure); past them there is no better guess.
    for g in range(len(rows)):
        k = np.flatnonzero(told[g])
        if len(k):
            between = np.arange(k[0], k[-1] + 1)
            drop = between[~told[g, between]]
            grid[g, drop] = np.nan
            counts[g, drop] = 0.0
    return times, grid, counts


def extend(x, xs, ys):
    """pchip inside the samples; beyond them, along the secant to the nearest sample at least
    SECANT_PA away (constant if there is none)."""
    if len(xs) == 1:
        return np.full(len(x), ys[0])
    y = pchip(x, xs, ys)
    lo = np.flatnonzero(xs >= xs[0] + SECANT_PA)
    hi = np.flatnonzero(xs <= xs[-1] - SECANT_PA)
    if len(lo):
        j = lo[0]
        y = np.where(x < xs[0], ys[0] + (x - xs[0]) * (ys[j] - ys[0]) / (xs[j] - xs[0]), y)
    if len(hi):
        j = hi[-1]
        y = np.where(x > xs[-1], ys[-1] + (x - xs[-1]) * (ys[-1] - ys[j]) / (xs[-1] - xs[j]), y)
    return y


def _merge(points, within_pa=300):
    """Average (pressure, dP) points that start within within_pa of each other."""
    groups = []
    for p, d in points:
        if groups and p - groups[-1][0][-1] <= within_pa:
            groups[-1][0].append(p)
            groups[-1][1].append(d)
        else:
            groups.append(([p], [d]))
    return (np.array([np.mean(g[0]) for g in groups]), np.array([np.mean(g[1]) for g in groups]))


def invert_valve(samples, valve, t_max_us, p_axis=P_AXIS, e_axis=E_AXIS):
    pot = potential.fit(samples, valve)
    times, grid, weights = forward_grid(samples, valve, p_axis, pot)
    if len(times) < 2:
        raise InversionError(f"{'charge' if valve == CHARGE else 'discharge'} valve: fewer than 2 on-times measured")
    axis = error_axis(times, grid, e_axis)
    errors = errors_pa(axis)
    ne = len(errors)
    cells = np.full((grid.shape[0], ne), times[0])
    dead = np.full(grid.shape[0], float(UNREACHABLE_PA))
    forward = np.full_like(grid, np.nan)
    known = np.zeros(grid.shape[0], bool)
    for g in range(grid.shape[0]):
        ok = ~np.isnan(grid[g])
        if ok.sum() < 2:
            continue
        known[g] = True
        # A row's shortest on-time is its own: the plan tries pulses below the shortest that
        # moves the pressure at one pressure only, and measures short rungs at every other row.
        t, d = times[ok], pava(grid[g, ok], weights[g, ok])
        forward[g, ok] = d
        if d[-1] <= max(d[0], 0.0) + 200.0:
            continue  # no on-time changes the pressure here (deflation at 0 kPa, say)
        d = np.maximum(d, 0.0)
        # Between a row's longest on-time that moved nothing and its shortest that moved, the
        # valve starts to open.  A still pulse that moved a little (paper-0.9 at 20 kPa: 2.75 ms,
        # 81 Pa; 3 ms, 357 Pa) lies on a ramp, and the line between them holds.  One that moved
        # nothing may sit just below a cliff (zoo:17: nothing up to 3.85 ms, 0.26 kPa at 3.9):
        # there the line starts where the next segment, drawn back, reaches zero, so that a
        # pulse it reads moves the pressure (the line from 3.75 ms read 0.1-0.2 kPa as pulses
        # that moved nothing, and every look fired them again).
        first = int(np.argmax(d >= SHORT_MOVE_PA))
        if 0 < first < len(d) - 1 and d[first - 1] < RAMP_PA and d[first + 1] > d[first]:
            slope = (d[first + 1] - d[first]) / (t[first + 1] - t[first])
            onset = max(t[first - 1], t[first] - d[first] / slope)
            t, d = np.concatenate(([onset], t[first:])), np.concatenate(([0.0], d[first:]))
        d = d + np.arange(len(d)) * 1e-3  # strictly increasing for the inverse
        # The smallest change the plan counts as the valve's: below it a pulse moves the
        # pressure by the sensor's noise, and an error that small is no error.
        dead[g] = max(d[0], SHORT_MOVE_PA)
        # Errors below the dead zone hold the on-time of the dead zone's change, not the row's
        # shortest: the lookup interpolates from that cell to the next one, and from a still
        # pulse (zoo:15 at 13 kPa: 2.5 ms moved nothing, 3.75 ms 50 Pa, 4 ms 3.3 kPa) it read
        # every error up to the next column (0.77 kPa) as a pulse that moved nothing.
        inside = pchip(np.maximum(errors, dead[g]), d, t)
        slope = (t[-1] - t[-2]) / max(d[-1] - d[-2], 1e-3)
        beyond = np.minimum(t[-1] + (errors - d[-1]) * slope, t_max_us)
        cells[g] = np.where(errors <= d[-1], inside, np.maximum(beyond, t[-1]))
        # With a time potential, the pressure moves along it between a row's on-times and past
        # the longest: what grows with the on-time is the S-time of a change, not the change.
        # Down to VENT_END_PA only: nearer the vent floor a deflation leaves the trajectory.
        p_row = rows_pa(p_axis)[g]
        kept = potential.on_path(p_row, d, valve)
        if pot is not None and kept.sum() >= 2:
            x = pot.duration(p_row, d[kept], valve) + np.arange(kept.sum()) * 1e-6
            xe = pot.duration(p_row, np.maximum(errors, dead[g]), valve)
            tt = t[kept]
            timed = np.where(xe <= x[-1], pchip(np.maximum(xe, x[0]), x, tt), tt[-1] + (xe - x[-1]))
            reach = potential.on_path(p_row, errors, valve)
            cells[g] = np.maximum.accumulate(np.where(reach, np.minimum(timed, t_max_us), cells[g]))
        # A row whose change stopped growing over the last doubling of the on-time (vented to
        # the floor) answers any larger error with the shortest on-time that gets there, not
        # the valve maximum: the lookup interpolates between rows, and a neighbour's 5 s vent
        # stretched this row's sub-second ones (from 5.6 kPa, 750 ms was read as -4.3 kPa,
        # not the -5.5 it makes).
        half = min(np.searchsorted(t, t[-1] / 2), len(t) - 2)
        if d[-1] - d[half] < SATURATED_PA:
            cells[g] = np.minimum(cells[g], t[np.argmax(d >= d[-1] - SATURATED_PA)])
        cells[g] = np.maximum(cells[g], t[0])
    if not known.any() or np.all(dead >= UNREACHABLE_PA):
        raise InversionError(f"{'charge' if valve == CHARGE else 'discharge'} valve: the settled pressure does not "
                             "grow with on-time anywhere (is the supply off, or is there a leak?)")
    # Rows the samples never came near borrow the nearest row that has data.
    have = np.flatnonzero(known)
    for g in np.flatnonzero(~known):
        src = have[np.argmin(np.abs(have - g))]
        cells[g], dead[g], forward[g] = cells[src], dead[src], forward[src]
    return ValveTable(valve, axis, times, forward, cells, dead, pot is not None)


def check_monotone(samples):
    """Refuse data in which dP does not grow with on-time (supply off, leak, stuck valve)."""
    for valve, name in ((CHARGE, "charge"), (DISCHARGE, "discharge")):
        times, grid, _ = forward_grid(samples, valve)
        rising = falling = 0
        for row in grid:
            ok = ~np.isnan(row)
            if ok.sum() >= 3 and np.ptp(row[ok]) > 0:
                c = np.corrcoef(times[ok], row[ok])[0, 1]
                rising += c > 0.5
                falling += c < 0.0
        if rising == 0 or falling > rising:
            raise InversionError(f"{name} valve: the settled change does not grow with on-time "
                                 f"({rising} rows rise, {falling} fall); is the supply off, or is there a leak?")


def overshoot_pct(samples):
    """How far a charge's pressure peaks past where it settles, in % of its settled change: the
    median over clean charges of at least LAG_DP_PA (smaller ones are the valve's transient and
    the sensor's noise).  None without such charges.  inverse-plus reads it (shared/inverse_plus.py)."""
    vals = [(s.p_peak_pa - s.p_after_pa) * 100 / (s.p_after_pa - s.p_before_pa) for s in samples
            if s.valve == CHARGE and not s.status and s.p_after_pa - s.p_before_pa >= LAG_DP_PA]
    return int(round(float(np.median(vals)))) if vals else None


def settle_ms(samples):
    """The settle wait the controller should use: the 90th percentile of the measured ones."""
    vals = [s.settle_ms for s in samples if not s.status & CLIPPED]
    return int(np.ceil(np.percentile(vals, 90))) if vals else 3000


def build_blob(samples, t_max_us, meta, p_axis=P_AXIS, e_axis=E_AXIS):
    """The LUT blob (shared.blob layout) and the two ValveTables it was made from."""
    check_monotone(samples)
    # A plan may calibrate past the nominal valve maximum (a slow wall); the table may use that.
    t_max_us = max([t_max_us] + [s.on_us for s in samples if not s.status & CLIPPED])
    tables = [invert_valve(samples, v, t_max_us, p_axis, e_axis) for v in (CHARGE, DISCHARGE)]
    t_top = max(t_max_us, max(int(t.cells_us.max()) for t in tables))
    unit = max(1, -(-t_top // 65535))
    packed = []
    for t in tables:
        units = np.clip(np.round(t.cells_us / unit), 1, 65535).astype(int)
        dz = np.clip(np.ceil(t.dead_zone_pa), 0, UNREACHABLE_PA).astype(int)
        e0, de, _, fine, n_fine = t.e_axis
        packed.append((t.valve, p_axis[0], p_axis[1], e0, de, int(-(-t_max_us // unit)),
                       [int(x) for x in units.ravel()], [int(x) for x in dz], fine, n_fine))
    ov = overshoot_pct(samples)
    meta = dict(meta) if ov is None else dict(meta, overshoot_pct=ov)
    text = "\n".join(f"{k}={v}" for k, v in meta.items())
    return build(packed, unit, min(65535, settle_ms(samples)), text), tables

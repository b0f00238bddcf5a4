"""host/invert.py and host/plans.py on synthetic samples: the fit, the edges, the plan's order."""

import math

import numpy as np

from host.invert import E_AXIS, FAR_PA, FINE_STEPS, SECANT_PA, SPAN_PA, errors_pa, extend, forward_grid, invert_valve, overshoot_pct, pava, rows_pa
from host.plans import (ESTIMATE_EVERY, PAPER_PRESSURES_PA, RIG_TIME_RATIO, SEEK_EVERY, SHORT_MOVE_PA,
                        SHORT_FINE_US, SHORT_PRESSURES_PA, SHORT_REFINE, SHORT_RUNGS_US, SHORT_STEP_US, FastPlan, PaperPlan)
from host.rig import Sample
from shared.experiment import CLIPPED
from shared.valves import CHARGE, DISCHARGE


def sample(valve, on_us, p0, dp):
    return Sample(valve, on_us, None, int(p0), int(p0 + dp), int(max(p0, p0 + dp)), 500, 0, 1000)


def test_pava_is_the_monotone_least_squares_fit():
    fit = pava([1.0, 3.0, 2.0, 4.0, 0.0], [1, 1, 1, 1, 1])
    assert np.allclose(fit, [1.0, 2.25, 2.25, 2.25, 2.25])  # 3, 2, 4, 0 pool to their mean


def test_extend_follows_the_secant_past_the_samples():
    xs = np.array([5000.0, 5500.0, 9000.0, 13000.0])
    ys = 2.0 * xs
    y = extend(np.array([0.0, 20000.0]), xs, ys)
    # The slope spans at least SECANT_PA: 5000 -> 9000 below (not the 500 Pa to 5500), 9000 -> 13000 above.
    assert SECANT_PA <= 4000
    assert np.allclose(y, [0.0, 40000.0])


def test_extend_is_flat_without_a_distant_sample():
    xs = np.array([5000.0, 5400.0])
    ys = np.array([100.0, 900.0])  # a steep slope over 400 Pa is mostly noise: not extrapolated
    assert np.allclose(extend(np.array([0.0, 9000.0]), xs, ys), [100.0, 900.0])


def vent(p0, t_us):
    """A deflation that releases a fixed fraction of the pressure: dP = -p0 (1 - exp(-t/tau))."""
    return -p0 * (1.0 - math.exp(-t_us / 200000.0))


def test_deflation_rows_below_the_samples_scale_with_their_pressure():
    times = (20000, 100000, 400000)
    samples = [sample(DISCHARGE, t, p0, vent(p0, t)) for t in times for p0 in (9000, 14000, 30000, 45000)]
    samples.append(sample(DISCHARGE, 2000000, 9000, -9000))  # a full vent: the floor is 0 Pa
    on, grid, _ = forward_grid(samples, DISCHARGE)
    rows = rows_pa()
    for k, t in enumerate(on[:3]):
        for g in np.flatnonzero((rows >= 2500) & (rows < 9000)):
            # A change copied from 9 kPa would be too large for a row at 2.5-7.5 kPa.
            assert abs(grid[g, k] - abs(vent(rows[g], t))) < 30, (t, rows[g], grid[g, k])
            assert grid[g, k] <= rows[g]


def test_a_row_vented_to_the_floor_answers_larger_errors_with_the_pulse_that_gets_there():
    # Past the shortest vent that reaches the floor, longer ones change nothing: larger errors
    # get that on-time, not the valve maximum, which the lookup would blend into the next row.
    times = (20000, 100000, 200000, 400000, 800000, 1600000, 3200000)
    samples = [sample(DISCHARGE, t, p0, vent(p0, t)) for t in times for p0 in range(0, 55001, 2500)]
    table = invert_valve(samples, DISCHARGE, 5000000)
    errors = errors_pa(table.e_axis)
    g = list(rows_pa()).index(5000)
    row = table.cells_us[g]
    assert np.all(np.diff(row) >= 0)
    assert np.all(row[errors > 5000] == 800000), row  # 0.8 s leaves 92 Pa, under SATURATED_PA
    # A vent ten times slower still grows from 1.6 to 3.2 s: past it, on to the valve maximum.
    slow = [sample(DISCHARGE, t, p0, vent(p0, t / 10)) for t in times for p0 in range(0, 55001, 2500)]
    assert invert_valve(slow, DISCHARGE, 5000000).cells_us[g].max() == 5000000


class ToyRig:
    """A settled pulse in closed form: charge fills towards 100 kPa, discharge vents towards 0."""

    def __init__(self):
        self.p = 0.0

    def experiment(self, valve, on_us, target_pa=None):
        if target_pa is not None:  # a seek lands on its target
            self.p = float(target_pa)
        f = 1.0 - math.exp(-on_us / 3000000.0)
        end = self.p + (100000.0 - self.p) * f if valve == CHARGE else self.p * (1.0 - f)
        s = sample(valve, on_us, self.p, end - self.p)
        s.target_pa = target_pa
        self.p = float(s.p_after_pa)
        return s


class TimedToyRig(ToyRig):
    """The toy, with the rig time an experiment takes: its pulse and its settle, and a seek's 2 s."""

    def experiment(self, valve, on_us, target_pa=None):
        s = super().experiment(valve, on_us, target_pa)
        s.rig_ms = on_us // 1000 + s.settle_ms + (2000 if target_pa is not None else 0)
        return s


def test_a_fast_plan_stops_at_its_share_of_the_paper_plans_rig_time_estimated_as_it_goes():
    plan, rig, samples = FastPlan(900000, budget=5000), TimedToyRig(), []
    while (req := plan.next_request(samples)) is not None:
        samples.append(rig.experiment(req.valve, req.on_us, req.target_pa))
    assert len(samples) < 5000 and plan._open_cells(samples)  # time ran out, not the count
    k = len(samples) - len(samples) % ESTIMATE_EVERY
    reach = max(plan._reach(samples, [s for s in samples if s.valve == v], v)[-1] for v in (CHARGE, DISCHARGE))
    paper = PaperPlan(max(900000, reach)).rig_time_estimate_s(samples[:k])
    spent = [sum(s.rig_ms for s in samples[:n]) / 1000 for n in (len(samples) - 1, len(samples))]
    assert spent[0] * RIG_TIME_RATIO < paper <= spent[1] * RIG_TIME_RATIO, (spent, paper)
    # The estimate counts each paper experiment's pulse, settle, and seek back as the plan's own
    # seeks took them: each valve seeked back once every SEEK_EVERY experiments.
    assert paper > 1326 * (0.02 + 0.5 + 2)
    for valve in (CHARGE, DISCHARGE):
        seeks = [s for prev, s in zip(samples, samples[1:]) if s.target_pa is not None and s.valve == valve]
        assert all(s.target_pa == prev.p_before_pa and s.on_us == prev.on_us
                   for prev, s in zip(samples, samples[1:]) if s in seeks)
        assert len(samples) // SEEK_EVERY - 1 <= len(seeks) <= len(samples) // SEEK_EVERY, (valve, len(seeks))


class ValveToyRig(ToyRig):
    """The toy behind a valve whose pulse of on_us acts as the toy's pulse of raw(on_us)."""

    def __init__(self, raw):
        super().__init__()
        self.raw = raw

    def experiment(self, valve, on_us, target_pa=None):
        s = super().experiment(valve, self.raw(on_us), target_pa)
        s.on_us = on_us
        return s


def opening(on_us):
    # Nothing below 3.3 ms, then open at once (zoo:15's charge went from nothing at 3 ms to
    # 4.3 kPa at 4 ms).
    return 0 if on_us < 3300 else on_us + 150000


def snapping(on_us):
    # A little (0.15 kPa) from 3.3 ms, open at once from 3.8 ms: the change jumps kilopascals
    # within half a millisecond (zoo:15's charge: 0.2 kPa at 3.75 ms, 5 kPa at 4.25).
    return 0 if on_us < 3300 else 3 * on_us // 2 if on_us < 3800 else on_us + 150000


def test_a_fast_plan_finds_the_shortest_pulse_that_moves_to_50_us_where_it_moves_kilopascals():
    # The coarse search's step (a quarter millisecond) would leave a dead zone of kilopascals.
    plan, rig, samples = FastPlan(900000, budget=300, time_ratio=None), ValveToyRig(opening), []
    while (req := plan.next_request(samples)) is not None:
        samples.append(rig.experiment(req.valve, req.on_us, req.target_pa))
    for valve in (CHARGE, DISCHARGE):
        found, t = plan._shortest(samples, valve)
        assert found and 3300 <= t < 3300 + SHORT_FINE_US, (valve, t)
        rungs = plan._short_rungs(samples, valve)
        assert rungs[:len(SHORT_RUNGS_US)] == [t + k for k in SHORT_RUNGS_US]
        assert all(r < 20000 for r in rungs)


def test_a_fast_plan_adds_a_short_rung_where_the_valve_snaps_open():
    plan, rig, samples = FastPlan(900000, budget=500, time_ratio=None), ValveToyRig(snapping), []
    while (req := plan.next_request(samples)) is not None:
        samples.append(rig.experiment(req.valve, req.on_us, req.target_pa))
    found, t = plan._shortest(samples, CHARGE)
    assert found and 3300 <= t < 3300 + SHORT_STEP_US, t  # 0.15 kPa: a quarter millisecond will do
    rungs = plan._short_rungs(samples, CHARGE)
    assert t + SHORT_STEP_US in rungs  # the midpoint of t (0.15 kPa) and t + 0.5 ms (5 kPa)
    assert len(rungs) <= len(SHORT_RUNGS_US) + 1 + SHORT_REFINE
    assert all(r % SHORT_STEP_US == 0 for r in rungs), rungs
    measured = {s.on_us for s in samples if s.valve == CHARGE}
    assert set(rungs) <= measured  # the plan measured every rung it ended with


def test_a_fast_plan_cut_short_leaves_only_cells_between_the_paper_pressures():
    plan, rig, samples = FastPlan(900000, budget=650, time_ratio=None), ToyRig(), []
    while (req := plan.next_request(samples)) is not None:
        samples.append(rig.experiment(req.valve, req.on_us))
    left = plan._open_cells(samples)
    assert len(samples) == 650 and left  # the budget ran out first
    assert all(plan.bins[b] not in PAPER_PRESSURES_PA for _, _, b in left)


def test_a_fast_plan_cut_shorter_has_measured_the_coarse_rungs_at_the_paper_pressures_first():
    # Coarse to fine: the geometric rungs (and any extension) at the paper's pressures come
    # before the refinements there, so a small budget still spans the whole table.
    plan, rig, samples = FastPlan(900000, budget=350, time_ratio=None), ToyRig(), []
    while (req := plan.next_request(samples)) is not None:
        samples.append(rig.experiment(req.valve, req.on_us))
    coarse = {v: plan._reach(samples, [s for s in samples if s.valve == v], v) for v in (CHARGE, DISCHARGE)}
    at_paper = [c for c in plan._open_cells(samples) if plan.bins[c[2]] in PAPER_PRESSURES_PA]
    assert len(samples) == 350
    assert [c for c in at_paper if c[1] in coarse[c[0]]] == []
    assert len([c for c in at_paper if c[1] not in coarse[c[0]]]) > 20  # refinements there still to come


def test_a_sparse_rung_leaves_the_rows_between_its_samples_to_its_neighbours():
    full = [sample(CHARGE, t, p0, 1000 + t // 100) for t in (100000, 400000) for p0 in range(0, 55001, 2500)]
    sparse = [sample(CHARGE, 200000, p0, 3000) for p0 in (29000, 39700)]  # 10.7 kPa apart
    on, grid, _ = forward_grid(full + sparse, CHARGE)
    k = list(on).index(200000)
    rows = rows_pa()
    told = np.abs(rows - 29000) <= 2500
    told |= np.abs(rows - 39700) <= 2500
    between = (rows > 29000) & (rows < 39700) & ~told
    assert between.any() and np.isnan(grid[between, k]).all()
    assert not np.isnan(grid[told, k]).any()


def test_a_short_rung_tells_the_rows_between_the_plans_short_pressures():
    # The fast plan measures a rung under 20 ms at SHORT_PRESSURES_PA only, 15 kPa apart: the rows
    # between take its change across the pressures, not along on-time from rungs milliseconds away.
    # The samples land up to SHORT_NEAR_PA off those pressures, so two can be 17 kPa apart, and
    # the rows midway 8.5 kPa from either (past FAR_PA): they too take the change between them
    # (until they did, zoo:3's charge at 32.5 kPa had a dead zone of 1.5 kPa, its neighbours 0.1).
    full = [sample(CHARGE, t, p0, t // 4) for t in (4000, 20000) for p0 in range(0, 55001, 2500)]
    at = [p0 + (1000 if i % 2 == 0 else -1000) for i, p0 in enumerate(SHORT_PRESSURES_PA)]
    short = [sample(CHARGE, 6000, p, 3000 - p // 50) for p in at]
    on, grid, _ = forward_grid(full + short, CHARGE)
    k = list(on).index(6000)
    rows = rows_pa()
    inside = (rows >= at[0]) & (rows <= at[-1])
    assert (np.min(np.abs(rows[inside, None] - np.array(at)[None, :]), axis=1) > FAR_PA).any()
    assert np.allclose(grid[inside, k], 3000 - rows[inside] / 50, atol=1)
    # A long rung as sparse is still left to its neighbours (test above).
    assert max(np.diff(SHORT_PRESSURES_PA)) > SPAN_PA


def test_a_short_rung_goes_across_the_pressures_as_the_20_ms_rung_does():
    # The 20 ms rung is measured every 2.5 kPa, a short one at SHORT_PRESSURES_PA only: between
    # those, its change goes as the 20 ms rung's, across a wall's knee too (held-out zoo:25's
    # vents: 0.88 kPa for 7 ms at 5 kPa and 0.20 at 7.5, a third of the 20 ms rung's at both).
    def base(p):
        return 3000.0 if p < 6000 else 800.0

    full = [sample(CHARGE, 20000, p0, base(p0)) for p0 in range(0, 55001, 2500)]
    short = [sample(CHARGE, 6000, p0, base(p0) / 3) for p0 in SHORT_PRESSURES_PA]
    on, grid, _ = forward_grid(full + short, CHARGE)
    k = list(on).index(6000)
    rows = rows_pa()
    for p in (2500, 5000, 7500, 8750):
        g = np.flatnonzero(rows == p)[0]
        assert abs(grid[g, k] - base(p) / 3) <= 0.05 * base(p) / 3, (p, grid[g, k])


def test_a_fast_plan_measures_its_longest_rung_from_its_edge_first():
    # That sample decides whether the ladder must reach further; a full vent takes seconds.
    # Each rung the reach adds is measured from its edge's cell within a few experiments.
    plan, rig, samples = FastPlan(900000, budget=300, time_ratio=None), ToyRig(), []
    since, waits = {}, []  # valve -> (its longest rung, when it became the longest, measured)
    while (req := plan.next_request(samples)) is not None:
        samples.append(rig.experiment(req.valve, req.on_us))
        for valve, edge in ((CHARGE, 0), (DISCHARGE, 55000)):
            own = [s for s in samples if s.valve == valve]
            longest = plan._reach(samples, own, valve)[-1]
            if since.get(valve, (None,))[0] != longest:
                since[valve] = (longest, len(samples), False)
            rung, at, done = since[valve]
            if not done and any(s.on_us == rung and plan._bin(s.p_before_pa) == plan._bin(edge) for s in own):
                since[valve] = (rung, at, True)
                waits.append(len(samples) - at)
            elif not done:
                assert len(samples) - at <= 15, (valve, rung, at)
    assert plan._open_cells(samples)  # the budget ran out first
    assert since[DISCHARGE][0] > 900000  # the toy's slow vent needs rungs past the maximum
    assert len(waits) >= 4, waits  # the reach grew, and was measured, more than once


def test_a_refinement_that_would_overrun_the_range_from_the_edge_is_moved_shorter():
    # The longest charge rung overshoots the range from 0 kPa (as 5 s does through a 0.35 mm
    # orifice); the midpoint between it and the rung below would too, and would never be
    # measured, leaving no rung between them.  The refinement moves towards the shorter rung.
    plan = FastPlan(5000000)
    dps = {20000: 800, 50000: 2000, 125743: 5000, 316228: 10000, 795271: 21600, 1999999: 38900, 5000000: 92700}
    plan.base = sorted(dps)
    samples = [sample(CHARGE, t, 0, dp) for t, dp in dps.items()]
    ladder = plan._ladder(samples, CHARGE)
    between = [t for t in ladder if 1999999 < t < 5000000]
    assert between, ladder
    assert all(plan._feasible(samples, CHARGE, t, 0) for t in between)
    assert not plan._feasible(samples, CHARGE, int(math.sqrt(1999999 * 5000000)), 0)  # the plain midpoint


def test_a_jump_seen_only_at_a_paper_pressure_is_refined():
    # At 0.35 mm long deflations from 30-40 kPa jump 7 kPa between the 4 s and 5 s rungs,
    # while from mid-range and from the top both vent about as far: the jump is judged at the
    # paper's pressures too.
    plan = FastPlan(5000000)
    plan.base = [20000, 100000, 500000, 1000000, 2000000, 4000000, 5000000]
    samples = [sample(DISCHARGE, t, p0, -20000) for t in plan.base for p0 in (25000, 55000)]
    samples += [sample(DISCHARGE, t, 35000, -27000 if t == 5000000 else -20000) for t in plan.base]
    ladder = plan._ladder(samples, DISCHARGE)
    assert [t for t in ladder if 4000000 < t < 5000000], ladder


def test_a_row_whose_shortest_pulse_moved_nothing_keeps_the_plans_smallest_move_as_its_dead_zone():
    # The fast plan bisects below the shortest pulse that moves the pressure: those pulses change
    # it by the sensor's noise.  Errors that small get no pulse, or a valve would chase noise.
    times = (2000, 3000, 5000, 10000, 20000)
    samples = [sample(CHARGE, t, p0, 0 if t == 2000 else 40 * t / 1000 + 200)
               for t in times for p0 in range(0, 55001, 2500)]
    table = invert_valve(samples, CHARGE, 1000000)
    assert np.all(table.dead_zone_pa == SHORT_MOVE_PA)
    assert SHORT_MOVE_PA < 200 + 40 * 3  # the next rung's change lies above it


def test_a_row_that_moved_nothing_below_a_cliff_starts_where_the_next_segment_reaches_zero():
    # zoo:17's charge: nothing at 3.75 ms, 0.3 kPa at 4 ms, 1.6 at 4.25.  A line from 3.75 ms
    # read a 150 Pa error as 3.875 ms, which moves nothing there; the segment 4 - 4.25 ms, drawn
    # back, reaches zero at 3.94 ms, and the line starts there.
    cliff = {3750: 0, 4000: 300, 4250: 1600, 4500: 2100, 6000: 5000}
    samples = [sample(CHARGE, t, p0, dp) for t, dp in cliff.items() for p0 in range(0, 55001, 2500)]
    table = invert_valve(samples, CHARGE, 1000000)
    errors, g = errors_pa(table.e_axis), 10
    onset = 4000 - 300 / ((1600 - 300) / 250)
    j = int(np.argmax(errors >= 150))
    assert onset < table.cells_us[g, j] < 4000
    assert abs(table.cells_us[g, j] - (onset + (4000 - onset) * errors[j] / 300)) < 2
    assert np.all(table.dead_zone_pa == SHORT_MOVE_PA)
    # A still pulse that moved a little lies on a ramp (paper-0.9 at 20 kPa: 81 Pa at 2.75 ms,
    # 357 Pa at 3 ms): the line between them stays.
    ramp = {2750: 81, 3000: 357, 3500: 1394, 4000: 2257, 6000: 5000}
    samples = [sample(CHARGE, t, p0, dp) for t, dp in ramp.items() for p0 in range(0, 55001, 2500)]
    table = invert_valve(samples, CHARGE, 1000000)
    j = int(np.argmax(errors_pa(table.e_axis) >= 200))
    e = errors_pa(table.e_axis)[j]
    assert abs(table.cells_us[g, j] - (2750 + 250 * (e - 81) / (357 - 81))) < 15, table.cells_us[g, j]


def test_errors_below_the_dead_zone_hold_the_on_time_of_its_change_not_a_still_pulse():
    # zoo:15's charge at 13 kPa: nothing at 2.5 ms, 50 Pa at 3.75 ms (on the valve's ramp, below
    # the plan's smallest move), 3.3 kPa at 4 ms.  The lookup interpolates from the cell of the
    # zero error to the next column: holding 2.5 ms there, it read a 100 Pa error as 2.68 ms,
    # which moves nothing, and every look fired it again.
    rows = {2500: -9, 3750: 50, 4000: 3300, 4250: 5800, 6000: 7300}
    samples = [sample(CHARGE, t, p0, dp) for t, dp in rows.items() for p0 in range(0, 55001, 2500)]
    table = invert_valve(samples, CHARGE, 1000000)
    assert np.all(table.dead_zone_pa == SHORT_MOVE_PA)
    at_dead = 3750 + 250 * (SHORT_MOVE_PA - 50) / (3300 - 50)
    assert np.all(np.abs(table.cells_us[:, 0] - at_dead) < 15), table.cells_us[:, 0]
    assert np.all(table.cells_us >= 3750)


def test_the_error_axis_is_fine_over_the_changes_of_pulses_shorter_than_the_papers():
    # A valve that opens partly: the change bends over the first milliseconds.  The fine segment
    # spans the largest change under 20 ms, so the table holds the bend; the axis still reaches
    # the coarse axis's span.
    times = (2000, 3000, 4000, 6000, 12000, 20000, 40000, 80000)
    bend = lambda t: 3000 * (1 - math.exp(-t / 8000)) ** 2 + 50 * t / 1000
    samples = [sample(CHARGE, t, p0, bend(t)) for t in times for p0 in range(0, 55001, 2500)]
    table = invert_valve(samples, CHARGE, 1000000)
    e0, de, n, fine, n_fine = table.e_axis
    assert n_fine == FINE_STEPS and fine * n_fine >= bend(12000) > fine * (n_fine - 1)
    errors = errors_pa(table.e_axis)
    assert errors[-1] >= E_AXIS[1] * (E_AXIS[2] - 1) > errors[-2]
    # On a column of the fine segment the cell is the on-time that makes that change.
    g, j = 10, n_fine // 2
    t_true = next(t for t in np.arange(2000, 12000, 10) if bend(t) >= errors[j])
    assert abs(table.cells_us[g, j] - t_true) < 300, (table.cells_us[g, j], t_true)
    # The paper's grid has no pulse under 20 ms: a uniform axis.
    paper = [s for s in samples if s.on_us >= 20000]
    assert invert_valve(paper, CHARGE, 1000000).e_axis == (*E_AXIS, 0, 0)


def test_overshoot_is_the_median_peak_past_the_settled_end_of_the_clean_charges_large_enough_to_tell():
    def charge(dp, past, status=0):
        return Sample(CHARGE, 100000, None, 10000, 10000 + dp, 10000 + dp + past, 500, status, 1000)

    samples = [charge(5000, 7500), charge(4000, 6000), charge(3000, 6000), charge(6000, 6000),
               charge(1000, 9000),  # the valve's transient on a small change: not the wall's lag
               charge(5000, 50000, CLIPPED), sample(DISCHARGE, 100000, 30000, -5000)]
    assert overshoot_pct(samples) == 150
    assert overshoot_pct(samples[4:]) is None


# The start of zoo:46's fast sweep (a large soft bellows, 0.46 mm): its longest charge, from
# 34.6 kPa, ran into the pressure limit, and its longest discharge brought it back to 37.9.
ZOO46_START = [(1, 10000, -1, 992, 2131, 1210, 0, 1720), (1, 5000, 992, 994, 1026, 500, 0, 505),
               (1, 7500, 994, 1309, 1878, 1000, 0, 1008), (1, 6250, 1309, 1306, 1342, 500, 0, 507),
               (1, 6750, 1306, 1304, 1342, 500, 0, 507), (1, 7000, 1304, 1349, 1405, 500, 0, 507),
               (1, 7250, 1349, 1558, 1942, 820, 0, 828), (1, 7100, 1558, 1670, 1815, 520, 0, 528),
               (1, 20000, 1670, 3431, 5004, 1330, 0, 1350), (2, 20000, 3431, 3202, 2983, 830, 0, 850),
               (2, 2094000, 3202, 43, -16, 500, 0, 2594), (1, 2094000, 43, 79423, 82569, 2330, 0, 4424),
               (2, 2094000, 79423, 33340, 32090, 1500, 0, 3594), (1, 43420, 33340, 34559, 35247, 1010, 0, 1054),
               (1, 2094000, 34559, 101244, 102427, 1850, CLIPPED, 3347),
               (2, 2094000, 101244, 37856, 36668, 1500, 0, 3594)]


def test_a_fast_plan_does_not_repeat_a_charge_that_ran_into_the_pressure_limit():
    # It predicts a pulse from those that ran their full time, and a clipped one is not among
    # them: it took the same charge from 37.9 kPa for one that lands inside the range, and the
    # sweep ran that charge and the discharge back over a hundred times.
    samples = [Sample(v, t, None, p0, p1, peak, settle, status, rig) for v, t, p0, p1, peak, settle, status, rig
               in ZOO46_START]
    plan = FastPlan(2094000)
    req = plan.next_request(samples)
    assert req is not None and not (req.valve == CHARGE and req.on_us >= 2094000), req
    assert not plan._feasible(samples, CHARGE, 2094000, 37856)
    assert plan._feasible(samples, CHARGE, 2094000, 30000)  # from below the clipped start it may not clip

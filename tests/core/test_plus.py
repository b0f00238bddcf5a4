# inverse-plus and its parts (adaptation, supply compensation), on every interpreter.

import array

from shared.adapt import NONMONO, OUTSIDE, Adapter
from shared.blob import reseal
from shared.compat import ticks_add
from shared.controllers import config, make
from shared.inverse_plus import ADAPT, AIM, ALL, DEFAULT, ECONOMY, R_HELD, RESIDUAL, SUPPLY, TRACK, parse_opts
from shared.lut import Lut
from shared.pulse import PULSE
from shared.safety import OVER
from shared.supply import SCALE_ONE, isqrt, scale
from shared.valves import CHARGE, CLOSED, DISCHARGE
from shared.window import shut
from tests.core.fixtures import DE, E0, NE, SETTLE_MS, Lcg, locked, synthetic_blob, synthetic_cells, synthetic_dz
from shared.blob import build

TICK = 1000


class Plant:
    # No relaxation: the pressure moves while a valve is open and holds when both are closed.
    # strength 1.0 matches the synthetic table near 20 kPa; 0.7 is a drifted (weaker) system.
    def __init__(self, p_pa, strength_pct=100):
        self.p = p_pa
        self.rate = 134 * strength_pct // 100  # Pa per ms open

    def step(self, out):
        if out == CHARGE:
            self.p += self.rate
        elif out == DISCHARGE:
            self.p -= self.rate


class RelaxingPlant(Plant):
    # A third of what a pulse adds relaxes away afterwards, exponentially (tau_ms), as a wall
    # that stretches after the gas has come in.
    def __init__(self, p_pa, strength_pct=100, tau_ms=500):
        Plant.__init__(self, p_pa, strength_pct)
        self.tau_ms = tau_ms
        self.end = p_pa  # where the pressure settles
        self.excess = 0  # the part still to relax, Pa x 1000

    def step(self, out):
        if out == CHARGE or out == DISCHARGE:
            d = self.rate * 3 // 2 if out == CHARGE else -(self.rate * 3 // 2)
            self.end += d - d // 3
            self.excess += (d // 3) * 1000
        self.excess -= self.excess // self.tau_ms
        self.p = self.end + self.excess // 1000

    def settled(self):
        return self.end


def run(ctl, plant, ref_of, ticks, start=0):
    # Closed loop at 1 ms; ref_of(k) gives the reference at tick k.  Returns the outputs.
    outs = []
    now = start
    for k in range(ticks):
        out = ctl.update(now, plant.p, ref_of(k))
        plant.step(out)
        outs.append(out)
        now = ticks_add(now, TICK)
    return outs


def plus(opts, blob=None, **cfg):
    c = dict(cfg)
    c["plus_opts"] = opts
    return make("inverse-plus", config(c), Lut(bytearray(blob or synthetic_blob())))


def row(lut, t, i):
    return [t.cell(i, j) for j in range(t.ne)]


def test_no_options_is_the_papers_controller():
    # With every refinement off, inverse-plus drives the valves exactly like inverse.
    refs = (20000, 28000, 28000, 24000, 35000, 35000, 36000, 12000)

    def ref_of(k):
        return refs[(k // 900) % len(refs)] + (k % 7) * (k // 5000)  # steps, then small wiggles

    a = run(make("inverse", config(), Lut(synthetic_blob())), Plant(20000), ref_of, 9000)
    b = run(plus(0), Plant(20000), ref_of, 9000)
    assert a == b
    assert a.count(CHARGE) > 0 and a.count(DISCHARGE) > 0


def test_residual_learns_no_settle_time_from_pulses_that_moved_nothing():
    # Pulses that leave the pressure where it was (a valve that does not open, a change within
    # the sensor's noise) are quiet at once: they say nothing of how long a relaxation takes.
    ctl = plus(RESIDUAL)
    run(ctl, Plant(20000, 0), lambda k: 20000 if k < 10 else 28000, 9000)
    assert ctl.pulses >= 3
    assert ctl.settle_est_us == ctl.lut.settle_us


def test_residual_learns_a_settle_time_shorter_than_the_calibrations():
    ctl = plus(RESIDUAL)
    lut = ctl.lut
    plant = Plant(20000, 80)  # each pulse falls short, so a follow-up is due
    run(ctl, plant, lambda k: 20000 if k < 10 else 28000 + 4000 * (k // 3000), 9000)
    assert ctl.settle_est_us < lut.settle_us
    # The follow-ups came before the calibration's wait would have allowed them.
    assert ctl.pulses >= 5
    assert 28000 + 8000 - plant.p < 2 * lut.resolution_pa(plant.p, 1)


def test_a_relaxation_is_extrapolated_to_its_end_once_two_estimates_agree():
    # One exponential: the estimates 1.0 and 1.2 s after the close agree, and the second is taken.
    ctl = plus(RESIDUAL)
    plant = RelaxingPlant(20000)
    run(ctl, plant, lambda k: 20000 if k < 10 else 26000, 100)
    assert ctl.pulses == 1 and not ctl.settled_ok
    k = 0
    while not ctl.settled_ok and k < 2000:
        run(ctl, plant, lambda k: 26000, 1, 1000 * (100 + k))
        k += 1
    assert 1100 <= k <= 1200  # 1.2 s after the pulse closed, its relaxation still well under way ...
    assert abs(plant.p - plant.settled()) > 200, (plant.p, plant.settled())
    assert abs(ctl.settled_pa - plant.settled()) < 100, (ctl.settled_pa, plant.settled())  # ... and its end known


class TwoWallPlant(RelaxingPlant):
    # A wall that relaxes in two parts, fast (tau_ms) and slow (slow_ms): a sixth of a pulse's
    # change each, where one exponential fitted to a second of it tells the end too high.
    def __init__(self, p_pa, tau_ms=200, slow_ms=2000):
        RelaxingPlant.__init__(self, p_pa, 100, tau_ms)
        self.slow_ms = slow_ms
        self.slow = 0

    def step(self, out):
        if out == CHARGE or out == DISCHARGE:
            d = self.rate * 3 // 2 if out == CHARGE else -(self.rate * 3 // 2)
            self.end += d - d // 3
            self.excess += (d // 6) * 1000
            self.slow += (d // 6) * 1000
        self.excess -= self.excess // self.tau_ms
        self.slow -= self.slow // self.slow_ms
        self.p = self.end + (self.excess + self.slow) // 1000


def test_an_estimate_the_next_does_not_confirm_is_not_taken():
    # Two walls: the estimate at 1.0 s is 0.67 kPa above the end, the one at 1.2 s 0.44: they
    # differ by more than the table's resolution (0.1 kPa here), and neither is the end.
    ctl = plus(RESIDUAL, synthetic_blob(zone_pa=100))
    plant = TwoWallPlant(20000)
    run(ctl, plant, lambda k: 20000 if k < 10 else 26000, 100)
    firsts = []
    for k in range(1300):
        run(ctl, plant, lambda k: 26000, 1, 1000 * (100 + k))
        if ctl.early_end > 0 and (not firsts or firsts[-1] != ctl.early_end):
            firsts.append(ctl.early_end)
    assert len(firsts) == 2 and abs(firsts[0] - firsts[1]) > 100
    assert firsts[0] - plant.settled() > 600 and not ctl.settled_ok  # neither taken
    assert ctl.pulses == 1


def test_adaptation_learns_from_pulses_that_never_settle_before_the_next_step():
    ctl = plus(ADAPT)
    plant = RelaxingPlant(20000, 70)
    refs = (20000, 28000, 20000, 30000, 24000, 32000)
    run(ctl, plant, lambda k: refs[(k // 1500) % 6], 13500)  # a step every 1.5 s: none settles
    assert ctl.adapter.updates >= 4
    assert ctl.lut.on_time_us(20000, 6000) > Lut(synthetic_blob()).on_time_us(20000, 6000)


def test_a_pulse_fired_while_the_last_one_relaxes_counts_its_change_from_that_relaxations_end():
    # The next step comes 1.4 s after a pulse, its relaxation known but still under way: the
    # pressure will end where that relaxation ends plus what the new pulse adds, so the change
    # the table learns counts from there, not from the reading (still 0.9 kPa higher here).
    ctl = plus(ADAPT)
    plant = RelaxingPlant(20000, 100, 1000)
    seen = []
    observe = ctl.adapter.observe

    def spy(valve, p0_pa, on_units, dp_pa):
        seen.append((p0_pa, dp_pa, plant.settled()))  # before any later pulse has begun
        return observe(valve, p0_pa, on_units, dp_pa)

    ctl.adapter.observe = spy
    run(ctl, plant, lambda k: 20000 if k < 10 else 26000, 1400)
    assert ctl.settled_ok and abs(ctl.settled_pa - plant.settled()) < 100
    end = plant.settled()
    assert plant.p - end > 700
    run(ctl, plant, lambda k: 32000, 3000, 1400 * TICK)
    p0, dp, final = seen[0]  # the second pulse's (the first fired from an unsteady rest)
    assert abs(p0 - end) < 100, (p0, end)
    assert abs(dp - (final - end)) < 150, (dp, final - end)


def test_a_step_while_the_last_pulse_relaxes_is_aimed_from_that_relaxations_end():
    # 1.4 s after a charge its end is known, the reading still 0.75 kPa above it.  The next
    # step's pulse starts from that end: timed from the reading it came out 0.36 kPa short (the
    # air still to relax counted as air in), from the end 0.24 kPa over, the table's own error
    # here (this plant's changes are not quite the synthetic table's).
    ctl = plus(RESIDUAL)
    plant = RelaxingPlant(20000, 90, 1000)
    run(ctl, plant, lambda k: 20000 if k < 10 else 26000, 1400)
    end = plant.settled()
    assert ctl.settled_ok and abs(ctl.settled_pa - end) < 100 and plant.p - end > 700
    run(ctl, plant, lambda k: 32000, 300, 1400 * TICK)
    assert ctl.pulses == 2 and abs(ctl.start_pa - end) < 100, (ctl.start_pa, end)
    assert abs(plant.settled() - 32000) < 300, plant.settled()


def test_a_small_step_while_the_last_pulse_relaxes_waits_for_its_end():
    # 0.6 s after a charge the reading is still far above where it will settle; the reference
    # then moves up 0.5 kPa.  Aimed from the reading, that step discharged, and the see-saw
    # went on (5 pulses, settling 1.7 kPa high).  Deferred to the residual look, aimed from the
    # relaxation's end, it needs nothing more.
    ctl = plus(ALL & ~TRACK)
    plant = RelaxingPlant(20000, 100, 1000)
    run(ctl, plant, lambda k: 20000 if k < 10 else 26000, 600)

    def rest():  # the step and what follows, allocating nothing
        now = 600 * TICK
        discharged = 0
        for _ in range(4400):
            out = ctl.update(now, plant.p, 26500)
            plant.step(out)
            discharged += out == DISCHARGE
            now = ticks_add(now, TICK)
        return discharged

    assert locked(rest) == 0 and ctl.pulses == 1
    assert abs(plant.settled() - 26500) < ctl.lut.resolution_pa(26500, 1)


def test_residual_follows_a_staircase_ramp_about_as_closely_as_the_papers_controller():
    # A ramp written as 100 Pa rows every 10 ms: each row is a small step while the last pulse
    # relaxes.  Deferring each to the residual look left the ramp 3.6 kPa behind on average.
    # The paper's controller see-saws up it (a discharge after each charge); with no pulse
    # against the rows the mean error is 12 % more (the pressure waits ahead for the rows) for
    # 6 pulses instead of 20.
    def ramp(k):
        return 20000 if k < 10 else min(30000, 20000 + 100 * ((k - 10) // 10))

    lag, pulses = [], []
    for opts in (0, RESIDUAL, DEFAULT):
        ctl = plus(opts)
        plant = RelaxingPlant(20000, 100, 300)
        now = err = 0
        for k in range(1010):
            plant.step(ctl.update(now, plant.p, ramp(k)))
            err += abs(ramp(k) - plant.p)
            now = ticks_add(now, TICK)
        lag.append(err // 1010)
        pulses.append(ctl.pulses)
    assert lag[1] <= lag[0] * 6 // 5 and lag[2] <= lag[0] * 6 // 5, lag
    assert 2 * pulses[1] <= pulses[0] and 2 * pulses[2] <= pulses[0], pulses


def test_residual_closes_a_charge_short_of_the_ceiling_and_tops_up_from_there():
    # A step to just under the safety ceiling (30 kPa here): the one pulse's transient would
    # run over it (the safety layer would vent; a board latches an 'over' fault).  RESIDUAL
    # closes the charge short of the ceiling and tops up once the wall has taken the air in.
    def step_to_29_kpa(opts):
        ctl = plus(opts, max_pa=30000)
        plant = RelaxingPlant(20000, 100, 1000)
        seen = array.array("i", [0, 0])  # peak, ticks vented

        def loop():  # allocating nothing
            now = 0
            for k in range(8000):
                out = ctl.update(now, plant.p, 20000 if k < 10 else 29000)
                plant.step(out)
                if plant.p > seen[0]:
                    seen[0] = plant.p
                if ctl.safety.state == OVER:
                    seen[1] += 1
                now = ticks_add(now, TICK)

        locked(loop)
        return ctl, plant, seen[0], seen[1]

    ctl, plant, peak, vented = step_to_29_kpa(ALL & ~TRACK)
    assert peak < 30000 and vented == 0 and ctl.pulses >= 2
    assert abs(plant.settled() - 29000) < ctl.lut.resolution_pa(29000, 1)
    _, _, peak, vented = step_to_29_kpa(ALL & ~TRACK & ~RESIDUAL)
    assert peak > 30000 and vented > 0  # without it, the safety layer has to vent


def test_the_charge_cap_counts_the_valves_own_run_on_whatever_close_lag_aims_with():
    # The ceiling is a limit: a charge closes once the reading, run on for 7 ms (the paper
    # valve's run-on) or close_lag if longer, would pass it, however short the close_lag that
    # aims a moving reference.  The reading rises 500 Pa a ms.
    ceiling = 30000 - (30000 >> 5)
    for lag_us, run_on in ((1000, 3500), (5000, 3500), (9000, 4500)):
        ctl = plus(RESIDUAL, max_pa=30000, close_lag_us=lag_us)
        p, now = 20000, 0
        while ctl.update(now, p, 29500) == CHARGE:
            p += 500
            now = ticks_add(now, TICK)
        assert p + run_on >= ceiling > p - 500 + run_on, (lag_us, p)


def test_residual_cuts_pulses_short_on_a_slowly_settling_wall_and_tops_up():
    # Half of what a pulse adds comes back over 1.5 s.  With a table that settles in 4 s (past
    # _CUT_SETTLE_US), RESIDUAL closes a charge or a discharge once the reading, less what the
    # first 0.1 s after a close gave back, is twice the resolution past the reference, and tops
    # up from where the slow part ends: the reference is followed more closely than by the one
    # pulse aimed at the settled end.  With a table that settles in 1.5 s, nothing is cut.
    def steps(settle_ms):
        ctl = plus(RESIDUAL, synthetic_blob(settle_ms))
        plant = RelaxingPlant(10000, 100, 1500)
        seen = array.array("i", [0, 0, 0, 0])  # squared error / 1e4 in steps 2 and 3, peak, trough

        def loop():  # allocating nothing
            now = 0
            for k in range(24000):
                ref = 10000 if k < 10 else 20000 if k < 8000 else 30000 if k < 16000 else 15000
                out = ctl.update(now, plant.p, ref)
                plant.step(out)
                if k >= 8000:
                    e = (plant.p - ref) // 100
                    seen[0 if k < 16000 else 1] += e * e
                if 8000 <= k < 16000 and plant.p > seen[2]:
                    seen[2] = plant.p
                if k >= 16000 and (plant.p < seen[3] or seen[3] == 0):
                    seen[3] = plant.p
                now = ticks_add(now, TICK)

        locked(loop)
        return ctl, plant, seen

    ctl, plant, cut = steps(4000)
    assert ctl.back_in_pa > 0 and ctl.back_out_pa > 0  # learnt (the first charge and discharge are cut assuming none)
    whole, _, one = steps(SETTLE_MS)
    assert whole.cap_pa == whole.ceiling_pa and whole.floor_pa == 0 and whole.back_in_pa > 0
    assert cut[2] < one[2] - 1000 and cut[3] > one[3] + 2000  # less far past the reference ...
    assert cut[0] < one[0] * 3 // 4 and cut[1] < one[1] // 2  # ... and closer to it on the whole
    assert abs(plant.settled() - 15000) < 2 * ctl.lut.resolution_pa(15000, -1)


def test_residual_tops_up_at_once_where_a_relaxation_has_fallen_short():
    # A charge's relaxation only takes the pressure further down.  On a wall whose table settles
    # in 4 s, once the valve's own give-back is over (two blocks, 0.1 s) and the reading is twice
    # the resolution short of the reference, the top-up fires then, not at the look a second
    # after the close (the relaxation's end extrapolated).  On a wall that settles in 1.5 s the
    # same holds after a pulse fired on a moving reference's rows (a ramp of 1 ms rows, judged
    # by the last block's mean), but a step's pulse waits for the look.
    def top_up(settle_ms, ramp):
        ctl = plus(RESIDUAL, synthetic_blob(settle_ms))
        plant = RelaxingPlant(10000, 100, 600)
        outs, ps = [], []
        now = 0
        for k in range(2500):
            ref = 10000 if k < 500 else min(35000, 10000 + (k - 500) * 100) if ramp else 35000
            out = ctl.update(now, plant.p, ref)
            plant.step(out)
            outs.append(out)
            ps.append(plant.p)
            now = ticks_add(now, TICK)
        last = max(k for k in range(751) if outs[k] == CHARGE)  # the last charge by the reference's end
        close = outs.index(CLOSED, last)
        again = outs.index(CHARGE, close)
        return again - close, 35000 - ps[again - 1], ctl.lut.resolution_pa(ps[again - 1], 1)

    for settle_ms, ramp in ((4000, False), (SETTLE_MS, True)):
        wait, short, res = top_up(settle_ms, ramp)
        assert 100 <= wait < 800 and short >= 2 * res, (settle_ms, ramp, wait, short, res)
    wait, short, res = top_up(SETTLE_MS, False)
    assert wait >= 1000, wait


def test_tracks_pulses_are_not_cut_where_a_table_pulse_was():
    # TRACK's pulses close where its band says: a cut bound left by the last table pulse would
    # close them at once.
    ctl = plus(ALL & ~ECONOMY, synthetic_blob(4000))
    plant = RelaxingPlant(10000, 100, 1500)
    tracked = 0
    now = 0
    for k in range(14000):
        ref = 10000 if k < 10 else 20000 if k < 4000 else 30000 if k < 10000 else 30000 - (k - 10000) * 2
        out = ctl.update(now, plant.p, ref)
        plant.step(out)
        if ctl.tracking and ctl.timer.state:
            tracked += 1
            assert ctl.cap_pa == ctl.ceiling_pa and ctl.floor_pa == 0, k
        now = ticks_add(now, TICK)
    assert ctl.back_in_pa > 0 and tracked > 20


def test_residual_follows_a_creeping_reference_and_tops_up_a_leak():
    # A reference too slow to be a step or a ramp is still followed; a pressure that leaks
    # away under a constant reference is topped up once the error is twice the resolution.
    ctl = plus(ALL)
    plant = Plant(20000)
    for s in range(40):  # 25 Pa/s for 40 s, a second a run (one run's 40000 outputs took 512 KB
        # at once, which the unix port's heap, fragmented by the cases before, now and then lacked)
        run(ctl, plant, lambda k: 20000 + (1000 * s + k) // 40, 1000, 1000 * TICK * s)
    assert abs(plant.p - 21000) < 2 * ctl.lut.resolution_pa(21000, 1), plant.p
    before, worst = ctl.pulses, 0
    for k in range(120000):  # 2 minutes of a 50 Pa/s leak with the reference held
        if k % 20 == 0:
            plant.p -= 1
        run(ctl, plant, lambda k: 21000, 1, 1000 * (40000 + k))
        worst = max(worst, 21000 - plant.p)
    assert ctl.pulses > before + 1 and worst <= 2 * ctl.lut.resolution_pa(21000, 1) + 100, worst


def noisy_rest_run(ctl, force_full, spike_pa, leak_every=0, ticks=5000, noise_pa=20):
    # A pressure held at 20 kPa (leaking 1 Pa every leak_every ticks), read with a noise of up
    # to noise_pa and, every 97th tick, a spike of spike_pa; then a step to 25 kPa, read with a
    # spike too.  Returns the outputs, and the step's on-time with the one the table gives from
    # the true pressure.
    plant = Plant(20000)
    noise = Lcg(3)
    outs = []
    for k in range(ticks + 1):
        if leak_every and k % leak_every == 0:
            plant.p -= 1
        reading = plant.p + noise.below(2 * noise_pa + 1) - noise_pa + (spike_pa if k % 97 == 96 or k == ticks else 0)
        ref = 20000 if k < ticks else 25000
        want = ctl.lut.on_time_us(plant.p, ref - plant.p)
        if force_full:
            shut(ctl.q)
        out = ctl.update(k * TICK, reading, ref)
        plant.step(out)
        outs.append(out)
    return outs, ctl.timer.deadline - ticks * TICK, want


def test_at_rest_one_noisy_reading_neither_fires_a_top_up_nor_aims_a_step():
    # At rest RESIDUAL judges the error on the last block's mean: a reading past twice the
    # resolution fires nothing while the pressure is where it should be, and a step's pulse is
    # timed from the pressure, not from the spike that came with it.
    ctl = plus(RESIDUAL)
    spike = 3 * ctl.lut.resolution_pa(20000, -1)
    outs, on_us, want = noisy_rest_run(ctl, False, spike)
    assert ctl.pulses == 1 and not any(outs[:5000]), ctl.pulses
    assert abs(on_us - want) <= 2 * ctl.lut.unit_us, (on_us, want)


def test_at_rest_the_quiet_window_follows_the_mean_that_decides():
    # A leak slow against the noise: once the mean has left the band, readings still fall
    # inside it.  The window must let the decision through, so the output is the same with the
    # window shut on every tick.
    for leak_every, noise_pa in ((10, 200), (7, 300)):
        a = noisy_rest_run(plus(RESIDUAL | ADAPT), False, 0, leak_every, 20000, noise_pa)
        b = noisy_rest_run(plus(RESIDUAL | ADAPT), True, 0, leak_every, 20000, noise_pa)
        assert a == b and any(a[0][:20000]), leak_every


def test_track_does_not_wait_for_relaxation_on_a_ramp():
    def ramp(k):
        return 20000 + 20 * k  # 20 kPa/s

    with_track = plus(TRACK)
    without = plus(0)
    run(with_track, Plant(20000), ramp, 1400)
    run(without, Plant(20000), ramp, 1400)
    assert with_track.pulses > 1 >= 0
    assert without.pulses > with_track.pulses  # the paper's fires at every reference change
    p = Plant(20000)
    run(plus(TRACK | ECONOMY), p, ramp, 1400)
    assert abs(ramp(1400) - p.p) < 6000  # it kept up with the ramp


def test_track_reads_reference_creep_below_a_step_as_a_slope_and_without_it_each_move_is_a_step():
    def creep(k):
        return 20000 + 30 * k  # never JUMP_PA in one tick: 30 kPa/s

    paper = plus(0)
    eco = plus(ECONOMY)
    track = plus(TRACK)
    for ctl in (paper, eco, track):
        run(ctl, Plant(20000), creep, 300)
    assert paper.pulses > 1 and eco.pulses > 1
    assert track.tracking and abs(track.slope - 30000) < 3000, track.slope


def test_economy_does_not_undo_a_small_overshoot():
    pulses = []
    for opts in (RESIDUAL, ECONOMY | RESIDUAL):
        ctl = plus(opts)
        lut = ctl.lut
        plant = Plant(20000, 110)  # every pulse overshoots by 10 %
        run(ctl, plant, lambda k: 26000, 4000)
        over = plant.p - 26000
        pulses.append(ctl.pulses)
    assert lut.resolution_pa(plant.p, -1) <= over < 2 * lut.resolution_pa(plant.p, -1)
    assert pulses[1] == 1 < pulses[0]  # without economy discharges and charges chase it


def test_economy_fires_the_shortest_pulse_for_a_step_just_inside_the_dead_zone():
    z = Lut(synthetic_blob()).resolution_pa(20000, 1)
    shortest = Lut(synthetic_blob()).on_time_us(20000, z)
    strength = 100 * z // (134 * shortest // TICK)  # a plant on which the shortest pulse makes z
    for opts, err, fires in ((ECONOMY, z - 1, True), (ECONOMY, (7 * z + 7) // 8, True),
                             (ECONOMY, 7 * z // 8 - 1, False), (0, z - 1, False)):
        ctl = plus(opts)
        plant = Plant(20000, strength)
        outs = run(ctl, plant, lambda k: 20000 if k < 10 else 20000 + err, 3000)
        assert ctl.pulses == (1 if fires else 0), (opts, err, z)
        if fires:  # and it landed within an eighth of the dead zone
            assert outs.count(CHARGE) * TICK in range(shortest - TICK, shortest + TICK)
            assert abs(plant.p - 20000 - err) <= z // 8, plant.p


def test_residual_fires_the_shortest_pulse_for_an_error_past_half_the_dead_zone_but_not_on_rows():
    # The shortest pulse changes z: from an error e past z/2 it lands at |e - z| < e.  On a step
    # after a hold and on a look at a reference that moved (a creep's rows, 0.25 s apart), not
    # on the rows of a moving reference (20 ms apart), nor below z/2.
    z = Lut(synthetic_blob()).resolution_pa(20000, 1)
    shortest = Lut(synthetic_blob()).on_time_us(20000, z)
    strength = 100 * z // (134 * shortest // TICK)  # a plant on which the shortest pulse makes z
    held = lambda e: lambda k: 20000 if k < 500 else 20000 + e  # noqa: E731
    creep = lambda e: lambda k: 20000 + e * min(k // 250, 4) // 4  # noqa: E731  four rows to e
    rows = lambda e: lambda k: 20000 + e * min(k // 20, 4) // 4  # noqa: E731  four rows 20 ms apart
    for opts, ref_of, err, fires in ((RESIDUAL, held, (z + 1) // 2, True), (RESIDUAL, held, z // 2 - 1, False),
                                     (0, held, z - 1, False), (RESIDUAL, creep, z * 3 // 4, True),
                                     (RESIDUAL, rows, z * 3 // 4, False), (RESIDUAL | AIM, rows, z * 3 // 4, False)):
        ctl = plus(opts)
        plant = Plant(20000, strength)
        run(ctl, plant, ref_of(err), 3000)
        assert ctl.pulses == (1 if fires else 0), (opts, err, z)
        if fires:
            assert abs(plant.p - 20000 - err) < err, plant.p


def test_supply_compensation_lengthens_charges_at_a_weak_supply():
    assert [isqrt(n) for n in (0, 1, 3, 4, 99, 100, 1000000, (1 << 30) - 1)] == [0, 1, 1, 2, 9, 10, 1000, 32767]
    for n in range(0, 5000, 7):
        r = isqrt(n)
        assert r * r <= n < (r + 1) * (r + 1)
    for n in range(0, 1000001, 997):  # from any start at or above the root, the same root
        assert isqrt(n, 1000) == isqrt(n) == isqrt(n, isqrt(n)), n
    assert scale(100000, 100000, 30000) == SCALE_ONE
    s70 = scale(100000, 70000, 30000)
    assert 256 < s70 <= 1024
    assert scale(100000, 130000, 30000) < SCALE_ONE
    on = {}
    for supply in (100000, 70000):
        ctl = plus(SUPPLY)
        ctl.supply_pa = supply
        run(ctl, Plant(20000), lambda k: 30000, 5)
        on[supply] = ctl.timer.on_us
    assert on[70000] > on[100000] == ctl.lut.on_time_us(20000, 10000)


def adapted(strength_pct, ticks=30000):
    ctl = plus(ADAPT | RESIDUAL)
    plant = Plant(20000, strength_pct)
    refs = (26000, 20000, 30000, 22000)
    run(ctl, plant, lambda k: refs[(k // 3000) % 4], ticks)
    return ctl


def test_adaptation_learns_a_weaker_system():
    ctl = adapted(70)
    fresh = Lut(synthetic_blob())
    assert ctl.adapter.updates >= 4
    assert ctl.lut.on_time_us(20000, 6000) > fresh.on_time_us(20000, 6000)
    assert ctl.lut.on_time_us(26000, -6000) > fresh.on_time_us(26000, -6000)
    # The adapted table, resealed, is a valid blob that reads back with the same cells.
    reseal(ctl.lut.data)
    back = Lut(bytes(ctl.lut.data))
    assert back.on_time_us(20000, 6000) == ctl.lut.on_time_us(20000, 6000)


def test_adaptation_step_is_bounded():
    lut = Lut(bytearray(synthetic_blob()))
    before = [row(lut, lut.infl, i) for i in range(lut.infl.np)]
    ad = Adapter(lut, 64)
    assert ad.observe(CHARGE, 20000, 60000, 8000) == 0  # 60000 units: a wildly long pulse
    for i in range(lut.infl.np):
        for j, c in enumerate(row(lut, lut.infl, i)):
            b = before[i][j]
            assert b <= c <= b + (b * 32 + 255) // 256  # at most +12.5 %, and never down
    assert row(lut, lut.infl, 0) == before[0]  # rows away from 20 kPa untouched


def test_adaptation_keeps_rows_monotone_under_random_observations():
    from tests.core.fixtures import Lcg

    rng = Lcg(5)
    lut = Lut(bytearray(synthetic_blob()))
    ad = Adapter(lut, 128)
    for _ in range(300):
        valve = CHARGE if rng.below(2) else DISCHARGE
        dp = E0 + 1 + rng.below(DE * (NE - 2))
        ad.observe(valve, rng.below(60000), 1 + rng.below(6000), dp if valve == CHARGE else -dp)
    assert ad.updates > 100
    for t in (lut.infl, lut.defl):
        for i in range(t.np):
            r = row(lut, t, i)
            assert all(r[j] <= r[j + 1] for j in range(len(r) - 1))


def test_adaptation_refuses_a_non_monotone_result_and_outside_changes():
    cells = synthetic_cells(12, NE, 3)
    cells[4 * NE + 9] = cells[4 * NE + 8] - 5  # a dip next to where the observation lands
    tables = [(CHARGE, 0, 5000, E0, DE, 5000, cells, synthetic_dz(12, 600)),
              (DISCHARGE, 0, 5000, E0, DE, 5000, synthetic_cells(12, NE, 1), synthetic_dz(12, 400))]
    data = bytearray(build(tables, 100, 1500, "supply_kpa=100.0"))
    snapshot = bytes(data)
    lut = Lut(data)
    ad = Adapter(lut, 64)
    assert ad.observe(CHARGE, 20000, 900, 8500) == NONMONO  # the dip would stay
    assert bytes(data) == snapshot and ad.refused == 1 and ad.updates == 0
    assert ad.observe(CHARGE, 20000, 500, E0) == OUTSIDE
    assert ad.observe(CHARGE, 20000, 500, E0 + DE * NE) == OUTSIDE
    assert ad.observe(DISCHARGE, 20000, 500, 4000) == OUTSIDE  # a discharge that raised it
    assert ad.observe(CHARGE, 20000, 0, 8000) == OUTSIDE
    assert bytes(data) == snapshot


def one_pulse(glitch=None, reset=False):
    # At rest for 0.3 s, then one 6 kPa charge and 1.3 s to settle (no follow-up: ADAPT alone
    # waits the calibration's 1.5 s).  glitch: a reading forced at 0.4 s; reset: a fault at 0.32 s.
    ctl = plus(ADAPT, max_pa=60000)
    plant = Plant(20000, 70)
    now = 0
    for k in range(1600):
        p = glitch if k == 400 and glitch is not None else plant.p
        if reset and k == 320:
            ctl.reset()
        plant.step(ctl.update(now, p, 20000 if k < 300 else 26000))
        now = ticks_add(now, TICK)
    return ctl


def test_a_fault_or_refused_reading_discards_the_observation():
    assert one_pulse().adapter.updates == 1  # the control: a clean pulse is learned from
    assert one_pulse(reset=True).adapter.updates == 0  # a channel resets it when a fault latches
    assert one_pulse(glitch=99000).adapter.updates == 0  # a reading beyond the safety limits
    assert one_pulse(glitch=-9000).adapter.updates == 0


def test_inverse_plus_allocates_nothing_even_while_adapting():
    ctl = plus(ALL)
    ctl.supply_pa = 90000
    plant = Plant(20000, 70)
    refs = (26000, 20000, 30000, 22000)

    def ref_of(k):
        return refs[(k // 3000) % 4] + (k % 3000) * (k // 12000)  # steps, then ramps

    outs = [0] * 1  # warm up outside the lock

    def loop():
        now = ticks_add(0, -4000000)
        n = tracked = 0
        for k in range(24000):
            out = ctl.update(now, plant.p, ref_of(k))
            plant.step(out)
            n += out
            if ctl.tracking and out:
                tracked += 1
            now = ticks_add(now, TICK)
        return n if tracked else 0  # the ramps were tracked, valves open, in the lock

    ctl.update(0, plant.p, 20000)
    assert locked(loop) > 0 and outs
    assert ctl.adapter.updates > 0


def test_extrapolating_relaxations_allocates_nothing():
    ctl = plus(ALL)
    plant = RelaxingPlant(20000, 70)
    refs = (20000, 28000, 20000, 30000)

    def loop():
        now = 0
        for k in range(12000):
            plant.step(ctl.update(now, plant.p, refs[(k // 2000) % 4]))
            now = ticks_add(now, TICK)
        return 1

    ctl.update(0, plant.p, 20000)
    assert locked(loop) and ctl.adapter.updates > 0  # ends extrapolated and learned from, in the lock


def test_track_holds_a_ramp_within_its_band_and_a_wider_band_opens_less():
    def follow(opts, **cfg):
        ctl, p, now, worst, opened, last = plus(opts, **cfg), Plant(20000), 0, 0, 0, 0
        for k in range(1500):
            ref = 20000 + 30 * k  # 30 kPa/s, against a valve that makes 134
            out = ctl.update(now, p.p, ref)
            opened += 1 if out and not last else 0
            last = out
            if k >= 300:
                worst = max(worst, abs(p.p - ref))
            p.step(out)
            now = ticks_add(now, TICK)
        return worst, opened

    narrow, wide = follow(TRACK, band_pa=2000), follow(TRACK, band_pa=4000)
    assert narrow[0] <= 1000 + 134 * 2 and wide[0] <= 2000 + 134 * 2  # half a band, and a tick or two
    assert wide[1] < narrow[1]
    # The band by default: about two shortest pulses with ECONOMY, one and a half without.
    res = plus(ALL).lut.resolution_pa(25000, 1)
    assert plus(ALL).half_band > plus(ALL & ~ECONOMY).half_band > res // 2


def wave(k):
    # The slope of a smooth wave at tick k: a triangle, +-20 kPa/s, 0 at k % 2000 == 500 (a crest)
    x = k % 2000
    return 40 * (1000 - (x if x < 1000 else 2000 - x)) - 20000


def test_track_closes_short_of_the_far_edge_where_the_reference_turns():
    # On a valve without lag: on the way up, a charge closes half a band past the reference;
    # near a crest, a quarter band past the crest, which the reference will not pass.
    ctl, p, now = plus(TRACK, band_pa=4000, open_lag_us=0, close_lag_us=0), Plant(20000), 0
    ref, crests, ahead = 20000, {}, 0
    for k in range(8000):
        ref += wave(k) // 1000
        out = ctl.update(now, p.p, ref)
        p.step(out)
        now = ticks_add(now, TICK)
        if k < 2000:
            continue
        if wave(k) > 10000:
            ahead = max(ahead, p.p - ref)
        if 250 <= k % 2000 < 750:
            top, highest = crests.get(k // 2000, (0, 0))
            crests[k // 2000] = (max(top, ref), max(highest, p.p))
    assert len(crests) == 3
    for top, highest in crests.values():
        assert highest - top <= 1000 + 2 * 134, (top, highest)
    assert ahead >= 1800, ahead  # away from the crests the whole band


def test_track_foreseeing_turns_allocates_nothing():
    ctl, plant = plus(ALL), Plant(20000)

    def loop():
        now, ref, foreseen = 0, 20000, 0
        for k in range(6000):
            ref += wave(k) // 1000
            out = ctl.update(now, plant.p, ref)
            plant.step(out)
            if ctl.tracking and ctl.turn and out:
                foreseen += 1
            now = ticks_add(now, TICK)
        return foreseen

    ctl.update(0, plant.p, 20000)
    assert locked(loop) > 0


def test_a_long_rest_does_not_stall_tracking():
    # Ten minutes at rest (past 2**29 us, where a tick difference wraps), then a ramp.
    ctl = plus(ALL)
    plant = Plant(20000)
    now = 0
    for _ in range(6000):
        plant.step(ctl.update(now, plant.p, 20000))
        now = ticks_add(now, 100000)
    pulses = ctl.pulses
    run(ctl, plant, lambda k: 20000 + 20 * k, 1000, now)
    assert ctl.pulses > pulses + 2 and abs(40000 - plant.p) < 6000


def test_the_default_is_the_same_on_every_table_and_refuses_unknown_bits():
    for meta in ("overshoot_pct=151", "overshoot_pct=69", ""):
        lut = Lut(bytearray(synthetic_blob(meta=meta)))
        assert make("inverse-plus", config({"plus_opts": DEFAULT}), lut).opts == DEFAULT
    for bad in (32, ALL + 1, -1):
        try:
            plus(bad)
        except ValueError as e:
            assert str(e) == "plus_opts must be bits of %d and adapt_step in 1..256" % ALL
        else:
            raise AssertionError(bad)


def test_aim_re_times_the_pulse_under_way_for_a_moving_reference():
    # The reference moves on while a charge runs: AIM keeps the pulse and gives it the table's
    # on-time from the reading it started at to the new reference; without AIM a new pulse
    # starts from the reading, which the valve has not moved yet.
    for opts in (RESIDUAL | AIM, RESIDUAL):
        ctl, told = plus(opts), []
        ctl.timer.hw = lambda valve, on_us: told.append((valve, on_us))
        lut = ctl.lut
        assert ctl.update(0, 20000, 22000) == CHARGE
        assert ctl.update(1000, 20000, 23000) == CHARGE
        if opts & AIM:
            t = lut.on_time_us(20000, 3000)
            assert ctl.timer.started == 0 and ctl.timer.on_us == t
            assert told == [(CHARGE, lut.on_time_us(20000, 2000)), (CHARGE, t - 1000)]
        else:
            assert ctl.timer.started == 1000 and len(told) == 2
        # The reference falls behind where the pulse started: no aim; the charge ends.
        assert ctl.update(2000, 20100, 19000) != CHARGE


def test_aim_keeps_the_pulse_under_way_where_the_new_aim_needs_less_than_it_has():
    # A new aim inside the dead zone from the pulse's start takes the shortest pulse (past half
    # the zone) or closes; one shorter than the pulse has run closes.  Neither starts the valve
    # afresh from the reading, which the air of the pulse already open has not reached; and
    # neither allocates.  The reading stays at 20 kPa: nothing has moved yet.
    lut = Lut(synthetic_blob())
    z = lut.resolution_pa(20000, 1)
    near, nearer, late = plus(RESIDUAL | AIM), plus(RESIDUAL | AIM), plus(RESIDUAL | AIM)
    out = array.array("i", [0] * 4)
    for ctl in (near, nearer, late):
        ctl.update(0, 20000, 20000)

    def steps():
        near.update(TICK, 20000, 21000)  # a charge of 22.7 ms
        out[0] = near.update(2 * TICK, 20000, 20000 + z * 3 // 4)
        nearer.update(TICK, 20000, 21000)
        out[1] = nearer.update(2 * TICK, 20000, 20000 + z // 4)
        for k in range(1, 23):
            late.update(k * TICK, 20000, 21000)
        out[2] = late.timer.state
        out[3] = late.update(23 * TICK, 20000, 20000 + z + 10)  # 21.9 ms would do, 22 ms have run

    locked(steps)
    assert out[0] == CHARGE and near.timer.started == TICK and near.timer.on_us == lut.on_time_us(20000, z)
    assert out[1] != CHARGE
    assert out[2] == PULSE and out[3] != CHARGE and late.timer.started == TICK


def test_aim_allows_for_the_reading_running_ahead_by_the_calibrations_overshoot():
    # A reading past the reference, but by less than the calibration's overshoot (the blob's
    # overshoot_pct) of the change so far, is the wall's transient: the charge goes on, re-timed.
    # With no overshoot measured, the same reading is past the reference: the charge ends.
    for meta, goes_on in (("overshoot_pct=50", True), ("", False)):
        ctl = plus(RESIDUAL | AIM, synthetic_blob(meta=meta))
        assert ctl.update(0, 20000, 24000) == CHARGE
        assert (ctl.update(1000, 24200, 24100) == CHARGE) == goes_on, meta
        if goes_on:
            assert ctl.timer.started == 0 and ctl.timer.on_us == ctl.lut.on_time_us(20000, 4100)


# The lags these cases count in (a 5 ms open and a 7 ms close lag: a 12 ms lead), whatever the
# default.
LAGS = {"open_lag_us": 5000, "close_lag_us": 7000}


def test_aim_leads_a_moving_reference_by_the_valves_lags_and_re_aims_where_it_stops():
    # Rows of 10 Pa every ms (10 kPa/s): from the second row on, a pulse aims where the reference
    # will be once the valves have answered (open_lag + close_lag, 12 ms: 120 Pa ahead).  When
    # the rows stop for two of their gaps and a tick, it aims at the reference where it stopped.
    ctl = plus(RESIDUAL | AIM, **LAGS)
    lut = ctl.lut
    for k in range(3):
        assert ctl.update(k * TICK, 20000, 22000 + 10 * k) == CHARGE
    assert ctl.timer.started == 0 and ctl.timer.on_us == lut.on_time_us(20000, 2020 + 120)
    ctl.update(3 * TICK, 20000, 22020)
    ctl.update(4 * TICK, 20000, 22020)
    assert ctl.timer.on_us == lut.on_time_us(20000, 2140)  # 2 gaps and a tick after the last row: at 5 ms
    assert ctl.update(5 * TICK, 20000, 22020) == CHARGE
    assert ctl.timer.started == 0 and ctl.timer.on_us == lut.on_time_us(20000, 2020)
    # Rows 0.1 s apart are steps: no lead.
    ctl = plus(RESIDUAL | AIM, **LAGS)
    for k in range(3):
        ctl.update(k * 100 * TICK, 20000, 22000 + 10 * k)
    assert ctl.timer.on_us == lut.on_time_us(20000, 2020) and ctl.timer.started == 200 * TICK


def test_aim_closes_at_a_moving_reference_without_the_overshoot_allowance():
    # The allowance is for a reading on its way to a settled end after a step; on a moving
    # reference the pressure is to be at the reference now.
    ctl = plus(RESIDUAL | AIM, synthetic_blob(meta="overshoot_pct=50"))
    for k in range(3):
        assert ctl.update(k * TICK, 20000, 24000 + 10 * k) == CHARGE
    assert ctl.update(3 * TICK, 24200, 24030) != CHARGE  # past 24030 + 120, not past 24030 + 2015


def _run_on_close(ctl):
    # Rows of 10 Pa a ms; from tick 3 the reading rises 333 kPa/s, so its run-on over the 7 ms
    # close lag (2.3 kPa) passes the rows' lead, and holds there over the 3 ms rate's span: AIM
    # closes the charge at tick 6, the reading at 22 kPa.
    for k in range(3):
        assert ctl.update(k * TICK, 20000, 22000 + 10 * k) == CHARGE
    for k in range(3, 6):
        assert ctl.update(k * TICK, 21000 + 333 * (k - 3), 22000 + 10 * k) == CHARGE, k
    assert ctl.update(6 * TICK, 22000, 22060) == 0
    assert ctl.close_pa > 24000


def test_a_row_within_the_close_lag_counts_the_run_on_of_the_valve_still_held():
    # A real armature holds through the close lag: a row in it asks from where the run-on ends,
    # not from the reading.
    ctl = plus(RESIDUAL | AIM, **LAGS)
    lut = ctl.lut
    _run_on_close(ctl)
    # The reading lags 1.1 kPa behind the next rows, but the run-on passes them: no charge
    # (it would flow on) and no discharge (it would fight the charge still flowing) ...
    for k in range(7, 13):
        assert ctl.update(k * TICK, 21000, 22000 + 10 * k) == 0, k
    # ... until the armature has let go: then the rows fire from the reading again.
    assert ctl.update(13 * TICK, 21000, 22130) == CHARGE
    # A row that outruns the run-on fires within the lag, from where the run-on ends: shorter
    # than the reading would ask for, and aimed without the open lag.
    ctl = plus(RESIDUAL | AIM, **LAGS)
    _run_on_close(ctl)
    assert ctl.update(7 * TICK, 22000, 26000) == CHARGE
    assert 0 < ctl.timer.on_us < lut.on_time_us(22000, 26000 - 22000)
    assert ctl.timer.on_us == lut.on_time_us(ctl.close_pa, 26000 + ctl.row_slope * 7 // 1000 - ctl.close_pa)


def test_one_noisy_reading_run_on_past_the_aim_does_not_close_the_pulse():
    # One reading 1 kPa high gives the 3 ms rate 333 kPa/s, and its run-on passes the rows' lead;
    # the next readings are back where they were, and the charge runs on, re-timed.  Closed on
    # that one reading, zoo:21 (a sensor sigma of 0.09 kPa) closed its chirp's pulses 5 ms at a
    # time while the reference outran the valve (docs/controllers.md).
    ctl = plus(RESIDUAL | AIM, **LAGS)
    for k in range(3):
        assert ctl.update(k * TICK, 20000, 22000 + 10 * k) == CHARGE
    assert ctl.update(3 * TICK, 21000, 22030) == CHARGE
    for k in range(4, 12):
        assert ctl.update(k * TICK, 20000 + 10 * k, 22000 + 10 * k) == CHARGE, k
    assert ctl.timer.started == 0 and ctl.timer.state == PULSE


def test_a_row_within_the_close_lag_counts_a_table_pulse_from_where_it_was_aimed():
    # A short pulse closes before its air has reached the sensor (the valve opens late, and the
    # rate at the close can still be the other valve's tail).  A row within the close lag asks
    # from where the pulse was aimed, not from the reading: from the reading it fired the same
    # charge again, and the two ran past the reference together (paper-0.9 on zoo:chirp:1).
    ctl = plus(RESIDUAL | AIM, **LAGS)
    lut = ctl.lut
    k = 0
    while ctl.update(k * TICK, 20000, 21000 + 10 * k) == CHARGE:  # rows of 10 Pa a ms; the reading
        k += 1  # has not moved yet
    assert k > 20 and ctl.close_pa == 20000
    assert ctl.aim_pa == 21000 + 10 * (k - 1) + ctl.row_slope * 12 // 1000
    for j in range(k + 1, k + 7):  # the rows stay short of the aim: nothing fires
        assert ctl.update(j * TICK, 20000, 21000 + 10 * j) == 0, j
    # Past the close lag, the rows fire from the reading again.
    j = k + 7
    while ctl.update(j * TICK, 20000, 21000 + 10 * j) == 0:
        j += 1
    lead = ctl.row_slope * 12 // 1000
    assert ctl.waited >= 7000 and ctl.timer.on_us == lut.on_time_us(20000, 21000 + 10 * j + lead - 20000)


def test_after_the_close_lag_the_other_valve_answers_no_swing_short_of_the_aim():
    # A charge's reading runs past where it was aimed for a while after its close (its run-on
    # and overshoot).  Within 0.1 s of the close, rows between the aim and that reading fire no
    # discharge; a reference that falls past the aim gets one, from the aim.  Without the rule
    # (or past the 0.1 s) the discharge fires from the reading.
    def charged():
        ctl = plus(RESIDUAL | AIM, **LAGS)
        k = 0
        while ctl.update(k * TICK, 20000, 21000 + 10 * k) == CHARGE:
            k += 1
        return ctl, k

    ctl, k = charged()
    aim = ctl.aim_pa
    swing = aim + 2000  # the reading, past the aim
    for j in range(k + 1, k + 30):  # the close lag, then rows well short of the reading
        if j == k + 29:
            shut(ctl.q)  # a full update, whose books are up to date (the window keeps rows)
        assert ctl.update(j * TICK, swing, 21000 + 10 * j) == 0, j
    assert 7000 < ctl.waited < 100000 and ctl.blocks < 2
    assert ctl.update((k + 30) * TICK, swing, aim - 2000) == DISCHARGE
    assert ctl.timer.on_us == ctl.lut.on_time_us(aim, -2000)
    # The same rows from a reading short of the aim: the valve of the error, from the reading.
    ctl, k = charged()
    for j in range(k + 1, k + 10):
        ctl.update(j * TICK, 20000, 21000 + 10 * j)
    assert ctl.update((k + 10) * TICK, 20000, 23000) == CHARGE


def test_aim_allocates_nothing_while_it_re_times_pulses():
    ctl = plus(RESIDUAL | ADAPT | SUPPLY | AIM)
    plant = RelaxingPlant(20000, 90)
    counts = [0, 0]  # pulses re-timed, of them where a ramp stopped (no tuple to make in the lock)

    def loop():
        now = ticks_add(0, -3000000)
        started = on_us = last = -1
        for k in range(12000):
            # ramps of 200 and 100 kPa/s, faster than the valves, held after 20 ms, and steps
            ref = 20000 + 3000 * ((k // 4000) % 2) + min(k % 2000, 20) * (200 if (k // 2000) % 2 else -100)
            plant.step(ctl.update(now, plant.p, ref))
            t = ctl.timer
            if t.state == PULSE and t.started == started and t.on_us != on_us:
                counts[0] += 1
                if ref == last:
                    counts[1] += 1  # re-aimed where the ramp stopped
            started = t.started
            on_us = t.on_us
            last = ref
            now = ticks_add(now, TICK)

    ctl.update(0, plant.p, 20000)
    locked(loop)
    assert counts[0] > 0 and counts[1] > 0  # pulses were re-timed, in the lock


def test_plus_opts_by_name_and_their_errors():
    assert parse_opts("all") == ALL and parse_opts("none") == 0
    assert parse_opts("") == parse_opts("default") == DEFAULT == RESIDUAL | ADAPT | SUPPLY | AIM
    assert parse_opts("track,economy") == TRACK | ECONOMY and parse_opts("-adapt") == ALL & ~ADAPT
    for bad in ("fast", "track,-adapt", "track,"):
        try:
            parse_opts(bad)
        except ValueError as e:
            assert str(e).startswith(repr(bad) + ": use default, all, none, names from residual, track")
        else:
            assert False, bad


def _books(ctl):
    # A controller's own numbers and flags (its window, table and parts aside), but moved,
    # which each look writes before it reads it (_ready, _nearer), and the window keeps no look;
    # and what only plans its window: its end, and the band at rest it finds on a second plan.
    return sorted((k, v) for k, v in ctl.__dict__.items()
                  if type(v) in (int, bool) and k not in ("moved", "wake", "seen_ref", "band_ref", "band_lo", "band_hi"))


def short_path_run(name, opts, settle_ms=SETTLE_MS):
    # A relaxing plant with sensor noise; steps, a creep, a ramp, a square wave, a reading over
    # the ceiling, a triangle (1 ms rows that turn) and a staircase whose rows come 20 and 50 ms
    # apart (a lead ends between them).  Runs the controller with its window and
    # one with it shut on every tick in step: every output, and after each full update of the
    # first every number and flag, must be the second's.  Returns how many ticks ran the full
    # update, of how many.
    cfg = config({"plus_opts": opts, "max_pa": 45000, "band_infl_pa": 2000, "band_defl_pa": 1000})
    luts = Lut(bytearray(synthetic_blob(settle_ms))), Lut(bytearray(synthetic_blob(settle_ms)))
    ctl, every = make(name, cfg, luts[0]), make(name, cfg, luts[1])
    full = [0]
    inner = ctl.full

    def counted(now_us, p_pa, ref_pa):
        full[0] += 1
        out = inner(now_us, p_pa, ref_pa)
        assert _books(ctl) == _books(every), (name, opts, settle_ms, k)
        return out

    ctl.full = counted
    plant = RelaxingPlant(15000, 90, tau_ms=300)
    noise = Lcg(7)
    levels = (15000, 22000, 21000, 30000, 26000, 26200, 47000, 18000)
    now = ticks_add(0, -20000)  # across the tick wrap
    for k in range(22000):
        if k < 8000:
            ref = levels[k // 1000]
        elif k < 10000:
            ref = 18000 + (k - 8000) // 10  # a creep of 1 Pa per 10 ms
        elif k < 12000:
            ref = 20000 + (k - 10000) * 5  # a ramp of 5 kPa/s
        elif k < 16000:
            ref = 25000 + (3000 if (k // 700) % 2 else -3000)
        elif k < 20000:
            ref = 22000 + 6 * abs((k - 16000) % 2000 - 1000)  # 6 kPa/s up and down
        else:
            ref = 22000 + 300 * ((k - 20000) // 70 * 2 + (1 if (k - 20000) % 70 >= 20 else 0))
        p = plant.p + noise.below(61) - 30
        shut(every.q)
        want = every.update(now, p, ref)
        out = ctl.update(now, p, ref)
        assert out == want, (name, opts, settle_ms, k, out, want)
        plant.step(out)
        now = ticks_add(now, TICK)
    shut(every.q)
    every.update(now, plant.p, ref)
    counted(now, plant.p, ref)  # a full update, which takes the books an open window keeps
    assert bytes(luts[0].data) == bytes(luts[1].data)  # and learns the same
    return full[0], k + 2


def test_the_quiet_window_changes_no_output():
    # update() skips the full update on the ticks of its quiet window (shared/window.py), where
    # it would only keep books; with the window shut on every tick, every controller gives the
    # same output on every tick, and learns the same.
    # A table that settles in 4 s has RESIDUAL cut its pulses short (the window's CEIL and FLOOR).
    for name, opts, settle_ms in (("off", 0, SETTLE_MS), ("hysteresis", 0, SETTLE_MS), ("inverse", 0, SETTLE_MS),
                                  ("inverse-plus", ALL, SETTLE_MS), ("inverse-plus", RESIDUAL | ADAPT, SETTLE_MS),
                                  ("inverse-plus", RESIDUAL | ADAPT, 4000), ("inverse-plus", 0, SETTLE_MS),
                                  ("inverse-plus", DEFAULT, SETTLE_MS), ("inverse-plus", DEFAULT, 4000),
                                  ("inverse-plus", RESIDUAL | AIM, SETTLE_MS)):
        full, ticks = short_path_run(name, opts, settle_ms)
        assert full < ticks // 2, (name, opts, settle_ms, full)  # most ticks were quiet


def test_an_error_left_against_rows_that_stop_is_corrected_once_they_are_a_settle_time_old():
    # Two small steps up 0.1 s apart (a row), with the pressure knocked 1 kPa above them: the
    # row leaves the error to the rows that would follow, and when none comes, the look
    # discharges once the row is a settle time old (SETTLE_MS).
    ctl = plus(DEFAULT)
    plant = Plant(20000)
    ref = lambda k: 20000 if k < 2000 else 20050 if k < 2100 else 20100  # noqa: E731
    outs = run(ctl, plant, ref, 2050)
    assert DISCHARGE not in outs
    plant.p += 1000
    outs = run(ctl, plant, lambda k: ref(k + 2050), 100, start=2050 * TICK)
    assert DISCHARGE not in outs[60:]  # the row came at 2100: nothing against it yet
    outs = run(ctl, plant, lambda k: 20100, SETTLE_MS + 500, start=2150 * TICK)
    first = outs.index(DISCHARGE) + 2150  # the tick it opens
    assert 2100 + SETTLE_MS <= first <= 2100 + SETTLE_MS + 20, first


def test_rows_kept_across_the_tick_wrap_allocate_nothing():
    # The window that keeps rows writes ticks (the next decision, the lead's end) without an
    # intermediate reaching 2**30, where a 32-bit port's bytecode would allocate a big int.
    ctl = make("inverse-plus", config(), Lut(bytearray(synthetic_blob())))
    plant = RelaxingPlant(20000)
    kept = [0]

    def loop():
        now = ticks_add(0, -1500 * TICK)
        for k in range(3000):
            plant.step(ctl.update(now, plant.p, 20000 + 6 * abs(k % 1000 - 500)))  # 6 kPa/s up and down
            if ctl.q[0] and ctl.q[R_HELD]:
                kept[0] += 1
            now = ticks_add(now, TICK)
        return kept[0]

    ctl.update(ticks_add(0, -1501 * TICK), plant.p, 20000)
    assert locked(loop) > 1000


def test_rows_that_fire_nothing_are_kept_by_the_window():
    # On a ramp of 1 ms rows (3 kPa/s) every tick moves the reference; with AIM (the default) the
    # window keeps the rows that fire nothing, so most of them cost no full update, and once the
    # reference holds the window opens as before.  (Its outputs are those of the full update on
    # every tick: test_the_quiet_window_changes_no_output.)
    ctl = make("inverse-plus", config(), Lut(bytearray(synthetic_blob())))
    full = [0, 0]
    inner = [ctl.full]

    def counted(now_us, p_pa, ref_pa):
        full[0 if ref_pa != 20900 else 1] += 1
        return inner[0](now_us, p_pa, ref_pa)

    ctl.full = counted
    plant = RelaxingPlant(20000)
    now = 0
    kept = 0
    for k in range(600):
        ref = 20000 + (k * 3 if k < 300 else 900)  # 3 kPa/s for 0.3 s, then a hold
        plant.step(ctl.update(now, plant.p, ref))
        kept += ctl.q[0] != 0 and k < 300
        now = ticks_add(now, TICK)
    assert full[0] < 300 // 3, full  # rows: most kept
    assert kept > 200, kept
    assert full[1] < 30, full  # the hold: quiet as before
    assert ctl.q[0] != 0
    # A creep, 10 Pa rows every 20 ms after a hold: the window opened after the hold's quiet
    # ticks keeps the rows too, where they fire nothing (all 149 rows ran the full update before).
    ctl = make("inverse-plus", config(), Lut(bytearray(synthetic_blob())))
    inner[0] = ctl.full
    ctl.full = counted
    plant = Plant(20000)
    on_rows = [0, 0]
    for k in range(6000):
        ref = 20000 if k < 3000 else 20000 + 10 * ((k - 3000) // 20)
        before = full[0] + full[1]
        plant.step(ctl.update(now, plant.p, ref))
        if k > 3000 and (k - 3000) % 20 == 0:
            on_rows[0] += 1
            on_rows[1] += full[0] + full[1] - before
        now = ticks_add(now, TICK)
    assert on_rows[0] == 149 and on_rows[1] < on_rows[0] // 2, on_rows

# inverse-plus: the paper's inverse controller with six refinements, each one bit of `opts`
# so that its effect can be measured alone (the ablation in BENCHMARKS.md).  DEFAULT leaves
# TRACK and ECONOMY off: across the zoo TRACK makes see-saws on fast valves, ECONOMY's shortest
# pulses cost chirps and ramps up to 1.5x inverse's RMSE, and on the walls that lag the gas,
# where they once helped, AIM's rows now follow better (docs/controllers.md).
#   RESIDUAL  after a pulse, wait the settle time learned from the pulses so far (the time the
#             pressure took to stop moving), not the calibration's fixed wait, or only until
#             the relaxation's end can be extrapolated (1 s), then correct once more if the
#             error exceeds the table's resolution at that pressure, aiming from where the
#             last pulse's relaxation ends, not from the reading still on its way; a step
#             once that end is known aims from it too (not on a wall whose pulses are cut).  A step
#             smaller than twice the resolution that comes before that end is known waits for
#             this look, unless it comes within a settle time of the last such step (a row of
#             a staircase).  A charge whose pressure, run on until the valve has closed, would
#             pass the safety ceiling less 1/32 closes there, and the look tops up from where
#             it settles.  On a wall whose calibration settled in _CUT_SETTLE_US or more, a
#             pulse closes once its reading, run on to the close and less what the first 0.1 s
#             after a close gives back (learned per valve; none assumed before), is twice the
#             resolution past the reference (_cut): the slow relaxation comes back less far than
#             one pulse aimed at the settled end would overshoot.  There a relaxation only takes
#             the pressure further from where its pulse went, so once the give-back is over and
#             the reading is twice the resolution short, the top-up fires then, not at the look
#             (_short); on other walls only after a pulse fired on a moving reference's rows,
#             judged by the last block's mean (after steps and creeps it set off see-saws).  At
#             rest it follows a creeping reference and tops up a leak (twice the resolution);
#             there a step's pulse and the leak's test start from the last block's mean, not
#             from one reading (_base).  An error inside the dead zone but past half of it gets
#             the shortest pulse, which lands nearer (|e - z| < |e|), on a step or a look at a
#             reference that moved, not on a moving reference's rows (_nearer): across the zoo's
#             creeps 36 pairs better, 16 worse.  No pulse goes against rows still
#             coming (small steps within a settle time of each other) while the pressure is less
#             than twice the resolution ahead of them (_ahead_of_rows): the rows close that error
#             themselves, and the look fires it if they stop within a settle time.
#   TRACK     reference moves below JUMP_PA per tick are not steps but a slope (a chirp does
#             not fire every tick).  On a moving reference, every tick: open the
#             valve the error needs once the pressure is half a band behind where the reference
#             will be when the valve has opened (open_lag_us ahead), and close it once the
#             pressure, run on at its present rate until the valve has closed (close_lag_us),
#             will be half a band past where the reference will be then, or only a quarter band
#             past the extreme of a turn the reference's slowing foretells.  Each opening is one
#             pulse whose length the pressure itself decides; no waiting for relaxation.  The
#             band (band_pa, or from the table: about two shortest pulses' change with ECONOMY,
#             one and a half without) sets the trade between error and openings.
#   ADAPT     every undisturbed pulse updates the table in RAM (shared/adapt.py) with its
#             settled change: measured once it settles, or, since a wall relaxes for seconds
#             and the next step often comes first, extrapolated 1 s after the pulse from three
#             block means (Aitken's delta-squared: exact for one exponential decay), and
#             counted from where the last pulse's relaxation ends when this one fires before
#             it has; not from changes within twice the dead zone (the valve's opening).
#   SUPPLY    charge on-times scaled by the flow at the calibration supply over the flow at
#             the present one (shared/supply.py); set supply_pa before update(), 0 = unknown.
#   ECONOMY   TRACK's band is the wider one; the valve that undoes the last
#             pulse's overshoot opens only for an error over twice the resolution; inside the
#             dead zone nothing opens, except on a step whose error is within an eighth of the
#             dead zone's edge (the shortest pulse lands that close).
#   AIM       a reference that moves while a table pulse runs re-times that pulse: the table's
#             on-time from the reading the pulse started at to the reference as it is now (the
#             table's own question), not a new pulse from a reading the valve has not yet moved;
#             or it closes the pulse once the reading, run on to the close, has been there for
#             a rate's span (_RATE_US: one reading's noise, run on, passes it alone), allowing
#             for the calibration's overshoot, by which a reading runs ahead of its settled end
#             (the blob's overshoot_pct; a table that runs long).  On a reference that moves in
#             rows (changes within _ROW_MS of the last, the same way) a pulse aims where the
#             reference will be once the valves have answered (the rows' slope over open_lag +
#             close_lag), and the reading is to be at the reference then, not at a settled end
#             later (no allowance); when the rows stop for two of their gaps, the pulse aims at
#             where they stopped.  On a chirp the paper's controller restarted a full pulse on
#             every tick's change, and the valve's delay made each run on past the reference;
#             aiming at the reference as it is, the pulses lagged a moving one, and on fast
#             ramps and sines that cost up to 1.46x inverse's RMSE before the lead
#             (docs/controllers.md).  Where the new end has passed, the reference went behind
#             the start, or the reading is past it, the step fires as before.  A row within
#             close_lag of the last close fires from where that close was timed to run on to,
#             or from where a table pulse was aimed if that is further (a short pulse closes
#             before its air has reached the sensor), with no open_lag in its lead (the
#             armature still holds, so the valve flows on at once), and not at all where that
#             passes the reference (_held_row).  For the rest of the 0.1 s after a table
#             pulse's close, a reading past its aim, its own way, is its swing: the other valve
#             fires only for a reference past the aim, and from the aim (_swing_base).
# Most ticks of a board are bookkeeping only: the valves closed or a pulse running, no step,
# block end, conclusion or pulse end due, and no decision that can act.  The quiet window
# (shared/window.py) keeps those, and the decisions that cannot act (_idle_until); full() runs
# the others and opens the next window (_plan), but not on a reference new on this tick and the
# last, where none would hold.  Bit-exact: tests/core/test_plus.py.
# Integers only; update() allocates nothing.

from shared.adapt import Adapter
from shared.blob import meta_dict
from shared.compat import const, ticks_add, ticks_diff
from shared.pulse import PULSE, SETTLE, PulseTimer
from shared.safety import OK
from shared.supply import SCALE_ONE, scale
from shared.valves import CHARGE, DISCHARGE
from shared.window import BAND, BOOKS, ROWS, books, ceiling, decisions, floor, hold, shut, small_moves, until, window
from shared.windowed import Windowed

RESIDUAL = const(1)
TRACK = const(2)
ADAPT = const(4)
SUPPLY = const(8)
ECONOMY = const(16)
AIM = const(64)
ALL = const(95)
DEFAULT = const(77)  # RESIDUAL | ADAPT | SUPPLY | AIM: what helps across the zoo (docs/controllers.md)
OPTION_NAMES = (("residual", RESIDUAL), ("track", TRACK), ("adapt", ADAPT), ("supply", SUPPLY),
                ("economy", ECONOMY), ("aim", AIM))


def parse_opts(text):
    # 'default', 'all', 'none', names joined by ',', or '-name,...' to drop some from all;
    # ValueError else.  The simulator's --plus-opts and the board config's plus_opts read it.
    if text in ("default", ""):
        return DEFAULT
    if text == "all":
        return ALL
    if text == "none":
        return 0
    names = dict(OPTION_NAMES)
    parts = text.split(",")
    drop = all(p.startswith("-") for p in parts)
    opts = ALL if drop else 0
    for p in parts:
        bit = names.get(p.lstrip("-"))
        if bit is None or p.startswith("-") != drop:
            raise ValueError("%r: use default, all, none, names from %s, or -name,... to drop some"
                             % (text, ", ".join(n for n, _ in OPTION_NAMES)))
        opts = opts & ~bit if drop else opts | bit
    return opts

# Where the numbers come from.  Measured on the rig: the settle wait (the table's, then learned
# per pulse), the resolution at each pressure (the table's dead zone), the calibration supply,
# what a pulse gives back within 0.1 s of its close (learned per pulse); _CUT_SETTLE_US is
# derived from the look's time (below).
# Integer-range guards: _BIG_PA, _SLOPE_MAX, _DSLOPE_MAX, _LONG_US.  Chosen on the default
# plants (paper-0.6 and paper-0.9, with the paper plan's tables) and not yet derived from a
# calibration (issue #22): JUMP_PA, _BLOCK, _QUIET_*, _EARLY_*, _FLAT_PA, _RATE_US, _TURN_MS,
# the band factors _BAND_*_32 (with the fast plan's true dead zone they give a band of 0.4 kPa
# at 0.9 mm, where the paper plan's gave 7.6), and the valve lags (open_lag_us: the paper's
# valve, a 4 ms delay and half its 2 ms stroke; close_lag_us 5 ms, chosen on the zoo, not the
# 7 ms of its close: docs/controllers.md, "The lags").  Of these, JUMP_PA, _TURN_MS and the
# band factors serve only TRACK and ECONOMY, which DEFAULT leaves off; the settle detection
# (_BLOCK, _QUIET_*, _EARLY_*, _FLAT_PA), RESIDUAL's ceiling (_RATE_US, _CAP_LAG_MS) and AIM's
# lead and held armature (the valve lags) serve every table, judged on the zoo (BENCHMARKS.md).
# _ROW_MS is a fact of references, not of plants (below).
JUMP_PA = const(500)  # a reference change this large within one tick is a step
# A charge's peak past its settled end, in % of the change (the blob's overshoot_pct, measured
# by the calibration: host/invert.py): 2-69 % on every zoo member, 151-188 % on the slow walls,
# whose pressure runs ahead of a wall that lags by seconds.  AIM allows for it (_aim).
_OVER_MAX_PCT = const(1000)  # an overshoot_pct this large is no measurement (and err * it stays < 2**30)
_BLOCK = const(50)  # settle detection: means over blocks of this many samples ...
_QUIET_PA_S = const(150)  # ... that differ by less than this slope, _QUIET_BLOCKS times in a row,
_QUIET_BLOCKS = const(4)  # mean "settled" (a turning point of the relaxation is quiet only briefly)
_EARLY_AT = const(12)  # extrapolate from block means _EARLY_GAP blocks (0.2 s) apart, the first
_EARLY_GAP = const(4)  # ending 0.6 s after the pulse: estimates from 1.0 s on, taken from 1.2 s
_FLAT_PA = const(20)  # a relaxation moving less than this per gap is over
_NO_END = const(-(1 << 28))  # no extrapolated end yet (an end may be a little below 0 Pa)
_BACK_BLOCKS = const(2)  # the give-back span: what a pulse gives back in its first blocks after the close (0.1 s)
_BIG_PA = const(30000)  # ... and one moving more is no relaxation (and d2 * d2 stays < 2**30)
_RATE_US = const(3000)  # the pressure's rate, for TRACK, over this much time
_BAND_ECONOMY_32 = const(70)  # TRACK's band in 1/32 of the table's mean shortest charge change
_BAND_FINE_32 = const(48)  # ... without ECONOMY
_TURN_MS = const(1000)  # a turn of the reference further ahead than this is not foreseen ...
_SLOPE_MAX = const(1 << 19)  # ... nor one of a reference this steep (Pa/s; -s * 1000 stays small)
_DSLOPE_MAX = const(1 << 18)  # the most a slope may change in one period, Pa/s
_CUT_SETTLE_US = const(3000000)  # RESIDUAL cuts pulses short only on walls settling this slowly (_cut):
# a look at about 1 s (the extrapolation's first estimate) beats a relaxation's way back once its
# time constant passes 1/1.65 of that wait (the squared error of a shortfall held until the look
# against that of an overshoot decaying); a settle wait is about four time constants, so 2.4 s,
# and 3 s for the look's own pulse.
_CAP_LAG_MS = const(7)  # RESIDUAL's charge cap (the safety ceiling, a cut) counts at least the paper
# valve's own run-on at a close, its 6 ms delay and half its 2 ms stroke, not the shorter close_lag
# that serves a moving reference best: a ceiling is a limit (at 5 ms the grasp example's 8 -> 30 kPa
# charge on paper-0.9 ran past a 35 kPa limit and latched the board's fault)
_ROW_MS = const(100)  # AIM: reference changes this close are the rows of a moving reference (a
# board's 1 ms ticks, a CSV's 1-20 ms rows), not steps (the zoo holds a step 0.5 s or more; a
# creep's 0.25 s rows drift slowly enough for RESIDUAL's looks)
_LONG_US = const(1 << 28)  # "long ago" (a time difference of ticks is only valid up to 2**29 us)
_REST = const(0)
_RELAX = const(1)
_MASK = const((1 << 30) - 1)  # the window keeps ticks to 30 bits
_HALF = const(1 << 29)
W_ON, W_REF, W_N, W_SUM, W_BLOCK_AT, W_RATE_AT, W_RATE_P, W_RATE, W_NEXT = BOOKS
W_LO, W_HI = BAND
(R_ROWS, R_DIN, R_DOUT, R_SETTLE, R_ROW_AT, R_STEP_AT, R_STEP_REF, R_LAST_D, R_ROW_SLOPE, R_LEAD_MS, R_ZIN, R_ZOUT,
 R_BASE, R_SWING, R_AIM, R_AZ, R_ROW_DIR, R_LEAD_UNTIL, R_DUE, R_HELD, R_OPEN_MS, R_CLOSE_MS, R_BACK) = ROWS
_ROW_BAND_PA = const(2000)  # a window that keeps rows holds while the reading stays this near where it
# opened, with the least dead zone over that band (wider: a smaller least zone, fewer rows kept;
# narrower: more windows opened; exact either way, it sets only the board's cost, and little:
# 1, 2, 4, 8 kPa left 46.5, 47.1, 48.1, 48.1 % of paper-0.9's ticks on a 20 kPa/s triangle to
# the full update, and 18.1-18.7 % of zoo:3's on zoo:chirp:1)


def _since(now_us, at):
    # The tick the window kept as at (30 bits, compared modulo 2**30 like the ticks before now_us).
    el = ((now_us & _MASK) - at) & _MASK
    return ticks_add(now_us, -el if el < _HALF else _MASK - el + 1)


def _meta_int(meta, key):
    # A whole number from the blob's metadata; 0 when absent or not a number (an older table).
    try:
        return int(meta.get(key, "0"))
    except ValueError:
        return 0


class InversePlus(Windowed):
    def __init__(self, lut, safety, opts=ALL, period_us=10000, band_pa=0, open_lag_us=5000, close_lag_us=5000,
                 adapt_step=64):
        self.lut = lut
        self.safety = safety
        meta = meta_dict(lut.header["meta"])
        over = _meta_int(meta, "overshoot_pct")
        self.over_pct = over if 0 < over < _OVER_MAX_PCT else 0  # AIM: the reading's lead on the settled end
        self.opts = opts
        self.period_us = period_us
        self.open_lag_ms = open_lag_us // 1000
        self.close_lag_ms = close_lag_us // 1000
        self.cap_lag_ms = max(self.close_lag_ms, _CAP_LAG_MS)
        if band_pa <= 0:
            # The shortest pulse's change sets how finely a valve can follow: a band of about two
            # of them (ECONOMY) or one and a half.  Its mean over 10-40 kPa, the middle of the
            # paper's range, once, here; a rig with another range sets band_pa.
            z = 0
            for p in range(10000, 40001, 5000):
                z += lut.resolution_pa(p, 1)
            band_pa = z // 7 * (_BAND_ECONOMY_32 if opts & ECONOMY else _BAND_FINE_32) // 32
        self.half_band = band_pa // 2
        self.ceiling_pa = safety.max_pa - (safety.max_pa >> 5)  # RESIDUAL closes a charge short of it
        self.lo_pa = safety.min_pa  # readings the limits pass unchanged
        self.hi_pa = safety.max_pa
        self.small_moves = opts & TRACK != 0  # reference moves below JUMP_PA are no steps
        # AIM's rows that fire nothing are kept by the window (_rows_window); TRACK and ECONOMY
        # decide rows by rules it does not hold
        self.keeps_rows = opts & (RESIDUAL | AIM | TRACK | ECONOMY) == RESIDUAL | AIM
        # RESIDUAL on a wall whose relaxation lasts _CUT_SETTLE_US or more: its pulses are cut
        # (_cut) and topped up once the relaxation leaves them short (_short)
        self.cuts = opts & RESIDUAL != 0 and lut.settle_us >= _CUT_SETTLE_US
        self.q = window()  # the ticks on which update() only keeps books (shared/window.py)
        books(self.q, _BLOCK, _RATE_US, period_us)
        if self.small_moves:
            small_moves(self.q, JUMP_PA)
        self.timer = PulseTimer(min(lut.max_on_us, safety.max_on_us))
        # adaptation writes into the table: only a LUT read from a bytearray can take it
        self.adapter = Adapter(lut, adapt_step) if opts & ADAPT and isinstance(lut.data, bytearray) else None
        cal = meta.get("supply_kpa", "")
        try:
            self.cal_supply_pa = int(float(cal) * 1000)
        except ValueError:
            self.cal_supply_pa = 0  # no calibration supply recorded: no compensation
        self.supply_pa = 0  # the receiver sensor's reading, set by the caller
        self.settle_est_us = lut.settle_us  # learned; starts at the calibration's wait
        self.back_in_pa = 0  # learned: what a charge gives back in its first 0.1 s (none till then) ...
        self.back_out_pa = 0  # ... and a discharge
        self.band_ref = None  # the reference whose dead band at rest is band_lo..band_hi
        self.band_lo = self.band_hi = 0
        self.seen_ref = None  # the reference the last plan at rest found
        self.reset()

    def reset(self):
        self.timer.abort()
        self.primed = False
        shut(self.q)
        self.wake = 0  # the end of the quiet window being opened (ticks)
        self.last_ref = 0
        self.next_decision = 0
        self.pulses = 0
        self.fresh = True  # no pulse since reset
        self.phase = _REST
        self.clean = False  # the pulse under way is an undisturbed observation
        self.last_valve = 0  # valve of the last pulse since the last reference step
        self.pulse_valve = CHARGE  # valve of the pulse under observation
        self.waited = _LONG_US  # us since the last pulse closed (saturating: ticks wrap)
        self.last_now = 0
        self.moving = False  # the reference moved on the last full update
        self.p0_pa = 0  # settled pressure the pulse started from
        self.on_units = 0  # its on-time in table units, before supply scaling
        self.ref_then = 0  # reference at the previous decision, for the slope
        self.slope = 0  # Pa/s
        self.accel = 0  # Pa/s^2, of the reference
        self.turn = False  # the reference turns within _TURN_MS ...
        self.ext_pa = 0  # ... at this extreme
        self.tracking = False  # TRACK follows a moving reference, every tick
        self.rate = 0  # the pressure's rate, Pa/s, over the last _RATE_US ...
        self.rate_p = 0  # ... from this reading
        self.rate_at = 0  # ... at this tick
        self.n = 0  # settle detection block: samples, sum, and the previous block's sum
        self.sum = 0
        self.prev_sum = 0
        self.has_prev = False  # a block to compare with (not the first since the watch began)
        self.block_at = 0
        self.mean_pa = 0  # mean of the last full block
        self.calm = False
        self.quiet_run = 0
        self.blocks = 0  # blocks since the last pulse closed, and two of their means
        self.early0 = 0
        self.early1 = 0
        self.early_end = _NO_END  # the last extrapolated end
        self.settled_pa = 0  # where the last pulse's relaxation ends (measured or extrapolated)
        self.settled_ok = False  # ... known, and no pulse since
        self.cap_pa = self.ceiling_pa  # RESIDUAL closes a charge once the reading runs on past this ...
        self.floor_pa = 0  # ... and a discharge below this (0: no such bound)
        self.start_pa = self.close_pa = 0  # the reading a table pulse started from, and ran on to at its close
        self.run_seen = False  # AIM: the run-on has passed the aim, since run_at
        self.run_at = 0
        self.aim_pa = 0  # ... and where it was aimed (the table's settled end; AIM's re-timed one)
        self.watch_back = False  # the pulse under way is a table pulse: learn what it gives back
        self.residual_due = False  # RESIDUAL has yet to look at the last pulse's outcome
        self.look_ref = 0  # the reference when RESIDUAL last looked ...
        self.moved = False  # ... and it has moved since the look before
        self.step_at = 0  # AIM: the last reference step's tick and reference ...
        self.step_ref = 0
        self.last_d = 0  # ... and its change
        self.is_row = False  # the last step was a row (within _ROW_MS of the one before)
        self.row_fired = False  # the last pulse fired when the last step was a row
        self.row_slope = 0  # the rows' slope, Pa/s (0: not moving)
        self.leading = False  # the pulse under way aims ahead of the rows ...
        self.lead_until = 0  # ... and re-aims at the reference if none comes by this tick
        self.rows = False  # the reference has made a small step since reset ...
        self.row_at = 0  # ... last at this tick
        self.row_dir = 0  # a row's direction (1 up, -1 down), 0 after a small step that is none

    # -- settle detection, learning, adaptation ------------------------------------------------
    def _block(self, now_us, p_pa):
        # Block means of the pressure.  Returns True when a block completes quiet (its mean
        # within the quiet slope of the previous one); self.calm says the same with 3x slack.
        if self.n == 0:
            self.block_at = now_us
        self.n += 1
        self.sum += p_pa
        if self.n < _BLOCK:
            return False
        dt_ms = ticks_diff(now_us, self.block_at) // 1000 + 1
        thr = _QUIET_PA_S * dt_ms // 1000 * _BLOCK + _BLOCK
        d = self.sum - self.prev_sum
        if d < 0:
            d = -d
        first = not self.has_prev
        self.has_prev = True
        self.prev_sum = self.sum
        self.mean_pa = self.sum // _BLOCK
        self.n = 0
        self.sum = 0
        self.calm = not first and d <= 3 * thr
        self.quiet_run = self.quiet_run + 1 if not first and d <= thr else 0
        if self.phase == _RELAX:
            self.blocks += 1
            if self.blocks == _BACK_BLOCKS and self.watch_back:
                self._learn_back()
            k = self.blocks - _EARLY_AT
            if k >= 0 and k % _EARLY_GAP == 0:
                if k >= 2 * _EARLY_GAP and not self.timer.state:
                    self._extrapolate(self.mean_pa)
                self.early0 = self.early1
                self.early1 = self.mean_pa
        return self.quiet_run >= _QUIET_BLOCKS

    def _learn_back(self):
        # What a table pulse's first 0.1 s after the close gave back (the second block's mean
        # against where the reading ran on to), from a pulse that moved the pressure.
        charge = self.pulse_valve == CHARGE
        moved = self.close_pa - self.start_pa
        back = self.close_pa - self.mean_pa
        if not charge:
            moved = -moved
            back = -back
        if 4 * self.lut.resolution_pa(self.close_pa, 1 if charge else -1) <= moved:
            self._learn(charge, back if back > 0 else 0)

    def _learn(self, charge, back):
        # Up at once, down slowly: the give-back grows with the flow at the close, and a pulse
        # cut short of its settled end costs a look's wait.
        old = self.back_in_pa if charge else self.back_out_pa
        new = back if back > old else old - ((old - back) >> 3)
        if charge:
            self.back_in_pa = new
        else:
            self.back_out_pa = new

    def _cut(self, valve, ref_pa):
        # Where RESIDUAL closes a table pulse (cap_pa, floor_pa): on a wall whose relaxation lasts
        # _CUT_SETTLE_US or more, once the reading, run on to the close and less what the valve's
        # transient gives back, is twice the resolution past the reference; the top-up comes
        # sooner than the slow relaxation would come back (_short, or the look).
        self.cap_pa = self.ceiling_pa
        self.floor_pa = 0
        if not self.cuts:
            return
        if valve == CHARGE:
            c = ref_pa + 2 * self.lut.resolution_pa(ref_pa, 1) + self.back_in_pa
            if c < self.cap_pa:
                self.cap_pa = c
        else:
            c = ref_pa - 2 * self.lut.resolution_pa(ref_pa, -1) - self.back_out_pa
            self.floor_pa = c if c > 0 else 0

    def _extrapolate(self, x2):
        # From 1 s after the pulse, every 0.2 s: where its relaxation will end, if the last
        # three means decay like one exponential (same direction, shrinking).
        d1 = self.early1 - self.early0
        d2 = x2 - self.early1
        if d2 > _BIG_PA or d2 < -_BIG_PA:
            return
        if -_FLAT_PA <= d2 <= _FLAT_PA:
            end = x2
        elif (d1 > 0) == (d2 > 0) and 10 * (d2 if d2 > 0 else -d2) < 9 * (d1 if d1 > 0 else -d1):
            end = x2 + d2 * d2 // (d1 - d2)
            # An estimate is taken once the next agrees with it within the table's resolution:
            # a relaxation that is no one exponential moves it on, and a look fired on it lands
            # off (held out, zoo:29 after a 25 kPa vent: 0.3 kPa where 0.19 was due, then a top-up
            # back).  Not on a wall whose pulses are cut: there a top-up from the reading
            # (_short) corrects a wrong look sooner than the next estimate comes.
            last, self.early_end = self.early_end, end
            gap = end - last if end > last else last - end
            if not self.cuts and (last == _NO_END or gap > self.lut.resolution_pa(end, 1 if d2 > 0 else -1)):
                return
        else:
            self.early_end = _NO_END
            return
        self.settled_pa = end
        self.settled_ok = True

    def _conclude(self, now_us, quiet):
        # The pulse's relaxation is over (quiet), or the next pulse is due: learn how long a
        # quiet one took, and adapt from a clean one whose end is measured or extrapolated.
        self.phase = _REST
        if quiet:
            if self.clean and self._far(self.p0_pa, self.mean_pa - self.p0_pa):
                # only a pulse that moved the pressure from a known start says how long a
                # relaxation takes (one within the sensor's noise is quiet at once)
                self.settle_est_us += (self.waited - self.settle_est_us) >> 2
            self.settled_pa = self.mean_pa
            self.settled_ok = True
        if self.clean and self.settled_ok and self.adapter is not None:
            dp = self.settled_pa - self.p0_pa
            # Near the dead zone a pulse's change is the valve's opening, not what drifts: such
            # pulses would move every longer cell of the row by their noise.
            if self._far(self.p0_pa, dp):
                self.adapter.observe(self.pulse_valve, self.p0_pa, self.on_units, dp)
        self.clean = False

    # -- firing ---------------------------------------------------------------------------
    def _fire(self, now_us, p_pa, err, step):
        if self.opts & RESIDUAL and self._ahead_of_rows(now_us, p_pa, err):
            self.residual_due = True  # the look fires it if the rows stop short
            return False
        lut = self.lut
        on_us = lut.on_time_us(p_pa, err)
        if on_us <= 0:
            on_us = self._nearer(p_pa, err, step)
            if on_us <= 0:
                return False
        valve = CHARGE if err > 0 else DISCHARGE
        if self.opts & ECONOMY and not step and self.last_valve and valve != self.last_valve:
            if not self._far(p_pa, err):
                return False  # undoing an overshoot this small would only start a see-saw
        if self.phase == _RELAX and not self.timer.state:
            self._conclude(now_us, False)  # the last pulse's observation, before this one's
        self.on_units = on_us // lut.unit_us
        # Clean: fired once the last relaxation's end is known (as a calibration pulse fires once
        # the last one settled), or from a calm rest.  Its change counts from that end (the
        # pressure will settle there plus what this pulse adds), or at rest from the reading.
        self.clean = not self.timer.state and (self.settled_ok or (self.phase == _REST and self.calm))
        self.p0_pa = self.settled_pa if self.settled_ok else self.mean_pa
        self.settled_ok = False
        self._cut(valve, p_pa + err)
        self.start_pa = p_pa
        self.aim_pa = p_pa + err
        self.watch_back = True
        self.run_seen = False
        self.timer.start(now_us, valve, self._scaled(valve, on_us, p_pa, err), 0)
        self.pulse_valve = valve
        self.row_fired = self.is_row  # _short after it
        self.last_valve = valve
        self.pulses += 1
        self.fresh = False
        return True

    def _ahead_of_rows(self, now_us, p_pa, err):
        # The pressure is ahead of rows still coming its way (the last small step a row, within
        # a settle time, the other way from err) by less than twice the resolution: the rows
        # close that error as they come, and a pulse against them would be undone by the next
        # one with them (zoo:25 on a creep fired a discharge after every charge).
        return (self.row_dir != 0 and ticks_diff(now_us, self.row_at) < self.lut.settle_us
                and (err > 0) != (self.row_dir > 0) and not self._far(p_pa, err))

    def _nearer(self, p_pa, err, step):
        # An error inside the dead zone: the shortest pulse, where it lands nearer than none.
        # ECONOMY: a step's error within an eighth of the zone's edge (as close as the table's
        # resolution allows anyway).  RESIDUAL: any error past half the zone (|e - z| < |e|), on
        # a step or a look at a reference that moved, but not on a row: a moving reference
        # comes back within the zone on its own, and every tick of a chirp would open a valve.
        if step and self.opts & ECONOMY:
            return self._shortest(p_pa, err, 7)
        if self.opts & RESIDUAL and (step or self.moved) and not self.is_row:
            return self._shortest(p_pa, err, 4)
        return 0

    def _shortest(self, p_pa, err, eighths):
        # The shortest pulse for an error past eighths/8 of the dead zone, else 0.
        z = self.lut.resolution_pa(p_pa, err)
        e = err if err > 0 else -err  # here e < z <= 65535: the products stay small
        if 8 * e < eighths * z:
            return 0
        return self.lut.on_time_us(p_pa, z if err > 0 else -z)

    def _scaled(self, valve, on_us, p_pa, err):
        if valve == CHARGE and self.opts & SUPPLY and self.cal_supply_pa > 0 and self.supply_pa > 0:
            s = scale(self.cal_supply_pa, self.supply_pa, p_pa + (err >> 1))
            if s != SCALE_ONE:
                return (on_us >> 3) * s >> 5
        return on_us

    def _close_now(self, now_us, p_pa):
        self.timer.abort()
        self._closed(now_us, p_pa)

    def _at_close(self, p_pa):
        # The pressure, run on at its present rate until a valve closed now has closed.
        return p_pa + self.rate * self.close_lag_ms // 1000

    def _closed(self, now_us, p_pa):
        # A pulse just closed: watch its relaxation from here.  Its cut ends with it (a TRACK
        # pulse that follows closes where its band says).
        self.close_pa = self._at_close(p_pa)
        self.cap_pa = self.ceiling_pa
        self.floor_pa = 0
        self.phase = _RELAX
        self.waited = 0
        self.n = 0
        self.sum = 0
        self.has_prev = False
        self.calm = False
        self.quiet_run = 0
        self.blocks = 0
        self.early_end = _NO_END
        self.residual_due = True

    def _track(self, now_us, p_pa, ref_pa):
        # TRACK on a moving reference, every tick (see the header): a band around where the
        # reference will be once the valve has moved.
        if self.timer.state == PULSE:
            if self._track_close(p_pa, ref_pa):
                self._close_now(now_us, p_pa)
            else:
                self.timer.start(now_us, self.timer.valve, 2 * self.period_us, 0)  # on until the band says close
            return
        err = ref_pa + self.slope * self.open_lag_ms // 1000 - p_pa
        if err >= self.half_band or err <= -self.half_band:
            if self.phase == _RELAX:
                self._conclude(now_us, False)
            self.timer.start(now_us, CHARGE if err > 0 else DISCHARGE, 2 * self.period_us, 0)
            self.watch_back = False  # its close is the band's: no transient to learn from
            self.clean = False  # its length is the band's, not the table's: no observation
            self.settled_ok = False
            self.last_valve = self.timer.valve
            self.pulses += 1
            self.fresh = False

    def _track_close(self, p_pa, ref_pa):
        # Half a band past the reference once the valve has closed, but no further than a
        # quarter band past the extreme of a turn ahead: past it the reference comes back, and
        # the pressure would sit on one side of it all the while.
        half = self.half_band
        run = self._at_close(p_pa)
        fut = ref_pa + self.slope * self.close_lag_ms // 1000
        if self.timer.valve == CHARGE:
            goal = fut + half
            if self.turn and self.slope > 0 and self.ext_pa + (half >> 1) < goal:
                goal = self.ext_pa + (half >> 1)
            return run >= goal
        goal = fut - half
        if self.turn and self.slope < 0 and self.ext_pa - (half >> 1) > goal:
            goal = self.ext_pa - (half >> 1)
        return run <= goal

    def _base(self, p_pa):
        # The pressure a new pulse starts from: with RESIDUAL, where the last pulse's relaxation
        # is known to end while it is under way (the table's rows are settled pressures), at rest
        # the last block's mean (_BLOCK readings: one reading's noise, a sigma of up to 0.09 kPa on
        # the zoo's sensors against a resolution of 0.1 kPa, would aim a step's pulse or fire a
        # top-up by itself), else the reading.
        if not self.opts & RESIDUAL or self.timer.state:
            return p_pa
        if self.phase == _RELAX:
            return self.settled_pa if self.settled_ok else p_pa
        return self.mean_pa if self.has_prev else p_pa

    def _far(self, p_pa, err):
        # An error (or change) of at least twice the table's resolution at p_pa (not below twice
        # its least: a row's change, every tick of a chirp, needs no lookup).
        e = err if err > 0 else -err
        if e < 2 * (self.lut.zmin_in if err >= 0 else self.lut.zmin_out):
            return False
        return e >= 2 * self.lut.resolution_pa(p_pa, err)

    def _rate(self, now_us, p_pa):
        self.rate = (p_pa - self.rate_p) * 1000 // (ticks_diff(now_us, self.rate_at) // 1000)
        self.rate_p = p_pa
        self.rate_at = now_us

    def full(self, now_us, p_pa, ref_pa):
        # update() (shared/windowed.py) runs this on the ticks its quiet window does not keep;
        # waited and last_now wait for it (sums of positive tick differences, saturated at the
        # end, are the same either way).
        if self.q[W_ON]:
            self._take_books(now_us)
        moving = ref_pa != self.last_ref
        bits = self._update(now_us, p_pa, ref_pa)
        if moving and self.moving:
            # a new reference on every tick (a chirp, 1 ms rows): only a window that keeps rows holds
            if not self._rows_window(now_us, p_pa, bits):
                shut(self.q)
        else:
            self._plan(now_us, bits)
            if self.keeps_rows and self.q[W_ON]:
                self._plan_rows(p_pa, bits)
        self.moving = moving
        return bits

    def _take_books(self, now_us):
        # The books the open window kept since the last full update.
        q = self.q
        self.last_ref = q[W_REF]
        self.n = q[W_N]
        self.sum = q[W_SUM]
        self.block_at = _since(now_us, q[W_BLOCK_AT])
        self.rate_at = _since(now_us, q[W_RATE_AT])
        self.next_decision = _since(now_us, q[W_NEXT])
        self.rate_p = q[W_RATE_P]
        self.rate = q[W_RATE]
        if q[R_HELD]:
            self._take_rows(now_us)

    def _take_rows(self, now_us):
        # What the rows the window kept changed, as _is_step, _on_step and _lead would have.
        q = self.q
        self.slope = self.accel = 0
        self.turn = self.leading = False
        self.last_valve = 0
        self.ref_then = self.look_ref = self.last_ref
        self.is_row = self.rows = True
        self.row_at = _since(now_us, q[R_ROW_AT])
        self.row_dir = q[R_ROW_DIR]
        self.step_at = _since(now_us, q[R_STEP_AT])
        self.step_ref = q[R_STEP_REF]
        self.last_d = q[R_LAST_D]
        self.row_slope = q[R_ROW_SLOPE]
        self.lead_until = _since(now_us, q[R_LEAD_UNTIL])
        self.seen_ref = self.last_ref  # (only _rest_idle's plan reads it)
        if q[R_DUE]:
            self.residual_due = True

    def _plan(self, now_us, bits):
        # After a full update: the window holds while no limit is in play and no tracking runs,
        # with the valves closed and the timer idle or with the timer's pulse on, until a
        # decision that may act or its other ends (self.wake): the end of the relaxation watch
        # (waited reaching 4 settle times), and for a pulse its end and the safety cap; a
        # RESIDUAL charge only while it runs on to below the ceiling (_books closes it there).
        t = self.timer
        q = self.q
        if self.safety.state != OK or self.tracking or bits != t.valve or t.state == SETTLE:
            shut(q)
            return
        # the lead's end: _unlead clears the rows' slope there, before a row reads it (_lead)
        self.wake = self.lead_until if self.leading else ticks_add(now_us, _LONG_US)
        hold(q, bits, self.lo_pa, self.hi_pa)
        if bits:
            self._plan_pulse(bits)
        if self.phase == _RELAX:
            left = 4 * self.lut.settle_us - self.waited
            if left <= 0:
                shut(q)
                return
            if ticks_diff(ticks_add(now_us, left), self.wake) < 0:
                self.wake = ticks_add(now_us, left)
        self._open(self._idle_until(now_us))

    def _plan_rows(self, p_pa, bits):
        # The window of a plan with the valves closed keeps the rows that fire nothing too (a
        # creep's, which come after quiet ticks), as _rows_window's, within its own band.
        if bits or self.timer.state or not self.rows or self.leading:
            return
        if self.phase == _RELAX and self.waited < self.close_lag_ms * 1000:
            return  # the held armature's rows: _rows_window's, which ends with the lag
        self._keep_rows(p_pa, False)

    def _open(self, idle_until):
        # The window's end, decisions and books, as this full update leaves them.
        q = self.q
        until(q, self.wake, self.last_ref)
        decisions(q, self.next_decision, idle_until, self.ref_then)
        q[W_N] = self.n
        q[W_SUM] = self.sum
        q[W_BLOCK_AT] = self.block_at & _MASK
        q[W_RATE_AT] = self.rate_at & _MASK
        q[W_RATE_P] = self.rate_p
        q[W_RATE] = self.rate

    def _rows_window(self, now_us, p_pa, bits):
        # After a row (AIM, the reference new on this tick and the last): with the valves closed
        # and no lead under way, a window that keeps the rows that fire nothing (shared/window.py:
        # each tested as _is_step, _lead, _swing_base, _held_row and _fire would, against a dead
        # zone no larger than the table's there), and any decision for the full update.
        if not self.keeps_rows or bits or self.timer.state or self.safety.state != OK or self.leading or not self.rows:
            return False
        self.wake = ticks_add(now_us, _LONG_US)
        held = False
        if self.phase == _RELAX:
            left = 4 * self.lut.settle_us - self.waited
            if left <= 0:
                return False  # the watch ends
            held = self.waited < self.close_lag_ms * 1000
            if held:  # until the last close's armature is out (_held_row)
                left = self.close_lag_ms * 1000 - self.waited
            self.wake = ticks_add(now_us, left)
        hold(self.q, 0, self.lo_pa, self.hi_pa)
        self._keep_rows(p_pa, held)
        self._open(now_us)  # every decision is the full update's
        return True

    def _keep_rows(self, p_pa, held):
        # The rows' tests, in a window open with the valves closed: a row's size and timing, the
        # lead's books, and where a pulse aims from.
        if held:
            self._keep_held()
        elif self.phase == _REST and self.has_prev:
            self._keep_mean()
        else:
            self._keep_reading(p_pa)
        self._row_books()

    def _row_books(self):
        q = self.q
        lut = self.lut
        q[R_DIN] = 2 * lut.zmin_in
        q[R_DOUT] = 2 * lut.zmin_out
        q[R_SETTLE] = lut.settle_us
        q[R_ROW_AT] = self.row_at & _MASK
        q[R_STEP_AT] = self.step_at & _MASK
        q[R_STEP_REF] = self.step_ref
        q[R_LAST_D] = self.last_d
        q[R_ROW_SLOPE] = self.row_slope
        q[R_LEAD_MS] = self.open_lag_ms + self.close_lag_ms
        q[R_LEAD_UNTIL] = self.lead_until & _MASK
        q[R_DUE] = 0

    def _keep_mean(self):
        # _base at rest: from the last block's mean, against its dead zone.
        q = self.q
        q[R_ROWS] = 2
        q[R_BASE] = self.mean_pa
        q[R_ZIN] = self.lut.resolution_pa(self.mean_pa, 1)
        q[R_ZOUT] = self.lut.resolution_pa(self.mean_pa, -1)
        q[R_SWING] = 0

    def _keep_reading(self, p_pa):
        # From the reading, within _ROW_BAND_PA of this one (and the window's band), against the
        # least dead zone there; in a table pulse's give-back span, from its aim against its
        # swing (_swing_base).
        q = self.q
        lo = q[W_LO] if q[W_LO] > p_pa - _ROW_BAND_PA else p_pa - _ROW_BAND_PA
        hi = q[W_HI] if q[W_HI] < p_pa + _ROW_BAND_PA else p_pa + _ROW_BAND_PA
        hold(q, 0, lo, hi)
        q[R_ROWS] = 1
        q[R_ZIN] = self.lut.zone_floor(1, lo, hi)
        q[R_ZOUT] = self.lut.zone_floor(-1, lo, hi)
        q[R_SWING] = 0
        if self.phase == _RELAX and self.blocks < _BACK_BLOCKS and self.watch_back:
            q[R_SWING] = self.pulse_valve
            q[R_AIM] = self.aim_pa
            q[R_AZ] = self.lut.resolution_pa(self.aim_pa, -1 if self.pulse_valve == CHARGE else 1)

    def _keep_held(self):
        # _held_row's: from the furthest of the close, the reading run on to a close, the aim.
        q = self.q
        q[R_ROWS] = 3
        q[R_BASE] = self.close_pa
        q[R_AIM] = self.aim_pa
        q[R_BACK] = 1 if self.watch_back else 0
        q[R_OPEN_MS] = self.open_lag_ms
        q[R_CLOSE_MS] = self.close_lag_ms
        q[R_SWING] = self.pulse_valve

    def _idle_until(self, now_us):
        # Until when the coming decisions cannot act (no slope to follow, and a pulse on, no look
        # at the error, or the last one relaxing with its look not yet due): the window moves
        # over them.  now_us: the next may act.
        if self.slope or self.accel or self.turn or self.last_ref != self.ref_then:
            return now_us
        if self.timer.state == PULSE:
            return ticks_add(now_us, _LONG_US)
        if self.timer.state:
            return now_us
        if self.phase == _REST:
            return self._rest_idle(now_us)
        if not self.opts & RESIDUAL:
            left = 0 if self.fresh else self.lut.settle_us - self.waited
        elif self.last_ref != self.look_ref or (self.residual_due and self.settled_ok):
            left = 0
        elif self.residual_due:
            if self.cuts:
                if self.blocks >= _BACK_BLOCKS:
                    self._hold_short()
                left = self.settle_est_us - self.waited
            else:
                left = 0 if self._short(self.mean_pa, self.last_ref) else self.settle_est_us - self.waited
        else:
            left = _LONG_US
        return ticks_add(now_us, left) if left > 0 else now_us

    def _rest_idle(self, now_us):
        # At rest a decision looks at the error (_ready, _fire): it cannot act while the reading
        # stays within the band where the error is below the table's resolution (twice it with
        # RESIDUAL), so the window is narrowed to that band (from zone_floor: the least
        # resolution over it, so exact, not an estimate).
        if self.opts & RESIDUAL:
            if self.residual_due or self.last_ref != self.look_ref:
                return now_us
            k = 2
        elif self.fresh:
            return now_us
        else:
            k = 1
        if self.band_ref != self.last_ref:  # once per reference (the dead zones never adapt) ...
            if self.seen_ref != self.last_ref:
                self.seen_ref = self.last_ref  # ... that a second plan finds (not one moving every tick)
                return now_us
            self.band_ref = self.last_ref
            lo = self.last_ref - self._band(k, 1) + 1
            self.band_lo = lo if lo > self.lo_pa else self.lo_pa
            hi = self.last_ref + self._band(k, -1) - 1
            self.band_hi = hi if hi < self.hi_pa else self.hi_pa
        hold(self.q, 0, self.band_lo, self.band_hi)
        if self.has_prev and not self.band_lo <= self.mean_pa <= self.band_hi:
            return now_us  # the readings are in the band, but their mean, which decides, is not
        return ticks_add(now_us, _LONG_US)

    def _band(self, k, side):
        # How far below (side 1) or above (-1) the reference every reading has an error under k
        # times the resolution: k times the least resolution over that stretch.
        ref = self.last_ref
        z = self.lut.zone_floor(side, ref, ref)
        z = ref - side * k * z  # the stretch's far end, if the resolution were all that of ref
        z = self.lut.zone_floor(side, z, ref) if side > 0 else self.lut.zone_floor(side, ref, z)
        return k * z

    def _plan_pulse(self, bits):
        # A pulse's ends: its deadline and the safety cap; a RESIDUAL charge's ceiling.
        t = self.timer
        if ticks_diff(t.deadline, self.wake) < 0:
            self.wake = t.deadline
        cap = ticks_add(self.safety.opened_at, self.safety.max_on_us)
        if ticks_diff(cap, self.wake) < 0:
            self.wake = cap
        if self.opts & RESIDUAL and bits == CHARGE:
            ceiling(self.q, self.cap_pa, self.cap_lag_ms)
        elif self.floor_pa and bits == DISCHARGE:
            floor(self.q, self.floor_pa, self.close_lag_ms)

    def _update(self, now_us, p_pa, ref_pa):
        # The full tick, in parts that each keep a frame of at most 11 words (a larger one comes
        # from the heap on every call: tools/frames.py).
        self._books(now_us, p_pa)
        if self._is_step(now_us, p_pa, ref_pa):
            self._on_step(now_us, p_pa, ref_pa)
            return self.safety.limit(now_us, p_pa, self.timer.valve)
        if self.leading and ticks_diff(now_us, self.lead_until) >= 0:
            self._unlead(now_us, p_pa, ref_pa)
        decide = ticks_diff(now_us, self.next_decision) >= 0
        if decide:
            self.next_decision = ticks_add(now_us, self.period_us)
            self._slope(ref_pa)
        if self.tracking:
            self._track(now_us, p_pa, ref_pa)
        elif decide and self.timer.state != PULSE:
            self._look(now_us, p_pa, ref_pa)
        return self.safety.limit(now_us, p_pa, self.timer.valve)

    def _books(self, now_us, p_pa):
        # Every tick: the time since the last pulse closed, the pulse's end, the block means and
        # the relaxation's conclusion, the pressure's rate, and RESIDUAL's ceiling.
        if self.primed:
            dt = ticks_diff(now_us, self.last_now)
            if dt > 0:
                w = self.waited + dt
                self.waited = w if w < _LONG_US else _LONG_US
        self.last_now = now_us
        pulsing = self.timer.state == PULSE
        self.timer.update(now_us)
        if pulsing and self.timer.state != PULSE:
            self._closed(now_us, p_pa)
        if p_pa > self.safety.max_pa or p_pa < self.safety.min_pa:
            self.clean = False  # a reading the limits refuse: no observation to learn from
        quiet = self._block(now_us, p_pa)
        if self.phase == _RELAX and not self.timer.state:
            if quiet or self.waited >= 4 * self.lut.settle_us:
                self._conclude(now_us, quiet)
        if not self.primed:
            self.rate_p = p_pa
            self.rate_at = now_us
        elif ticks_diff(now_us, self.rate_at) >= _RATE_US:
            self._rate(now_us, p_pa)
        if self.opts & RESIDUAL and self.timer.state == PULSE and self._past_cut(p_pa):
            # The pulse would carry the pressure over the safety ceiling before the wall has
            # taken the air in, or past its cut (_cut): close it here; the residual look tops
            # up from where it settles.
            self.clean = False
            self._close_now(now_us, p_pa)

    def _past_cut(self, p_pa):
        if self.timer.valve == CHARGE:
            return p_pa + self.rate * self.cap_lag_ms // 1000 >= self.cap_pa
        return self.floor_pa != 0 and self._at_close(p_pa) <= self.floor_pa

    def _is_step(self, now_us, p_pa, ref_pa):
        # Whether the reference stepped (the first tick counts as one).
        d = ref_pa - self.last_ref
        if self.small_moves:
            step = d >= JUMP_PA or d <= -JUMP_PA
        else:
            step = d != 0
        if not self.primed:
            step = True
            self.primed = True
            self.ref_then = ref_pa
            self.step_ref = ref_pa  # no change yet to read a slope from (_lead)
        self.last_ref = ref_pa
        if not (step and self.opts & RESIDUAL) or self._far(p_pa, d):
            return step
        # A small step within a settle time of the last is a row of a staircase or a ramp: the
        # rows fire as they come, as the paper's controller fires them (waiting for each
        # relaxation's end would leave the ramp behind).
        row = self.rows and ticks_diff(now_us, self.row_at) < self.lut.settle_us
        self.rows = True
        self.row_at = now_us
        self.row_dir = (1 if d > 0 else -1) if row else 0
        if not row and self.phase == _RELAX and not self.settled_ok and not self.timer.state:
            # A small step while the last pulse still relaxes to an end not yet known: the
            # reading would aim it from the wrong place; the residual look, due once that end
            # is known, aims from the end.
            self.residual_due = True
            self.ref_then = ref_pa  # a jump, not a slope
            return False
        return step

    def _on_step(self, now_us, p_pa, ref_pa):
        self.tracking = False
        self.slope = 0
        self.accel = 0
        self.turn = False
        self.ref_then = ref_pa
        self.look_ref = ref_pa
        self.last_valve = 0
        self.next_decision = ticks_add(now_us, self.period_us)
        was = self.timer.state == PULSE
        ref_pa += self._lead(now_us, ref_pa)
        if was and self.opts & AIM and self._aim(now_us, p_pa, ref_pa):
            self.leading = self.row_slope != 0
            return
        if was:
            self.clean = False  # cut short: no observation
        # The old pulse no longer fits the new reference: let it relax (the paper's controller
        # restarts its fixed wait here; RESIDUAL keeps watching the relaxation under way).
        relaxing = self.phase == _RELAX and not self.opts & RESIDUAL
        # A step starts where the last relaxation is known to end, as the look does (the air
        # still to relax is no air in); on a wall whose pulses are cut that end is one estimate
        # no second confirmed, and there it starts from the reading.
        base = self._base(p_pa) if self.phase == _REST or not self.cuts else p_pa
        if self.is_row and not was and self.opts & AIM and self.phase == _RELAX:
            if self.waited < self.close_lag_ms * 1000:  # the last close's armature holds
                self._held_row(now_us, p_pa, ref_pa)
                return
            if self.blocks < _BACK_BLOCKS and self.watch_back:  # a table pulse's give-back span
                base = self._swing_base(p_pa, ref_pa)
        if base is not None and self._fire(now_us, base, ref_pa - base, True):
            self.leading = self.row_slope != 0
        elif was or relaxing:
            self._close_now(now_us, p_pa)

    def _swing_base(self, p_pa, ref_pa):
        # AIM: a row in the first 0.1 s after a table pulse's close (the give-back span), its
        # armature out.  A reading past where the pulse was aimed, its own way, is the pulse's
        # swing, not where it settles: a short pulse's run-on and overshoot can pass its whole
        # change (a 5 ms charge at 31 kPa on paper-0.9 peaks 5.8 kPa up and settles 3.1 up).
        # Against that swing the other valve fires only for a reference past the aim, and from
        # the aim (None: nothing fires); from the reading it answered the swing, and the next
        # row answered that (the slow sines' see-saw).  The pulse's own valve, or a reading
        # short of the aim, fires from the reading as before.
        charge = self.pulse_valve == CHARGE
        a = self.aim_pa
        if p_pa == a or (p_pa > a) != charge or ref_pa == p_pa or (ref_pa > p_pa) == charge:
            return p_pa
        if ref_pa == a or (ref_pa > a) == charge:
            return None
        return a

    def _held_row(self, now_us, p_pa, ref_pa):
        # AIM: a row within close_lag of the last close.  That valve still holds its armature (a
        # coil switched on again before it lets go keeps it in: docs/plants.md, "Valve"), so the
        # pressure runs on at least to where the close was timed for, and the valve fired again
        # flows on at once: no open_lag in the lead.  A row fired from the reading instead asked
        # again for the air still on its way, and on a fast ramp ran 2 kPa past it (zoo:9 on
        # zoo:grasp:2).  A table pulse counts from where it was aimed if that is further: one
        # shorter than the valve's delays closes before its air has reached the sensor, and
        # the 3 ms rate can still be the other valve's tail; from the reading, a row fired the
        # same valve again, the two ran past the reference, and the other valve answered from
        # that peak (paper-0.9 and zoo:15 on zoo:chirp:1 see-sawed).  Where the base passes the
        # reference nothing fires: the other valve would fight the air still flowing in or
        # out; the look decides once the armature is out.
        charge = self.pulse_valve == CHARGE
        base = self._at_close(p_pa)
        if (self.close_pa > base) == charge:
            base = self.close_pa
        if self.watch_back and (self.aim_pa > base) == charge:
            base = self.aim_pa  # watch_back: a table pulse (not TRACK's), its air not yet in the reading
        ref_pa -= self.row_slope * self.open_lag_ms // 1000
        if ref_pa == base or (ref_pa > base) != charge:
            self.residual_due = True
        elif self._fire(now_us, base, ref_pa - base, True):
            self.leading = self.row_slope != 0

    def _lead(self, now_us, ref_pa):
        # AIM on a moving reference: how far it moves on, at its rows' slope, while the valves
        # answer a pulse fired now (open_lag to open, close_lag to close).  0 unless this change
        # is a row: within _ROW_MS of the last change, and the same way (is_row: within it).
        self.leading = False  # until a pulse aims ahead (_unlead)
        dt = ticks_diff(now_us, self.step_at) // 1000
        d = ref_pa - self.step_ref
        self.step_at = now_us
        self.step_ref = ref_pa
        last = self.last_d
        self.last_d = d
        self.is_row = 0 < dt < _ROW_MS
        if not (self.is_row and self.opts & AIM) or last == 0 or (d > 0) != (last > 0):
            self.row_slope = 0
            return 0
        s = d * 1000 // dt
        s = _SLOPE_MAX if s > _SLOPE_MAX else -_SLOPE_MAX if s < -_SLOPE_MAX else s
        self.row_slope = s if not self.row_slope else (self.row_slope + s) >> 1
        self.lead_until = ticks_add(now_us, 2000 * dt + 1000)  # no row by then: the reference stopped
        return self.row_slope * (self.open_lag_ms + self.close_lag_ms) // 1000

    def _unlead(self, now_us, p_pa, ref_pa):
        # The rows stopped (two of their gaps and a tick without one): a pulse aimed ahead of
        # them aims at the reference where it stopped, allowing for the overshoot again.
        self.leading = False
        self.row_slope = 0
        if self.timer.state == PULSE and not self._aim(now_us, p_pa, ref_pa):
            self._close_now(now_us, p_pa)

    def _aim(self, now_us, p_pa, ref_pa):
        # AIM (see the header): re-time the table pulse under way for the reference as it is now,
        # from the reading it started at, unless the reading, run on to a close now, is there
        # already (the table's pulse runs long here): then close.  A new aim inside the dead
        # zone from the start takes the shortest pulse where that lands nearer (_nearer's rule),
        # and one whose time has run closes: the pulse is already open, and fired afresh from
        # the reading, which its air has not reached yet, it ran on by what it had been open
        # (zoo:9 on zoo:chirp:1: 1 ms more at 32.7 kPa, a 2.2 kPa jump for a 0.2 kPa aim).
        # False where no table pulse runs, the new aim lies behind its start, or the reading
        # itself is past the reference.
        t = self.timer
        err = ref_pa - self.start_pa
        charge = t.valve == CHARGE
        if not self.watch_back or err == 0 or (err > 0) != charge:
            return False  # watch_back: a table pulse runs, not one of TRACK's
        self.clean = False  # its change will not be that of the on-time it was fired with
        # The reading runs ahead of where the pulse settles, by up to the calibration's overshoot
        # (a peak past the settled end, in % of the change): only past that is it there.
        # On a moving reference the reading is to be at it now, not its settled end later.
        there = ref_pa + (0 if self.row_slope else err * self.over_pct // 100)
        run = self._at_close(p_pa)
        if run >= there if charge else run <= there:
            if p_pa >= there if charge else p_pa <= there:
                return False  # past it already: the step fires from the reading, as inverse's does
            # Run on from one reading and a 3 ms rate, the sensor's noise passes the aim by itself
            # (zoo:21's 0.09 kPa sigma gives the run-on 0.28 kPa at a 5 ms lag): it closes once
            # the run-on has held there over a rate's span, so that two rates agree.
            if not self.run_seen:
                self.run_seen = True
                self.run_at = now_us
            if ticks_diff(now_us, self.run_at) >= _RATE_US:
                self._close_now(now_us, p_pa)
                return True
        else:
            self.run_seen = False
        on_us = self.lut.on_time_us(self.start_pa, err)
        if on_us <= 0:
            on_us = self._shortest(self.start_pa, err, 4)
        if on_us <= 0 or not t.retime(now_us, self._scaled(t.valve, on_us, self.start_pa, err)):
            self._close_now(now_us, p_pa)
            return True
        self.last_valve = t.valve
        self.aim_pa = ref_pa
        self._cut(t.valve, ref_pa)
        return True

    def _slope(self, ref_pa):
        # Every decision period: the reference's slope and acceleration, a turn ahead, and
        # whether TRACK follows it.
        per_s = 1000000 // self.period_us
        s = (self.slope + (ref_pa - self.ref_then) * per_s) >> 1
        d = s - self.slope  # clamped (no reference turns this fast): d * per_s stays small
        d = _DSLOPE_MAX if d > _DSLOPE_MAX else -_DSLOPE_MAX if d < -_DSLOPE_MAX else d
        self.accel = (self.accel + d * per_s) >> 1
        self.slope = s
        self.ref_then = ref_pa
        # A turn of the reference ahead (slowing down): when, and its extreme.
        self.turn = False
        if -_SLOPE_MAX < s < _SLOPE_MAX and s != 0 and self.accel != 0 and (s > 0) != (self.accel > 0):
            t_ms = -s * 1000 // self.accel
            if t_ms < _TURN_MS:
                self.turn = True
                self.ext_pa = ref_pa + s * t_ms // 2000
        self.tracking = self.opts & TRACK != 0 and (self.slope > 100 or self.slope < -100)

    def _look(self, now_us, p_pa, ref_pa):
        # A decision with no pulse on and no tracking: fire again if the error asks for it.
        if self._ready(p_pa, ref_pa):
            base = self._base(p_pa)
            self._fire(now_us, base, ref_pa - base, False)

    def _ready(self, p_pa, ref_pa):
        self.moved = ref_pa != self.look_ref  # for _nearer
        if not self.opts & RESIDUAL:
            return self.fresh or self.waited >= self.lut.settle_us
        # One look per pulse, as soon as its end is known; after that, at rest, only for a
        # reference that moved or an error twice the resolution (a leak).  Looking again and
        # again would chase the relaxation's tail with pulses whose own relaxation outlasts
        # the step.
        if self.residual_due and (self.phase == _REST or self.settled_ok or self.waited >= self.settle_est_us
                                  or self._short(p_pa, ref_pa)):
            self.residual_due = False
            ready = True
        else:
            level = self._base(p_pa)
            ready = self.phase == _REST and (ref_pa != self.look_ref or self._far(level, ref_pa - level))
        self.look_ref = ref_pa
        return ready

    def _hold_short(self):
        # The window of a relaxation on a wall whose pulses are cut holds only while the reading
        # is short of the reference by less than twice the resolution (_short; _band: exact).
        if self.pulse_valve == CHARGE:
            lo = self.last_ref - self._band(2, 1) + 1
            if lo > self.lo_pa:
                hold(self.q, 0, lo, self.hi_pa)
        else:
            hi = self.last_ref + self._band(2, -1) - 1
            if hi < self.hi_pa:
                hold(self.q, 0, self.lo_pa, hi)

    def _short(self, p_pa, ref_pa):
        # A relaxation only takes the pressure further from where its pulse went: once the
        # valve's own give-back is over (2 blocks) and the pressure is twice the resolution short
        # of the reference, it will end shorter still.  On a wall whose pulses are cut, after any
        # table pulse, from the reading; elsewhere only after a pulse fired on a moving
        # reference's rows (after a step's or a creep's, see-saws), from the last block's mean
        # (the sensor's noise is of the order of the resolution), which changes only at a
        # block's end, a full update.
        if self.phase != _RELAX or self.blocks < _BACK_BLOCKS:
            return False
        if self.cuts:
            p = p_pa
        elif self.row_fired:
            p = self.mean_pa
        else:
            return False
        err = ref_pa - p
        if (err > 0) != (self.pulse_valve == CHARGE):
            return False
        return self._far(p, err)

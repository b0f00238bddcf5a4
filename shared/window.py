# A controller's quiet window: the ticks on which update() would drive the same valve bits and
# change nothing but its books, as the last full update() found them.  Every controller keeps
# one (an int32 array of the fields below) and opens it at the end of a full update; update()
# (shared/windowed.py) calls quiet() first, and the board's tick (firmware/tick.py) calls it
# itself, so on a quiet tick no Python method runs.  A board compiles this module as viper code (host/flash.py);
# elsewhere it runs as it is, with the same results (the viper subset of Python, ints below
# 2**30, ticks kept to 30 bits and compared modulo 2**30; a word that may be negative read as
# ((w + _HALF) & _MASK) - _HALF, since a 64-bit port's ptr32 loads leave it positive).
#
# The window holds while it is on, before its end (WAKE), with the reading within LO..HI and
# the reference at REF (or, with SMALL, moved by less than JUMP: not a step, and REF follows).
# With BOOKS it also counts the reading into a block (N readings, their SUM, the first at
# BLOCK_AT; a block's last reading needs the full update: N must lie below NMAX-1) and renews
# the pressure's rate (Pa/s) once RATE_US have passed since RATE_AT.  With a CEIL (inverse-plus's RESIDUAL
# during a charge) it holds only while the reading, run on at that rate for LAG ms, stays below;
# with a FLOOR (during a discharge), above.
# With a PERIOD it also keeps the decisions that cannot act: one falls due at NEXT, and before
# IDLE_UNTIL, on a reference still at THEN, it only moves NEXT on by PERIOD.
# With ROWS (inverse-plus's AIM, with the valves closed) it also keeps a reference change that
# is a row and fires nothing, tested as the full update would test it: smaller than DIN/DOUT,
# within SETTLE of the last row and 1.._ROW_MS ms after the last step; led by the rows' slope
# for LEAD_MS; and aimed from the reading (ROWS 1) or BASE (2), or from the swing's AIM, with
# an error inside ZIN/ZOUT (AZ), or against the rows and not far; or, with the last close's
# armature held (3), one whose lead does not pass the furthest of BASE (the close), the
# reading run on at the rate for CLOSE_MS, and AIM.  It writes what the full update would have
# kept of each row (ROW_AT .. HELD), which that update reads back.


from array import array

from shared.compat import const

if "ptr32" not in globals():
    globals()["ptr32"] = lambda a: a  # bytecode and CPython: index the array itself

_ON = const(0)
_WAKE = const(1)  # ticks, 30 bits
_LO = const(2)
_HI = const(3)
_BITS = const(4)
_REF = const(5)
_SMALL = const(6)
_JUMP = const(7)
_BOOKS = const(8)
_N = const(9)
_NMAX = const(10)
_SUM = const(11)
_RATE_US = const(12)
_RATE_AT = const(13)  # ticks, 30 bits
_RATE_P = const(14)
_RATE = const(15)
_CEIL = const(16)
_LAG = const(17)
_BLOCK_AT = const(18)  # ticks, 30 bits
_PERIOD = const(19)
_NEXT = const(20)  # ticks, 30 bits
_IDLE_UNTIL = const(21)  # ticks, 30 bits
_THEN = const(22)
_FLOOR = const(23)
_ROWS = const(24)  # 0: a reference change ends the window; 1: rows kept, aimed from the reading; 2: from
# BASE; 3: held, the last close's armature in (from BASE, the close, or past it)
_DIN = const(25)  # a row changes the reference by less than these (up, down) ...
_DOUT = const(26)
_SETTLE = const(27)  # ... within this many us of the last row (ROW_AT) ...
_ROW_AT = const(28)  # ticks, 30 bits
_STEP_AT = const(29)  # ... and within _ROW_MS of the last step (STEP_AT, to STEP_REF)
_STEP_REF = const(30)
_LAST_D = const(31)  # that step's change, and the rows' slope (Pa/s) ...
_ROW_SLOPE = const(32)
_LEAD_MS = const(33)  # ... led by this many ms
_ZIN = const(34)  # an error below these fires no pulse (up, down)
_ZOUT = const(35)
_BASE = const(36)
_SWING = const(37)  # the valve of the pulse whose swing this may be (0: none), its aim, the aim's zone
_AIM = const(38)
_AZ = const(39)
_ROW_DIR = const(40)  # written: the last kept row's direction (1, -1) ...
_LEAD_UNTIL = const(41)  # ... ticks, 30 bits
_DUE = const(42)  # ... 1 once a kept row left the look due (inverse-plus's residual_due)
_HELD = const(43)  # ... 1 once a row was kept
_OPEN_MS = const(44)  # ROWS 3: the valves' lags, and 1 if a table pulse's AIM counts
_CLOSE_MS = const(45)
_BACK = const(46)
_SIZE = const(47)
BOOKS = (_ON, _REF, _N, _SUM, _BLOCK_AT, _RATE_AT, _RATE_P, _RATE, _NEXT)  # what a full update reads back
BAND = (_LO, _HI)
ROWS = (_ROWS, _DIN, _DOUT, _SETTLE, _ROW_AT, _STEP_AT, _STEP_REF, _LAST_D, _ROW_SLOPE, _LEAD_MS, _ZIN, _ZOUT,
        _BASE, _SWING, _AIM, _AZ, _ROW_DIR, _LEAD_UNTIL, _DUE, _HELD, _OPEN_MS, _CLOSE_MS, _BACK)  # inverse-plus's
_ROW_MS = const(100)  # shared/inverse_plus.py's: a step this close to the last is a row ...
_SLOPE_MAX = const(1 << 19)  # ... and its slope's clamp (viper folds only its own: tests/test_tick.py)
_MASK = const(0x3FFFFFFF)
_HALF = const(0x20000000)


def quiet(q, now_us: int, p: int, ref: int) -> int:
    # 1 + the valve bits when this tick is in the window (its books kept), else 0 (nothing
    # changed: the full update is due).
    s = ptr32(q)
    if s[_ON] == 0:
        return 0
    now = now_us & _MASK
    if ((now - s[_WAKE]) & _MASK) < _HALF:
        return 0  # not before WAKE (ticks compared modulo 2**30, no intermediate reaching it)
    if p < ((s[_LO] + _HALF) & _MASK) - _HALF or p > ((s[_HI] + _HALF) & _MASK) - _HALF:
        return 0
    rate = 0
    due = 0
    if s[_BOOKS]:  # the rate as this tick renews it (a held row runs the reading on at it)
        rate = ((s[_RATE] + _HALF) & _MASK) - _HALF
        el = (now - s[_RATE_AT]) & _MASK
        due = 1 if el >= s[_RATE_US] and el < _HALF else 0
        if due:
            rate = (p - (((s[_RATE_P] + _HALF) & _MASK) - _HALF)) * 1000 // (el // 1000)
    d = ref - (((s[_REF] + _HALF) & _MASK) - _HALF)
    row = 0
    if d != 0:
        if s[_ROWS] != 0:
            row = 1
            if d >= s[_DIN] or -d >= s[_DOUT]:
                return 0
            el = (now - s[_ROW_AT]) & _MASK
            if el < _HALF and el >= s[_SETTLE]:
                return 0  # not a row but a step
            el = (now - s[_STEP_AT]) & _MASK
            dt = el // 1000
            if el >= _HALF or dt <= 0 or dt >= _ROW_MS:
                return 0  # no row either: the full update's rule for a step
            dl = ref - (((s[_STEP_REF] + _HALF) & _MASK) - _HALF)
            if dl >= _SLOPE_MAX or dl <= -_SLOPE_MAX:
                return 0  # (dl * 1000 stays below 2**30)
            last = ((s[_LAST_D] + _HALF) & _MASK) - _HALF
            slope = 0
            led = 0
            if last > 0:
                led = 1 if dl > 0 else 0
            elif last < 0:
                led = 1 if dl <= 0 else 0
            if led:
                v = dl * 1000 // dt
                if v > _SLOPE_MAX:
                    v = _SLOPE_MAX
                if v < -_SLOPE_MAX:
                    v = -_SLOPE_MAX
                slope = ((s[_ROW_SLOPE] + _HALF) & _MASK) - _HALF
                slope = v if slope == 0 else (slope + v) >> 1
            r = ref + slope * s[_LEAD_MS] // 1000  # where the rows lead
            base = p if s[_ROWS] == 1 else ((s[_BASE] + _HALF) & _MASK) - _HALF
            zin = s[_ZIN]
            zout = s[_ZOUT]
            fire = 1
            owed = 0  # the look is left due (inverse-plus's residual_due)
            if s[_ROWS] == 3:  # from the furthest of the reading run on to a close, the close, the aim
                a = p + rate * s[_CLOSE_MS] // 1000
                e = ((s[_AIM] + _HALF) & _MASK) - _HALF
                r -= slope * s[_OPEN_MS] // 1000  # the held valve flows on at once
                if s[_SWING] == 1:
                    if base > a:
                        a = base
                    if s[_BACK] != 0 and e > a:
                        a = e
                    if r > a:
                        return 0  # the held charge may fire again
                else:
                    if base < a:
                        a = base
                    if s[_BACK] != 0 and e < a:
                        a = e
                    if r < a:
                        return 0
                fire = 0
                owed = 1
            elif s[_SWING] != 0:
                a = ((s[_AIM] + _HALF) & _MASK) - _HALF
                if s[_SWING] == 1 and p > a and r < p:  # a charge's swing, the discharge asked for
                    if r >= a:
                        fire = 0
                    base = a
                    zin = s[_AZ]
                    zout = s[_AZ]
                elif s[_SWING] == 2 and p < a and r > p:
                    if r <= a:
                        fire = 0
                    base = a
                    zin = s[_AZ]
                    zout = s[_AZ]
            if fire:
                e = r - base
                if (e <= 0) if d > 0 else (e > 0):  # against the rows: no pulse while not far (ahead of them)
                    if e >= 0:
                        if e < s[_DIN] or e < zin:
                            owed = 1
                    elif -e < s[_DOUT] or -e < zout:
                        owed = 1
                if owed == 0:
                    if e > 0 and e >= zin:
                        return 0  # a pulse may fire
                    if e < 0 and -e >= zout:
                        return 0
        elif s[_SMALL] == 0 or d >= s[_JUMP] or d <= -s[_JUMP]:
            return 0
    decide = 0
    if row == 0 and s[_PERIOD] != 0 and ((now - s[_NEXT]) & _MASK) < _HALF:
        if ((now - s[_IDLE_UNTIL]) & _MASK) < _HALF or ref != ((s[_THEN] + _HALF) & _MASK) - _HALF:
            return 0  # a decision that may act
        decide = 1
    if s[_BOOKS]:
        n = s[_N]
        if n >= s[_NMAX] - 1:
            return 0
        if s[_CEIL] != 0 and p + rate * s[_LAG] // 1000 >= s[_CEIL]:
            return 0
        if s[_FLOOR] != 0 and p + rate * s[_LAG] // 1000 <= s[_FLOOR]:
            return 0
        if n == 0:
            s[_BLOCK_AT] = now
        s[_N] = n + 1
        s[_SUM] += p
        if due:
            s[_RATE] = rate
            s[_RATE_P] = p
            s[_RATE_AT] = now
    e = _MASK - now  # (now + x) & _MASK is now + x if x <= e else x - e - 1, no intermediate reaching 2**30
    if decide or row:
        s[_NEXT] = now + s[_PERIOD] if s[_PERIOD] <= e else s[_PERIOD] - e - 1
    if row:
        # the row's books, as the full update would keep them: a decision due, the rows', the lead's
        s[_THEN] = ref
        s[_IDLE_UNTIL] = now
        s[_ROW_AT] = now
        s[_ROW_DIR] = 1 if d > 0 else -1
        s[_STEP_AT] = now
        s[_STEP_REF] = ref
        s[_LAST_D] = dl
        s[_ROW_SLOPE] = slope
        if led:
            dt = 2000 * dt + 1000  # no row by then: the reference stopped (_lead)
            s[_LEAD_UNTIL] = now + dt if dt <= e else dt - e - 1
        if owed:
            s[_DUE] = 1
        s[_HELD] = 1
    s[_REF] = ref
    return s[_BITS] + 1


# Opening and shutting a window (a controller's full update, never the quiet ticks).
def window():
    # A new window, shut.
    return array("i", bytes(4 * _SIZE))


def shut(q):
    s = ptr32(q)
    s[_ON] = 0


def hold(q, bits: int, lo: int, hi: int):
    # Open: these valve bits while the reading stays within lo..hi ...
    s = ptr32(q)
    s[_ON] = 1
    s[_BITS] = bits
    s[_LO] = lo
    s[_HI] = hi
    s[_CEIL] = 0
    s[_FLOOR] = 0
    s[_ROWS] = 0
    s[_HELD] = 0  # (a full update read the last window's rows)


def until(q, wake_us: int, ref: int):
    # ... before the tick wake_us, on the reference ref.
    s = ptr32(q)
    s[_WAKE] = wake_us & _MASK
    s[_REF] = ref


def small_moves(q, jump_pa: int):
    # Reference moves below jump_pa are no steps (the window's REF follows them).
    s = ptr32(q)
    s[_SMALL] = 1
    s[_JUMP] = jump_pa


def books(q, nmax: int, rate_us: int, period_us: int):
    # Keep a block count and sum (N of at most nmax readings), the rate over rate_us, and the
    # decisions every period_us.
    s = ptr32(q)
    s[_BOOKS] = 1
    s[_NMAX] = nmax
    s[_RATE_US] = rate_us
    s[_PERIOD] = period_us


def decisions(q, next_us: int, idle_until_us: int, then: int):
    # The next decision is due at next_us; before idle_until_us, on the reference then, it cannot act.
    s = ptr32(q)
    s[_NEXT] = next_us & _MASK
    s[_IDLE_UNTIL] = idle_until_us & _MASK
    s[_THEN] = then


def ceiling(q, ceil_pa: int, lag_ms: int):
    # ... and while the reading, run on at the rate for lag_ms, stays below ceil_pa.
    s = ptr32(q)
    s[_CEIL] = ceil_pa
    s[_LAG] = lag_ms


def floor(q, floor_pa: int, lag_ms: int):
    # ... or while it, run on at the rate for lag_ms, stays above floor_pa.
    s = ptr32(q)
    s[_FLOOR] = floor_pa
    s[_LAG] = lag_ms

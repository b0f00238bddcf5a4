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
_SIZE = const(24)
BOOKS = (_ON, _REF, _N, _SUM, _BLOCK_AT, _RATE_AT, _RATE_P, _RATE, _NEXT)  # what a full update reads back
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
    d = ref - (((s[_REF] + _HALF) & _MASK) - _HALF)
    if d != 0:
        if s[_SMALL] == 0 or d >= s[_JUMP] or d <= -s[_JUMP]:
            return 0
    decide = 0
    if s[_PERIOD] != 0 and ((now - s[_NEXT]) & _MASK) < _HALF:
        if ((now - s[_IDLE_UNTIL]) & _MASK) < _HALF or ref != ((s[_THEN] + _HALF) & _MASK) - _HALF:
            return 0  # a decision that may act
        decide = 1
    if s[_BOOKS]:
        n = s[_N]
        if n >= s[_NMAX] - 1:
            return 0
        rate = ((s[_RATE] + _HALF) & _MASK) - _HALF
        el = (now - s[_RATE_AT]) & _MASK
        due = el >= s[_RATE_US] and el < _HALF
        if due:
            rate = (p - (((s[_RATE_P] + _HALF) & _MASK) - _HALF)) * 1000 // (el // 1000)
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
    if decide:
        d = _MASK - now  # (now + PERIOD) & _MASK, no intermediate reaching 2**30
        s[_NEXT] = now + s[_PERIOD] if s[_PERIOD] <= d else s[_PERIOD] - d - 1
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

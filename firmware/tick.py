# A channel's control tick: read, watch, decide, drive, over the channel's state in one int32
# array (LAYOUT below).  `make flash` compiles this module with mpy-cross -X emit=viper for a
# board whose MicroPython runs native code (host/flash.py): the state's loads and stores and
# the integer checks are then machine instructions, not interpreter steps and hash lookups,
# and only the sensor, the controller and the rare paths (a fault, a valve that changes) cost
# Python calls.  Elsewhere (CPython, the WebAssembly port) it runs as it is, with the same
# results: the source is the viper subset of Python, whose ints here never leave +-2**30.
#   - every number in the state fits 32 bits: ticks are kept to 30 bits (the RP2040's wrap;
#     the unix port's ticks run to 2**62) and compared by their difference modulo 2**30,
#     (a - b) & _MASK, which is "not before" below _HALF (no intermediate reaches 2**30, a big
#     int on a 32-bit port's bytecode);
#   - names of constants begin with "_" (viper folds them); what the rest of the firmware needs
#     of them is exported once, as tuples (LAYOUT, MODES, FAULT_BITS, SENSOR, SSC_I2C);
#   - ptr32(a) and ptr8(a) are the buffer itself where viper does not cast it;
#   - a word that may be negative is read as ((w + _HALF) & _MASK) - _HALF: viper's ptr32 loads
#     32 bits into a machine word, which on a 64-bit unix port leaves a negative one positive.

from shared.compat import const
from shared.window import quiet

if "ptr32" not in globals():
    globals()["ptr32"] = globals()["ptr8"] = lambda a: a  # bytecode and CPython: index it itself

# The state, one int32 each.  Ticks (masked to 30 bits): _NOW, _REF_AT, _REFILL_AT,
# _CLOSED_SINCE, _WINDOW_AT, _MOVED_AT, _OPENED_AT.
_NOW = const(0)  # the tick being run
_P = const(1)  # the last reading, Pa
_REF = const(2)  # the reference, Pa
_REF_AT = const(3)  # when the reference last changed, or a discharge fired ...
_STEADY = const(4)  # ... and whether that is _REFILL_STEADY_US ago
_REFILLS = const(5)  # charge openings in a row since the reference has been steady ...
_REFILL_AT = const(6)  # ... and when the first of them opened
_FAULTS = const(7)  # latched fault bits (firmware/channel.py F_*)
_MODE = const(8)  # CONTROL, PULSE or EXPERIMENT
_OUT = const(9)  # the valve bits driven
_HW = const(10)  # the valve whose timed pulse started this tick (0: none)
_MAX_PA = const(11)  # over pressure above this
_SAME = const(12)  # readings in a row identical to _LAST_P ...
_SAME_WORKING = const(13)  # ... and how many of them with a valve working
_LAST_P = const(14)
_SPIKES = const(15)  # a decaying count of spikes, and the last sample-to-sample change
_STEP = const(16)
_WAS_OPEN = const(17)  # leak watch: a valve was open at the last tick; closed since ...
_CLOSED_SINCE = const(18)
_RESTED = const(19)  # ... for _LEAK_QUIET_US; the rise is measured over windows from
_WINDOW_AT = const(20)  # _WINDOW_AT and _WINDOW_PA
_WINDOW_PA = const(21)
_MOVED_AT = const(22)  # the last tick the reading moved by _STUCK_PA while a valve was open
_MOVED_PA = const(23)
_DRAIN_RUN = const(24)  # windows in a row whose fall looked like a leak out, and the last fall
_LAST_FALL = const(25)
_OPENED_AT = const(26)  # when the valve now open was opened (the timer guard reads it)
_POLLED = const(27)  # the reference is read every tick (a pot, buttons, a sequence), not SET
_FEEDS = const(28)  # the controller reads the receiver's pressure (inverse-plus)
_SIZE = const(29)
LAYOUT = (_NOW, _P, _REF, _REF_AT, _STEADY, _REFILLS, _REFILL_AT, _FAULTS, _MODE, _OUT, _HW, _MAX_PA, _SAME,
          _SAME_WORKING, _LAST_P, _SPIKES, _STEP, _WAS_OPEN, _CLOSED_SINCE, _RESTED, _WINDOW_AT, _WINDOW_PA,
          _MOVED_AT, _MOVED_PA, _DRAIN_RUN, _LAST_FALL, _OPENED_AT, _POLLED, _FEEDS, _SIZE)

# A Honeywell SSC sensor's state (firmware/hal.py's AnalogSSC and I2cSSC, read by sense()).
_S_I2C = const(0)  # 1: I2C (2 status bits and 14-bit counts), 0: analog (adc.read_u16())
_S_ADDR = const(1)  # its I2C address
_S_LO = const(2)  # counts at 0 Pa
_S_K = const(3)  # Pa per count, 12 fractional bits
_S_FAULT_LO = const(4)  # counts outside these mean a broken wire (analog)
_S_FAULT_HI = const(5)
_S_COUNTS = const(6)  # the last raw reading
_S_FAULT = const(7)  # 1: the last reading is not to be trusted
_S_LAST = const(8)  # the last good reading, Pa (an I2C bus error repeats it)
_S_SIZE = const(9)
SENSOR = (_S_I2C, _S_ADDR, _S_LO, _S_K, _S_FAULT_LO, _S_FAULT_HI, _S_COUNTS, _S_FAULT, _S_LAST, _S_SIZE)
_SSC_I2C_MIN = const(1638)  # 10 % of 2**14: Honeywell SSC/HSC I2C output at 0 pressure ...
_SSC_I2C_MAX = const(14745)  # ... and 90 % at the range
SSC_I2C = (_SSC_I2C_MIN, _SSC_I2C_MAX)
_Q12 = const(12)

_MASK = const(0x3FFFFFFF)  # ticks modulo 2**30, differences within +-2**29
_HALF = const(0x20000000)

# Modes and fault bits, defined here (a viper module folds only its own constants) and exported
# to firmware/channel.py as MODES and FAULT_BITS.  The valve bits are shared/valves.py's.
_CONTROL = const(0)  # the controller tracks the reference
_PULSE = const(1)  # one raw timed pulse (PULSE command)
_EXPERIMENT = const(2)  # the calibration experiment (EXP command)
MODES = (_CONTROL, _PULSE, _EXPERIMENT)
_F_OVER = const(1)  # pressure above max_pa
_F_SENSOR = const(2)  # sensor out of range, diagnostic status or bus error
_F_STUCK = const(4)  # the reading did not move while a valve was open
_F_NOLUT = const(8)  # the controller needs a table that is missing or invalid
_F_LEAK = const(16)  # the pressure rose with both valves closed (charge valve stuck open?)
_F_STALL = const(32)  # the loop stopped ticking (the timer guard saw it)
_F_FROZEN = const(64)  # the reading stopped changing at all (a live sensor always shows noise)
_F_DRAIN = const(128)  # the pressure fell with both valves closed: a leak to atmosphere
_F_SUPPLY = const(256)  # the receiver sensor reads under supply_min (set by the board)
_F_NOISY = const(512)  # the reading jumps up and back (or down and back) further than air can move
FAULT_BITS = (_F_OVER, _F_SENSOR, _F_STUCK, _F_NOLUT, _F_LEAK, _F_STALL, _F_FROZEN, _F_DRAIN, _F_SUPPLY, _F_NOISY)
# a latched fault overrides the controller: all but a missing table
_HALT = const(_F_OVER | _F_SENSOR | _F_STUCK | _F_LEAK | _F_STALL | _F_FROZEN | _F_DRAIN | _F_SUPPLY | _F_NOISY)
_CLOSED = const(0)  # shared/valves.py (tests/test_tick.py checks that they agree)
_CHARGE = const(1)
_DISCHARGE = const(2)

# The fault watch's thresholds.
_STUCK_US = const(300000)  # a working valve open this long must move the reading ...
_STUCK_PA = const(150)  # ... by this much
_STUCK_MIN_PA = const(5000)  # a discharge valve only works above this
_LEAK_QUIET_US = const(2000000)  # closed this long, relaxation is over, and then ...
_LEAK_WINDOW_US = const(500000)  # ... a rise of _LEAK_PA within this window is a leak-in
_LEAK_PA = const(2000)
_DRAIN_PA = const(1000)  # ... a fall this large within one window is a leak out (relaxation 2 s
#                          after a pulse moves at most 0.6 kPa per 0.5 s on the paper's rig), and
_DRAIN_MIN_PA = const(300)  # ... so are falls of this much in _DRAIN_RUN windows in a row that do
_DRAIN_RUN_N = const(3)  # not shrink by a fifth each (a relaxation decays ~3x per window, a hole not)
_REFILL_STEADY_US = const(10000000)  # the reference constant and no discharge this long, then _REFILL_N charges
_REFILL_N = const(3)  # with no discharge between, all within _REFILL_STEADY_US, mean the air keeps
#                       leaking out between the controller's top-ups (a hole it is compensating)
_SPIKE_PA = const(1500)  # one sample's step beyond any valve's reach in 1 ms (0.9 mm: ~0.7 kPa)
_FROZEN_OPEN = const(12)  # identical readings in a row since a valve began to work (after its ~6 ms
#                           to open, >= 1 count a ms) ...
_FROZEN_RUN = const(40)  # ... or a valve set to work on a reading this long unchanged (beyond what
#                         a live sensor shows in a year at rest: an hour has runs of 22) ...
_FROZEN_CLOSED = const(1500)  # ... or at all, mean the sensor froze


def tick_all(chs, now_us: int, supply_pa: int):
    # Every channel's tick (Board.step): a loop here costs a board less than in bytecode.
    n = int(len(chs))
    k = 0
    while k < n:
        tick(chs[k], now_us, supply_pa)
        k += 1


def tick(ch, now_us: int, supply_pa: int) -> int:
    # One tick of channel ch (firmware/channel.py), over its state ch.st.  Returns the valve bits
    # driven.  The reference, the sensor and the controller are ch's objects; the rare paths
    # (a latched fault, a raw pulse or an experiment, a valve to drive) are ch's methods.  The
    # fault watch is inline (a call costs an RP2040 about 10 us): a faulty sensor's reading
    # proves nothing more, so the watch waits for it to be cleared; then a noisy or frozen
    # reading; a reading that does not move while a valve works against a real pressure
    # difference (stuck sensor or valve); a rise or a fall while both valves have been closed
    # for long enough that relaxation is over (a leak-in or a charge valve stuck open; a leak
    # out).
    st = ch.st
    s = ptr32(st)
    now = now_us & _MASK
    s[_NOW] = now
    if s[_POLLED]:
        ref = int(ch.reference.read(now_us))
    else:
        ref = int(ch.reference.ref_pa)
    sensor = ch.sensor
    ss = sensor.s
    p = int(sense(sensor, ss))
    max_pa = ((s[_MAX_PA] + _HALF) & _MASK) - _HALF
    s[_P] = p
    if ref != ((s[_REF] + _HALF) & _MASK) - _HALF:
        s[_REF_AT] = now
        s[_STEADY] = 0
        s[_REFILLS] = 0
        s[_REF] = ref
    elif s[_STEADY] == 0:
        d = (now - s[_REF_AT]) & _MASK
        if d >= _REFILL_STEADY_US and d < _HALF:
            s[_STEADY] = 1  # latched: ticks wrap
    if ptr32(ss)[_S_FAULT]:
        s[_FAULTS] |= _F_SENSOR
    if (s[_FAULTS] & (_F_SENSOR | _F_NOISY | _F_FROZEN)) == 0:
        last = ((s[_LAST_P] + _HALF) & _MASK) - _HALF
        d = p - last
        step = ((s[_STEP] + _HALF) & _MASK) - _HALF
        if (d > _SPIKE_PA and step < -_SPIKE_PA) or (d < -_SPIKE_PA and step > _SPIKE_PA):
            s[_SPIKES] += 4
            if s[_SPIKES] >= 12:
                s[_FAULTS] |= _F_NOISY
        elif s[_SPIKES] != 0:
            s[_SPIKES] -= 1
        s[_STEP] = d
        out = s[_OUT]
        working = 0
        if out == _DISCHARGE and p > _STUCK_MIN_PA:
            working = 1
        elif out == _CHARGE and p < (max_pa >> 1):
            working = 1
        if p == last:
            s[_SAME] += 1
            # counted apart from the valve's start: a live sensor's quiet run at rest (10 and
            # more repeats are common) must not carry into the valve's first milliseconds
            if working:
                s[_SAME_WORKING] += 1
            else:
                s[_SAME_WORKING] = 0
            if s[_SAME_WORKING] >= _FROZEN_OPEN or s[_SAME] >= _FROZEN_CLOSED or (working and s[_SAME] >= _FROZEN_RUN):
                s[_FAULTS] |= _F_FROZEN
        else:
            s[_SAME] = 0
            s[_SAME_WORKING] = 0
            s[_LAST_P] = p
        if out == _CLOSED:
            if s[_WAS_OPEN]:
                s[_WAS_OPEN] = 0
                s[_RESTED] = 0
                s[_CLOSED_SINCE] = now
                s[_WINDOW_AT] = now
                s[_WINDOW_PA] = p
            d = (now - s[_WINDOW_AT]) & _MASK
            if d >= _LEAK_WINDOW_US and d < _HALF:
                _window(st, now, p)
            s[_MOVED_AT] = now
            s[_MOVED_PA] = p
        else:
            s[_WAS_OPEN] = 1
            d = p - (((s[_MOVED_PA] + _HALF) & _MASK) - _HALF)
            if d > _STUCK_PA or d < -_STUCK_PA or working == 0:
                s[_MOVED_AT] = now
                s[_MOVED_PA] = p
            else:
                d = (now - s[_MOVED_AT]) & _MASK
                if d > _STUCK_US and d < _HALF:
                    s[_FAULTS] |= _F_STUCK
    if p > max_pa and (s[_FAULTS] & _F_SENSOR) == 0:
        s[_FAULTS] |= _F_OVER
    if s[_FAULTS] & _HALT:
        ch.halt(p)
        return s[_OUT]
    if s[_MODE] == _CONTROL:
        r = int(quiet(ch.q, now_us, p, ref))  # ctl.update(), without a Python call on a quiet tick
        if r != 0:
            bits = r - 1
        else:
            ctl = ch.ctl
            if s[_FEEDS]:
                ctl.supply_pa = supply_pa  # read only by a full update (a pulse's supply scaling)
            bits = int(ctl.full(now_us, p, ref))
        if bits != s[_OUT] and bits != 0:
            _refill(st, now, bits)
    else:
        bits = int(ch.special(now_us, p))
    if bits != s[_OUT] or s[_HW] != 0:
        ch.drive(bits)
    return s[_OUT]


def sense(sensor, ss) -> int:
    # One reading of sensor (firmware/hal.py), in Pa; its counts and fault go to its state ss
    # (sensor.s, passed in: the tick reads the fault there too).  I2C:
    # status 0 is normal, 2 (stale) and 3 (diagnostic) or a bus error (NAK) are faults.
    # Analog: Vout = Vs (0.1 + 0.8 P / Pmax); outside 2.5-97.5 % of the range, an open or
    # shorted wire.
    s = ptr32(ss)
    if s[_S_I2C]:
        try:
            sensor.i2c.readfrom_into(s[_S_ADDR], sensor.buf)
        except OSError:
            s[_S_FAULT] = 1
            return ((s[_S_LAST] + _HALF) & _MASK) - _HALF
        b = ptr8(sensor.buf)
        c = ((b[0] & 0x3F) << 8) | b[1]
        s[_S_COUNTS] = c
        s[_S_FAULT] = 0
        if b[0] >= 0x80 or c < _SSC_I2C_MIN // 2 or c > 16383 - _SSC_I2C_MIN // 2:
            s[_S_FAULT] = 1  # the top status bit: stale or diagnostic
        p = ((c - _SSC_I2C_MIN) * s[_S_K]) >> _Q12
        s[_S_LAST] = p
        return p
    c = int(sensor.adc.read_u16())
    s[_S_COUNTS] = c
    s[_S_FAULT] = 0
    if c < s[_S_FAULT_LO] or c > s[_S_FAULT_HI]:
        s[_S_FAULT] = 1
    return ((c - s[_S_LO]) * s[_S_K]) >> _Q12


def _window(st, now: int, p: int):
    # Every _LEAK_WINDOW_US with the valves closed: a rise is a leak-in, falls may be a leak out.
    s = ptr32(st)
    window_pa = ((s[_WINDOW_PA] + _HALF) & _MASK) - _HALF
    # rested latches: a tick difference is only valid up to 2**29 us (9 min)
    d = (s[_WINDOW_AT] - s[_CLOSED_SINCE]) & _MASK
    if s[_RESTED] == 0 and d >= _LEAK_QUIET_US and d < _HALF:
        s[_RESTED] = 1
    if s[_RESTED] == 0:
        s[_DRAIN_RUN] = 0  # the window began while the last pulse still relaxed
        s[_LAST_FALL] = 0
    elif p - window_pa > _LEAK_PA:
        s[_FAULTS] |= _F_LEAK
    else:
        _drain(st, window_pa - p)
    s[_WINDOW_AT] = now
    s[_WINDOW_PA] = p


def _drain(st, fall: int):
    # One window's fall in pressure with the valves long closed: a leak out?
    s = ptr32(st)
    if fall >= _DRAIN_MIN_PA and 5 * fall >= 4 * (((s[_LAST_FALL] + _HALF) & _MASK) - _HALF):
        s[_DRAIN_RUN] += 1
    else:
        s[_DRAIN_RUN] = 0
    s[_LAST_FALL] = fall
    if fall > _DRAIN_PA or s[_DRAIN_RUN] >= _DRAIN_RUN_N:
        s[_FAULTS] |= _F_DRAIN


def _refill(st, now: int, bits: int):
    # The controller opens a valve on a reference that has long been steady: _REFILL_N charges
    # with no discharge between, all within _REFILL_STEADY_US, mean the air keeps leaking out.
    s = ptr32(st)
    if bits == _DISCHARGE:
        s[_REF_AT] = now  # no hole is being topped up: the 10 s of steadiness count from here
        s[_STEADY] = 0
    if bits != _CHARGE or s[_STEADY] == 0:
        s[_REFILLS] = 0
        return
    d = (now - s[_REFILL_AT]) & _MASK
    if d >= _HALF:
        d = d - _MASK - 1  # before it: ticks are compared modulo 2**30
    if s[_REFILLS] == 0 or d > _REFILL_STEADY_US or d < 0:
        s[_REFILLS] = 0
        s[_REFILL_AT] = now
    s[_REFILLS] += 1
    if s[_REFILLS] >= _REFILL_N:
        s[_FAULTS] |= _F_DRAIN

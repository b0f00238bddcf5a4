# The one place that knows which interpreter runs us: const() and the ticks functions.
# On MicroPython both come from the firmware.  On CPython, ticks wrap at 2**30 like an RP2040's,
# so the simulator exercises the same wrap-around as a board does.

try:
    from micropython import const
except ImportError:
    def const(x):
        return x

try:
    from time import ticks_add, ticks_diff, ticks_us
except ImportError:
    import time as _time

    _HALF = const(1 << 29)
    _MASK = const((1 << 30) - 1)

    def ticks_add(ticks, delta):
        if not -_HALF <= delta < _HALF:
            raise OverflowError("ticks interval overflow")  # as MicroPython does
        return (ticks + delta) & _MASK

    def ticks_diff(new, old):
        return ((new - old + _HALF) & _MASK) - _HALF

    def ticks_us():
        return (_time.perf_counter_ns() // 1000) & _MASK

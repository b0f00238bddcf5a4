# Firmware figures on whichever MicroPython runs this (the unix port here):
#     MICROPYPATH=.:.frozen micropython tools/bench_firmware.py
# RAM after booting 4 channels with tables as large as a fast-plan calibration's, cost per loop tick, loop-period jitter against the real clock,
# and pulse-timing error (requested against actual on-time, median of 5) at a 1 ms tick.

import gc
import time

from tests.core.fakes import FakeSerial, World, make_machine, remove_scratch, scratch_store, write_file
from tests.core.fixtures import fast_plan_size_blob

# Four channels need I2C sensors on an RP2040 (three ADC inputs): SSC I2C at 0x28..0x2B.
CONFIG4 = """{"board": "pico", "limits": {"max_kpa": 102.0, "max_on_ms": 6000}, "channels": [
 {"charge_pin": 2, "discharge_pin": 3, "sensor": {"type": "i2c", "address": 40}, "lut": "lut0.bin"},
 {"charge_pin": 6, "discharge_pin": 7, "sensor": {"type": "i2c", "address": 41}, "lut": "lut1.bin"},
 {"charge_pin": 8, "discharge_pin": 9, "sensor": {"type": "i2c", "address": 42}, "lut": "lut2.bin"},
 {"charge_pin": 10, "discharge_pin": 11, "sensor": {"type": "i2c", "address": 43}, "lut": "lut3.bin"}]}"""


class RealClock:
    def ticks_us(self):
        return time.ticks_us()

    def sleep_until(self, t):
        d = time.ticks_diff(t, time.ticks_us())
        if d > 0:
            time.sleep_us(d)


def main():
    from firmware.app import Board

    world = World(p_pa=20000)
    store = scratch_store()
    write_file(store, "config.json", CONFIG4)
    blob = fast_plan_size_blob()
    for k in range(4):
        write_file(store, "lut%d.bin" % k, blob)
    gc.collect()
    before = gc.mem_alloc()
    try:
        board = Board(make_machine(world), store, RealClock(), FakeSerial())
    except Exception as e:
        print("boot_error", repr(e))
        return
    gc.collect()
    if not board.channels:
        print("boot_error", board.problems)
        return
    print("channels %d" % len(board.channels))
    print("ram_after_boot_bytes %d" % (gc.mem_alloc() - before))
    # Cost per tick: 4 channels ticking their controllers, a moving reference.
    n = 5000
    t0 = time.ticks_us()
    for k in range(n):
        for ch in board.channels:
            ch.reference.ref_pa = 30000 if (k // 500) % 2 else 15000
        board.step(k * 1000)
        world.advance_ms()
    print("tick_us_4ch %.2f" % (time.ticks_diff(time.ticks_us(), t0) / n))
    # Loop jitter against the real clock, at the 1 ms tick.
    periods = []
    t = time.ticks_us()
    last = t
    for k in range(2000):
        now = time.ticks_us()
        board.step(now)
        periods.append(time.ticks_diff(now, last))
        last = now
        t = time.ticks_add(t, 1000)
        board.clock.sleep_until(t)
    periods = sorted(periods[10:])
    print("period_median_us %d" % periods[len(periods) // 2])
    print("period_p99_us %d" % periods[len(periods) * 99 // 100])
    print("period_max_us %d" % periods[-1])
    # Pulse timing: a raw pulse timed by the channel at a 1 ms tick, measured on the pin; the
    # median of 5 per on-time (this host is shared: one pulse can meet a stall).
    ch = board.channels[0]
    errors = []
    for on_us in (20000, 37000, 100000, 250000):
        errors.append(median_of(lambda: pulse_error(board, world, ch, on_us), 5))
    print("pulse_error_us " + ",".join(str(e) for e in errors))


def median_of(fn, n):
    xs = sorted(fn() for _ in range(n))
    return xs[n // 2]


def pulse_error(board, world, ch, on_us):
    # One raw pulse at a 1 ms tick: actual open time on the pin minus the requested on-time.
    ch.set_controller("off")
    ch.clear()
    world.p = 0  # the longest pulse (250 ms at 400 Pa/ms) stays under the 102 kPa limit
    start = time.ticks_us()
    ch.start_pulse(start, 1, on_us)
    opened = closed = None
    t = start
    while closed is None:
        if ch.faults:
            raise RuntimeError("channel fault %s during the pulse" % ch.fault_text())
        now = time.ticks_us()
        ch.tick(now)
        world.advance_ms()  # the tank moves (a reading that never moves is a frozen sensor)
        if world.pins.get(2) and opened is None:
            opened = now
        if opened is not None and not world.pins.get(2):
            closed = now
        t = time.ticks_add(t, 1000)
        board.clock.sleep_until(t)
    return time.ticks_diff(closed, opened) - on_us

main()
remove_scratch()

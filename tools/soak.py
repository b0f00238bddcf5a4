# Soak test: the firmware on four channels, random references, against the real clock.
#     MICROPYPATH=.:.frozen micropython tools/soak.py [MINUTES]     (default 60; MicroPython only)
# Four tanks that fill towards a 100 kPa supply and vent towards 0, read over I2C (with a count
# of noise, as live sensors show); channels run inverse-plus, inverse-plus, inverse, hysteresis.
# Each minute: free heap after a collection, loop steps that took longer than the tick (missed
# deadlines) and the longest, wake-ups late by more than a tick and the worst, the faults.  This
# machine is a shared VM that pauses any process now and then for tens of ms (a board's loop is
# not), so a pass asks for no fault, a free heap that does not shrink, and at least 99 % of the
# steps within the tick; the rest are the host's pauses, reported as measured.  (The step itself
# allocates nothing, so no garbage collection can land in it: tests/core/test_firmware.py.)

import gc
import sys
import time

from firmware.app import STALL_US, Board
from tests.core.fakes import FakeSerial, make_machine, remove_scratch, scratch_store, write_file
from tests.core.fixtures import Lcg, synthetic_blob

PINS = ((2, 3), (6, 7), (8, 9), (10, 11))
CONTROLLERS = ("inverse-plus", "inverse-plus", "inverse", "hysteresis")
CONFIG = """{"board": "pico", "limits": {"max_kpa": 102.0, "max_on_ms": 6000}, "channels": [%s]}""" % ",".join(
    '{"charge_pin": %d, "discharge_pin": %d, "sensor": {"type": "i2c", "address": %d}, "lut": "lut%d.bin", '
    '"controller": "%s"}' % (c, d, 40 + k, k, CONTROLLERS[k]) for k, (c, d) in enumerate(PINS))


class Tanks:
    # (Its own loops allocate; the firmware's tick does not: tests/core/test_firmware.py.)
    def __init__(self):
        self.p = [0, 0, 0, 0]
        self.pins = {}
        self.opened = 0
        self.t_ms = 0

    def advance(self, ms):
        for _ in range(ms):
            self.t_ms += 1
            for k, (c, d) in enumerate(PINS):
                if self.pins.get(c):
                    self.p[k] += (100000 - self.p[k]) * 3 // 1000
                if self.pins.get(d):
                    self.p[k] -= self.p[k] * 3 // 1000

    def i2c_word(self, address):
        k = address - 40
        return 1638 + (self.p[k] * 1267) // 10000 + (self.t_ms + k) % 3 - 1


def main(minutes):
    tanks = Tanks()
    store = scratch_store()
    write_file(store, "config.json", CONFIG)
    for k in range(4):
        write_file(store, "lut%d.bin" % k, synthetic_blob())
    serial = FakeSerial()
    board = Board(make_machine(tanks), store, None, serial)
    if len(board.channels) != 4:
        print("boot failed:", board.problems)
        return 1
    rng = Lcg(7)
    next_ref = [0, 0, 0, 0]
    tick = board.tick_us
    start = time.ticks_us()
    t = start
    late = worst = step_max = over = steps = quick = 0
    heap = []
    minute = 0
    while True:
        now = time.ticks_us()
        elapsed_ms = time.ticks_diff(now, start) // 1000
        tanks.advance(elapsed_ms - tanks.t_ms)
        lag = time.ticks_diff(now, t)
        if lag > tick:
            late += 1
            worst = max(worst, lag)
        for k in range(4):
            if elapsed_ms >= next_ref[k]:
                board.channels[k].reference.ref_pa = 5000 + rng.below(50000)
                next_ref[k] = elapsed_ms + 2000 + rng.below(6000)
        board.step(now)
        took = time.ticks_diff(time.ticks_us(), now)
        steps += 1
        if took < 250:
            quick += 1
        if took > tick:
            over += 1
            step_max = max(step_max, took)
        if elapsed_ms >= (minute + 1) * 60000:
            minute += 1
            gc.collect()
            heap.append(gc.mem_free() if hasattr(gc, "mem_free") else 0)
            faults = ",".join(ch.fault_text() for ch in board.channels)
            print("minute %d: free heap %d B, steps over the tick %d of %d (longest %d us), late wake-ups %d "
                  "(worst %d us), faults %s" % (minute, heap[-1], over, steps, step_max, late, worst, faults))
            if minute >= minutes:
                break
        t = time.ticks_add(t, tick)
        if time.ticks_diff(t, now) < 0:
            t = now  # as the firmware's own loop does when late: no burst of catch-up ticks
        d = time.ticks_diff(t, time.ticks_us())
        if d > 0:
            time.sleep_us(d) if hasattr(time, "sleep_us") else time.sleep(d / 1e6)
    faulted = any(ch.faults for ch in board.channels)
    missed = over * 100 > steps
    shrank = len(heap) > 1 and heap[-1] < heap[0] - 2048
    print("soak %d min, %s: %d steps, %d under 250 us, %d over the %d us tick (%.3f %%, longest %d us), %d late wake-ups (worst %d us; "
          "the stall guard acts at %d us), free heap %d -> %d B, %s" % (
              minutes, sys.implementation.name, steps, quick, over, tick, 100.0 * over / max(1, steps), step_max, late, worst,
              STALL_US, heap[0] if heap else 0, heap[-1] if heap else 0, "faults" if faulted else "no fault"))
    ok = not (faulted or missed or shrank)
    remove_scratch()
    print("PASS" if ok else "FAIL")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main(int(sys.argv[1]) if len(sys.argv) > 1 else 60))

# Cost of the board-side hot paths, on whichever interpreter runs this file:
#     micropython tools/bench_core.py      python tools/bench_core.py
# Prints "<name> <microseconds per call>" lines (medians of 5) and the blob size per valve.

import sys

from shared.adapt import Adapter
from shared.blob import build
from shared.compat import ticks_add
from shared.controllers import config, make
from shared.lut import Lut
from shared.valves import CHARGE, DISCHARGE

try:
    from time import ticks_diff, ticks_us

    def clock_us():
        return ticks_us()

    def elapsed_us(t0):
        return ticks_diff(ticks_us(), t0)
except ImportError:
    from time import perf_counter

    def clock_us():
        return perf_counter()

    def elapsed_us(t0):
        return (perf_counter() - t0) * 1e6


def paper_grid_blob():
    # The paper's grid size per valve: 13 pressures x 51 errors.
    tables = []
    for valve in (CHARGE, DISCHARGE):
        cells = [200 + j * (37 + 5 * i) for i in range(13) for j in range(51)]
        tables.append((valve, 0, 4583, 250, 1000, 60000, cells, [300 + 50 * i for i in range(13)]))
    return build(tables, 100, 2000, "bench=paper-grid")


def median(xs):
    xs = sorted(xs)
    return xs[len(xs) // 2]


def lookups(lut, ps, es):
    for k in range(len(ps)):
        lut.on_time_us(ps[k], es[k])


def ticks(ctl, n):
    now = 0
    p = 20000
    for k in range(n):
        ref = 30000 if (k // 900) % 2 else 15000
        out = ctl.update(now, p, ref)
        if out == 1:
            p += 25
        elif out == 2:
            p -= 25
        now = ticks_add(now, 1000)


def timed(fn, calls):
    runs = []
    for _ in range(5):
        t0 = clock_us()
        fn()
        runs.append(elapsed_us(t0) / calls)
    return median(runs)


def observations(ad, n):
    # One table update per call (a settled pulse); alternating lengthen / shorten, mid-table.
    for k in range(n):
        ad.observe(1, 20000 + 37 * k, 300 + (k & 1) * 200, 9000)


def main():
    blob = paper_grid_blob()
    lut = Lut(blob)
    x = 1
    ps, es = [], []
    for _ in range(5000):
        x = (x * 75 + 74) % 65537
        ps.append(x % 60000 - 2000)
        x = (x * 75 + 74) % 65537
        es.append(x % 100000 - 50000)
    print("lookup %.3f" % timed(lambda: lookups(lut, ps, es), len(ps)))
    n = 20000
    for name in ("hysteresis", "inverse", "inverse-plus"):
        ctl = make(name, config({"band_infl_pa": 1380, "band_defl_pa": 620}), Lut(bytearray(blob)))
        print("%s %.3f" % (name, timed(lambda: ticks(ctl, n), n)))
    ad = Adapter(Lut(bytearray(blob)))
    print("adapt_observe %.3f" % timed(lambda: observations(ad, 200), 200))
    print("loop_overhead %.3f" % timed(lambda: ticks(make("off", config()), n), n))
    print("blob_bytes_per_valve %d" % (len(blob) // 2))
    print("interpreter %s" % sys.implementation.name)


main()

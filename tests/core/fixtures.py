# Blobs and helpers for the core cases.  Runs on CPython, the unix port and the WebAssembly port.

import struct
from binascii import crc32

from shared.blob import HEADER_SIZE, MAX_STEP_PA, MAX_UNIT_US, build
from shared.valves import CHARGE, DISCHARGE

# A plausible grid: 12 pressures (0..55 kPa), 51 errors (0.5..50.5 kPa), 100 us units.
P0, DP, NP = 0, 5000, 12
E0, DE, NE = 500, 1000, 51
UNIT_US = 100
SETTLE_MS = 1500


def synthetic_cells(np_, ne, slow):
    # On-time grows with error and with pressure (less flow near the supply): monotone.
    cells = []
    for i in range(np_):
        for j in range(ne):
            cells.append(200 + j * (41 + slow * i))
    return cells


def synthetic_dz(np_, base):
    return [base + 60 * i for i in range(np_)]


def synthetic_blob(settle_ms=SETTLE_MS, meta="plant=synthetic\norifice_mm=0.9\nsupply_kpa=100.0", zone_pa=None):
    # zone_pa: one dead zone for every row of both tables (else a growing one per table)
    zin, zout = ([zone_pa] * NP,) * 2 if zone_pa else (synthetic_dz(NP, 600), synthetic_dz(NP, 400))
    infl = (CHARGE, P0, DP, E0, DE, 5000, synthetic_cells(NP, NE, 3), zin)
    defl = (DISCHARGE, P0, DP, E0, DE, 5000, synthetic_cells(NP, NE, 1), zout)
    return build([infl, defl], UNIT_US, settle_ms, meta)


# The same span with the error axis's fine segment: 8 steps of 250 Pa, then 1000 Pa steps.
FINE_DE, FINE_N, NE_FINE = 250, 8, 57


def fine_blob():
    infl = (CHARGE, P0, DP, E0, DE, 5000, synthetic_cells(NP, NE_FINE, 3), synthetic_dz(NP, 300), FINE_DE, FINE_N)
    defl = (DISCHARGE, P0, DP, E0, DE, 5000, synthetic_cells(NP, NE_FINE, 1), synthetic_dz(NP, 200), FINE_DE, FINE_N)
    return build([infl, defl], UNIT_US, SETTLE_MS, "plant=synthetic")


def fast_plan_size_blob():
    # As large as a fast-plan table gets (host/invert.py): 45 pressures, 20 fine and 40 coarse errors.
    n_e, dz = 61, synthetic_dz(45, 300)
    infl = (CHARGE, 0, 1250, 0, 1375, 20000, synthetic_cells(45, n_e, 3), dz, 100, 20)
    defl = (DISCHARGE, 0, 1250, 0, 1375, 20000, synthetic_cells(45, n_e, 1), dz, 100, 20)
    return build([infl, defl], UNIT_US, SETTLE_MS, "plant=synthetic")


def worst_case_blob():
    # Every limit the header allows at once: largest steps and unit, cells swinging 0..65535.
    cells = [0 if (i + j) % 2 else 65535 for i in range(4) for j in range(4)]
    dz = [0, 0, 0, 0]
    infl = (CHARGE, -(1 << 20), MAX_STEP_PA, 0, MAX_STEP_PA, 65535, cells, dz, MAX_STEP_PA, 1)
    defl = (DISCHARGE, -(1 << 20), MAX_STEP_PA, 0, MAX_STEP_PA, 65535, cells, dz)
    return build([infl, defl], MAX_UNIT_US, 65535, "")


def patched(blob, offset, fmt, value):
    # Overwrite one field and re-seal the CRC, so only that field is wrong.
    b = bytearray(blob)
    struct.pack_into(fmt, b, offset, value)
    struct.pack_into("<I", b, len(b) - 4, crc32(b[:-4]) & 0xFFFFFFFF)
    return bytes(b)


INFL_DESC = HEADER_SIZE  # offset of the inflation table descriptor


def raises(exc, fn, *args):
    # The exception raised (for message checks); fails when fn returns normally.
    try:
        fn(*args)
    except exc as e:
        return e
    raise AssertionError("%s not raised" % exc.__name__)


class Lcg:
    # A tiny deterministic generator whose products stay small ints on a 32-bit port.
    def __init__(self, seed=1):
        self.x = seed

    def below(self, n):
        self.x = (self.x * 75 + 74) % 65537
        return self.x % n


def locked(fn):
    # Call fn() with the heap locked where the interpreter can (MicroPython); a MemoryError then
    # means fn allocated.  On CPython it just calls fn().  Build fn (a lambda) before the lock.
    try:
        from micropython import heap_lock, heap_unlock
    except ImportError:
        return fn()
    heap_lock()
    try:
        return fn()
    finally:
        heap_unlock()

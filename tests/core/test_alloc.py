# No allocation in the tick: lookup and every controller's update() under heap_lock, including
# the worst-case corners the blob header allows (there a 32-bit port would allocate a big int
# if any intermediate reached 2**30).

from shared.blob import MAX_UNIT_US
from shared.compat import ticks_add
from shared.controllers import config, make
from shared.lut import Lut
from tests.core.fixtures import fine_blob, locked, synthetic_blob, worst_case_blob

STEP = 16383  # MAX_STEP_PA


def sweep_lookup(lut, p_lo, p_hi, p_step, e_hi, e_step):
    # Returns how many queries gave a pulse (a sum of on-times would itself outgrow a small int).
    hits = 0
    p = p_lo
    while p <= p_hi:
        e = -e_hi
        while e <= e_hi:
            if lut.on_time_us(p, e) > 0:
                hits += 1
            e += e_step
        if lut.resolution_pa(p, 1) < 0 or lut.resolution_pa(p, -1) < 0:
            hits = -(1 << 20)
        p += p_step
    return hits


def run_controller(ctl, ticks, start):
    # Pressure and reference patterns that take the controller through every state.
    now = start
    p = 20000
    switches = 0
    for k in range(ticks):
        ref = 30000 if (k // 700) % 2 else 15000
        out = ctl.update(now, p, ref)
        if out == 1:
            p += 20
        elif out == 2:
            p -= 20
        switches += out
        now = ticks_add(now, 1000)
    return switches


def test_lookup_allocates_nothing():
    for lut in (Lut(synthetic_blob()), Lut(fine_blob())):
        assert locked(lambda: sweep_lookup(lut, -10000, 70000, 777, 60000, 313)) > 0


def test_worst_case_header_stays_small_int():
    lut = Lut(worst_case_blob())
    lo = -(1 << 20)
    hi = lo + 3 * STEP
    # Remainders at 0, 1, step-1 and the clamped edge (= step): the largest products.
    total = locked(lambda: sweep_lookup(lut, lo - 5, hi + 5, STEP // 2 - 1, 3 * STEP + 7, STEP // 3 - 1))
    assert total > 0
    assert locked(lambda: lut.on_time_us(hi - 1, 3 * STEP - 1)) <= 65535 * MAX_UNIT_US
    assert locked(lambda: lut.on_time_us(hi + 99999, 10 ** 8)) == 65535 * MAX_UNIT_US


def test_controllers_allocate_nothing():
    lut = Lut(synthetic_blob(settle_ms=200))
    for name in ("off", "hysteresis", "inverse"):
        ctl = make(name, config({"band_infl_pa": 1500, "band_defl_pa": 700}), lut)
        run_controller(ctl, 50, 0)  # warm up outside the lock
        start = ticks_add(0, -3000000)
        assert locked(lambda: run_controller(ctl, 6000, start)) >= 0


def test_worst_case_controller_stays_small_int():
    lut = Lut(worst_case_blob())
    ctl = make("inverse", config({"max_on_us": 65535 * MAX_UNIT_US}), lut)
    ctl.update(0, 0, 0)
    start = ticks_add(0, -1000000)
    assert locked(lambda: run_controller(ctl, 3000, start)) >= 0


def test_the_lock_catches_allocation():
    # Proves the harness: where the heap can be locked, building a list under it must fail.
    try:
        from micropython import heap_lock  # noqa: F401
    except ImportError:
        return
    try:
        locked(lambda: [1, 2, 3])
    except MemoryError:
        return
    raise AssertionError("heap_lock did not catch an allocation")

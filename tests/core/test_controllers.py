# Hysteresis, inverse and the safety limits, driven tick by tick with time passed in.

from shared.compat import ticks_add
from shared.controllers import config, make
from shared.lut import Lut
from shared.pulse import IDLE
from shared.safety import CAPPED, OVER, UNDER, Safety
from shared.valves import CHARGE, CLOSED, DISCHARGE
from tests.core.fixtures import Lcg, raises, synthetic_blob

TICK = 1000


def ticks_of(us):
    return (us + TICK - 1) // TICK


def drive(ctl, start, ticks, p_pa, ref_pa):
    # Run at 1 ms ticks with a fixed pressure; return (ticks charging, ticks discharging).
    c = d = 0
    now = start
    for _ in range(ticks):
        out = ctl.update(now, p_pa, ref_pa)
        if out == CHARGE:
            c += 1
        elif out == DISCHARGE:
            d += 1
        now = ticks_add(now, TICK)
    return c, d


def test_hysteresis_bands_and_switch_off_at_zero():
    ctl = make("hysteresis", config({"band_infl_pa": 2000, "band_defl_pa": 1000}))
    assert ctl.update(0, 20000, 21999) == CLOSED  # inside the inflation band
    assert ctl.update(1, 20000, 22001) == CHARGE
    assert ctl.update(2, 21000, 22001) == CHARGE  # stays on while error > 0
    assert ctl.update(3, 22001, 22001) == CLOSED  # off at zero error
    assert ctl.update(4, 22500, 22001) == CLOSED  # -499 Pa: inside the deflation band
    assert ctl.update(5, 23002, 22001) == DISCHARGE
    assert ctl.update(6, 22100, 22001) == DISCHARGE
    assert ctl.update(7, 22001, 22001) == CLOSED


def test_hysteresis_never_opens_both():
    rng = Lcg(3)
    ctl = make("hysteresis", config({"band_infl_pa": 1380, "band_defl_pa": 620}))
    for t in range(20000):
        out = ctl.update(t * TICK, rng.below(60000), rng.below(60000))
        assert out in (CLOSED, CHARGE, DISCHARGE)


def test_inverse_fires_the_table_on_time_once():
    lut = Lut(synthetic_blob())
    ctl = make("inverse", config(), lut)
    on = lut.on_time_us(20000, 8000)
    assert on > 0
    # The pressure is held still: the controller must not fire again while settling.
    c, d = drive(ctl, 0, ticks_of(on) + lut.settle_us // TICK - 20, 20000, 28000)
    assert (c, d) == (ticks_of(on), 0)
    assert ctl.pulses == 1


def test_inverse_refires_when_settled_and_error_remains():
    lut = Lut(synthetic_blob())
    ctl = make("inverse", config(), lut)
    on = lut.on_time_us(20000, 8000)
    cycle = ticks_of(on) + lut.settle_us // TICK
    drive(ctl, 0, cycle, 20000, 28000)
    assert ctl.timer.state != IDLE and ctl.pulses == 1
    c, _ = drive(ctl, cycle * TICK, 20, 20000, 28000)  # within one 10 ms decision period
    assert c > 0 and ctl.pulses == 2


def test_inverse_stays_closed_inside_the_dead_zone():
    lut = Lut(synthetic_blob())
    ctl = make("inverse", config(), lut)
    zone = lut.resolution_pa(30000, 1)
    assert drive(ctl, 0, 5000, 30000, 30000 + zone - 1) == (0, 0)
    assert ctl.pulses == 0


def test_inverse_deflates_for_negative_error():
    lut = Lut(synthetic_blob())
    ctl = make("inverse", config(), lut)
    on = lut.on_time_us(40000, -12000)
    c, d = drive(ctl, 0, ticks_of(on) + 100, 40000, 28000)
    assert (c, d) == (0, ticks_of(on))


def test_inverse_reaims_on_reference_change():
    lut = Lut(synthetic_blob())
    ctl = make("inverse", config(), lut)
    drive(ctl, 0, 10, 20000, 45000)  # a long charge begins
    assert ctl.timer.valve == CHARGE
    # The reference drops below the pressure: the charge stops at once and a discharge begins.
    assert ctl.update(10 * TICK, 20000, 10000) == DISCHARGE
    # A new reference inside the dead zone closes the valve and waits for the settle.
    assert ctl.update(11 * TICK, 20000, 20000) == CLOSED
    assert ctl.timer.state != IDLE


def test_safety_ceiling_vents_floor_closes():
    lut = Lut(synthetic_blob())
    for name in ("off", "hysteresis", "inverse"):
        ctl = make(name, config({"max_pa": 50000, "min_pa": -2000}), lut)
        assert ctl.update(0, 50001, 60000) == DISCHARGE
        assert ctl.safety.state == OVER
        assert ctl.update(TICK, -2001, 40000) == CLOSED
        assert ctl.safety.state == UNDER


def test_safety_caps_a_held_valve():
    safety = Safety(10 ** 6, -(10 ** 6), 5000)
    outs = [safety.limit(t * TICK, 0, CHARGE) for t in range(8)]
    assert outs == [CHARGE] * 5 + [CLOSED] * 3
    assert safety.state == CAPPED
    assert safety.limit(9 * TICK, 0, CLOSED) == CLOSED
    assert safety.limit(10 * TICK, 0, CHARGE) == CHARGE  # a fresh command opens again


def test_safety_interlock():
    safety = Safety(10 ** 6, -(10 ** 6), 10 ** 6)
    assert safety.limit(0, 0, CHARGE | DISCHARGE) == CLOSED


def test_no_controller_opens_both_under_random_inputs():
    lut = Lut(synthetic_blob())
    rng = Lcg(11)
    for name in ("off", "hysteresis", "inverse"):
        ctl = make(name, config({"max_pa": 60000}), lut)
        now = ticks_add(0, -500000)
        p, ref = 20000, 20000
        for _ in range(6000):
            if rng.below(50) == 0:
                ref = rng.below(70000) - 5000
            p += rng.below(2001) - 1000
            out = ctl.update(now, p, ref)
            assert out in (CLOSED, CHARGE, DISCHARGE)
            now = ticks_add(now, 1 + rng.below(2000))


def test_unknown_names_are_refused():
    assert "unknown controller" in str(raises(ValueError, make, "pid", config()))
    assert "needs a LUT" in str(raises(ValueError, make, "inverse", config()))
    assert "unknown controller setting" in str(raises(ValueError, config, {"gain": 3}))

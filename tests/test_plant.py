"""The built-in plant reproduces the paper's physical facts (Sec. IV-V), each within 25 %.

Every test measures the model through its plug-in interface; none restates a constant.
"""

import random

import pytest

from sim import characterize as ch
from sim.plant import Plant

TOL = 0.25
TABLE_I = {0.35: (1.38, 0.62), 0.6: (7.74, 3.47), 0.9: (14.42, 6.56)}


def within(measured, paper, tol=TOL):
    return abs(measured - paper) <= tol * paper


def test_rise_time_0_9mm():
    rise = ch.rise_time_10_90(Plant(0.9))
    assert within(rise, 0.19), rise


def test_minimum_pulse_0_35mm():
    dp = ch.pulse(Plant(0.35), 0.0, True, 0.020)["dp_kpa"]
    assert within(dp, 1.60), dp


@pytest.mark.parametrize("orifice", sorted(TABLE_I))
def test_table_i_bands(orifice):
    infl, defl = ch.table_i_bands(Plant(orifice))
    assert within(infl, TABLE_I[orifice][0]), infl
    assert within(defl, TABLE_I[orifice][1]), defl


@pytest.mark.parametrize("orifice", sorted(TABLE_I))
def test_relaxation_against_the_pulse(orifice):
    plant = Plant(orifice)
    # 30 ADC counts of a 12-bit SSC015PG read are about 1 kPa: far above what noise could fake.
    assert ch.relaxation(plant, True) > 0.3
    assert ch.relaxation(plant, False) > 0.3


@pytest.mark.parametrize("orifice", sorted(TABLE_I))
def test_dead_zone_extremes_at_the_ends(orifice):
    plant = Plant(orifice)
    pressures = ch.GRID_KPA
    infl = ch.dead_zone_curve(plant, True, pressures=pressures)
    defl = [-d for d in ch.dead_zone_curve(plant, False, pressures=pressures)]
    assert max(infl) == infl[0], infl
    assert max(defl) == defl[-1], defl
    assert all(d > 0 for d in infl) and all(d > 0 for d in defl[1:])


def test_mid_range_small_steps_reachable_at_0_9mm():
    plant = Plant(0.9)
    mid = [p for p in ch.GRID_KPA if 15.0 <= p <= 45.0]
    infl = ch.dead_zone_curve(plant, True, pressures=mid)
    assert min(infl) < 5.0, infl


def test_mass_conservation_holds_60s():
    plant = Plant(0.6, seed=3)
    plant.reset(30.0)
    start = plant.true_kpa
    sensed = [plant.step(1e-3, False, False) for _ in range(60000)]
    assert abs(plant.true_kpa - start) < 1e-6
    # The sensed value only wanders by quantisation and noise (0.7 counts ~ 0.02 kPa rms).
    assert abs(sum(sensed) / len(sensed) - start) < 0.02
    assert max(abs(s - start) for s in sensed) < 0.2


def test_supply_droops_under_flow_and_recovers():
    plant = Plant(0.9)
    plant.reset(0.0)
    drooped = plant.ps
    for _ in range(1000):
        plant.step(1e-3, True, False)
        drooped = min(drooped, plant.ps)
    ch.run_valve(plant, 10.0, False, False)
    assert drooped < plant.supply_set - 0.5e3
    assert abs(plant.ps - plant.supply_set) < 0.2e3


def test_flow_never_runs_uphill():
    rng = random.Random(5)
    plant = Plant(0.9, seed=5)
    plant.reset(20.0)
    cmd = (False, False)
    for _ in range(20000):
        if rng.random() < 0.02:
            cmd = (rng.random() < 0.4, rng.random() < 0.4)
        p_before, ps_before = plant.p, plant.ps
        plant.step(1e-3, *cmd)
        if plant.flow_in > 0:
            assert ps_before > p_before
        if plant.flow_out > 0:
            assert p_before > plant.patm
        assert plant.patm - 1.0 <= plant.p <= plant.ps + 1.0


def test_substep_convergence():
    coarse = ch.pulse(Plant(0.9), 20.0, True, 0.020)["dp_kpa"]
    fine = ch.pulse(Plant(0.9, max_substep_ms=0.1), 20.0, True, 0.020)["dp_kpa"]
    assert abs(coarse - fine) < 0.05 * fine


def test_drift_overrides_act():
    base = ch.pulse(Plant(0.9), 20.0, True, 0.05)["dp_kpa"]
    assert ch.pulse(Plant(0.9, supply_kpa=70.0), 20.0, True, 0.05)["dp_kpa"] < 0.9 * base
    assert ch.pulse(Plant(0.9, orifice_area_scale=0.75), 20.0, True, 0.05)["dp_kpa"] < 0.9 * base
    assert ch.pulse(Plant(0.9, wall_stiffness_scale=1.3), 20.0, True, 0.05)["dp_kpa"] > 1.05 * base


def test_seeded_noise_is_repeatable():
    a, b = Plant(0.6, seed=11), Plant(0.6, seed=11)
    a.reset(10.0), b.reset(10.0)
    assert [a.step(1e-3, True, False) for _ in range(100)] == [b.step(1e-3, True, False) for _ in range(100)]


def test_only_orifices_with_a_file():
    with pytest.raises(ValueError, match="0.35, 0.6, 0.9"):
        Plant(0.7)

"""The built-in plants: the default one keeps the paper's physical facts (Sec. IV-V, each within
25 %) and its closed-loop facts (hysteresis on the test signals, relaxation over within 1 s); the
slow wall keeps the open-loop ones; every zoo member is sane.

Every test measures the model through its plug-in interface; none restates a constant.
"""

import json
import random
import subprocess
import sys

import pytest

from sim import characterize as ch
from sim import plant_report
from sim.plant import Plant, Valve
from sim.plant_zoo import member, member_params, sanity
from sim.plugin import make_plant
from tests.conftest import ROOT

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


@pytest.mark.parametrize("family", ["paper", "slow-wall"])
@pytest.mark.parametrize("orifice", sorted(TABLE_I))
def test_table_i_bands(orifice, family):
    infl, defl = ch.table_i_bands(make_plant(None, f"{family}-{orifice:g}"))
    assert within(infl, TABLE_I[orifice][0]), infl
    assert within(defl, TABLE_I[orifice][1]), defl


def test_slow_wall_keeps_the_open_loop_facts_and_relaxes_for_seconds():
    plant = make_plant(None, "slow-wall-0.9")
    assert within(ch.rise_time_10_90(plant), 0.19)
    assert within(ch.pulse(make_plant(None, "slow-wall-0.35"), 0.0, True, 0.020)["dp_kpa"], 1.60)
    assert ch.relaxation_left(plant, True) > 1.0  # a second after closing, still > 1 kPa from its end


@pytest.mark.parametrize("orifice", sorted(TABLE_I))
def test_default_plant_keeps_the_closed_loop_facts(orifice):
    """Every bound of sim.plant_report on the default plant: the physical facts, hysteresis opening at
    most 1.5x the paper's times on large steps, and the relaxation over 1 s after a pulse."""
    facts = plant_report.measure(f"paper-{orifice:g}")
    assert plant_report.violations(facts) == []
    # and the measures can fail: the slow wall refills on large steps and is still relaxing at 1 s
    slow = plant_report.violations(plant_report.measure(f"slow-wall-{orifice:g}"))
    assert any("relaxation left" in v for v in slow), slow


@pytest.mark.parametrize("orifice", sorted(TABLE_I))
def test_relaxation_against_the_pulse(orifice):
    plant = Plant(orifice)
    # Measured on the true pressure, so no noise can fake it; the paper's Fig. 2 shows it.
    assert ch.relaxation(plant, True) > 0.2
    assert ch.relaxation(plant, False) > 0.2


@pytest.mark.parametrize("orifice", sorted(TABLE_I))
def test_dead_zone_extremes_at_the_ends(orifice):
    plant = Plant(orifice)
    pressures = ch.GRID_KPA
    infl = ch.dead_zone_curve(plant, True, pressures=pressures)
    defl = [-d for d in ch.dead_zone_curve(plant, False, pressures=pressures)]
    assert max(infl) == infl[0], infl
    assert max(defl) == defl[-1], defl
    assert all(d > 0 for d in infl) and all(d > 0 for d in defl[1:])


@pytest.mark.parametrize("orifice", sorted(TABLE_I))
def test_mid_range_small_steps_reachable(orifice):
    """The small-step signal's 2 kPa steps: pulses shorter than 20 ms open the valve partly, and the
    smallest change they make in mid range is well below 2 kPa either way."""
    plant = Plant(orifice)
    assert ch.shortest_change(plant, 30.0, True) < 1.0
    assert ch.shortest_change(plant, 30.0, False) < 1.0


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


def _opened(valve, h=1e-4):
    """Step a valve in h-second steps until it is fully open."""
    valve.reset()
    while valve.advance(h, True) < 1.0:
        pass
    return valve


def _flow_s(valve, commands, h=1e-4):
    # The valve's open-time (s of full opening) over a schedule of (seconds, command).
    return sum(valve.advance(h, cmd) * h for seconds, cmd in commands for _ in range(round(seconds / h)))


def test_a_coil_switched_on_again_while_the_armature_holds_keeps_it_open():
    """Shut for 1 ms inside its 7 ms close delay, the armature never falls: no new pull-in, no lost
    flow. Shut for longer than the close delay and its travel, it must pull in anew."""
    valve = Valve(5e-3, 7e-3, 2e-3)
    blip = _flow_s(_opened(valve), [(10e-3, True), (1e-3, False), (10e-3, True)])
    assert blip == pytest.approx(21e-3, abs=1e-6)
    fell = _flow_s(_opened(valve), [(10e-3, True), (20e-3, False), (10e-3, True)])
    valve.reset()
    pulled_in_anew = _flow_s(valve, [(10e-3, True)])
    closing = _flow_s(_opened(valve), [(10e-3, True), (20e-3, False)])
    assert fell == pytest.approx(closing + pulled_in_anew, abs=1e-6)
    assert pulled_in_anew < 10e-3 - 5e-3 + 1e-6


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


def test_fifty_zoo_members_are_sane_and_repeatable():
    orifices = []
    for n in range(50):
        plant = member(n)
        assert sanity(plant) == [], n
        orifices.append(plant.params["orifice_mm"])
    assert member(7).params == member(7).params
    assert min(orifices) < 0.5 and max(orifices) > 1.0  # the zoo spans the orifice range


def test_the_sanity_check_rejects_an_insane_plant():
    # a supply below the check's 30 kPa start: no charge can raise the pressure
    problems = sanity(member(4, supply_kpa=20.0))
    assert any(p.startswith("charge: 20 ms from 30 kPa") for p in problems), problems


def test_zoo_member_overrides_and_characterize_json():
    assert member(3, supply_kpa=70.0).params["supply_kpa"] == 70.0
    r = subprocess.run([sys.executable, "-m", "sim.characterize", "--plant", "zoo:12", "--json"], cwd=ROOT,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    rep = json.loads(r.stdout)
    assert rep["plant"] == "zoo:12" and rep["params"]["orifice_mm"] == member_params(12)[0]["orifice_mm"]
    assert rep["table_i_kpa"]["inflation"] > 0 and rep["relaxation_left_1s_kpa"]["inflation"] >= 0

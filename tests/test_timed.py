"""Pulses end on the microsecond in the simulator, as a board's one-shot timer ends them."""

import pytest

from host.rig import SimRig
from shared.valves import CHARGE, DISCHARGE
from sim import oracle
from sim.characterize import pressure
from sim.plant import Plant
from sim.timed import TimedValves


def plant_at(kpa, orifice=0.6):
    p = Plant(orifice_mm=orifice, seed=7)
    p.reset(kpa)
    return p


def stepped(plant, steps):
    # The plant driven by hand: (ms, charge, discharge) per step.
    for ms, c, d in steps:
        plant.step(ms * 1e-3, c, d)


def settle(plant, ticks=1500):
    s = None
    for _ in range(ticks):
        s = plant.step(1e-3, False, False)
    return pressure(plant, s)


def test_a_timed_pulse_steps_the_plant_to_its_end_and_the_rest_of_that_tick_closed():
    a, b = plant_at(40.0), plant_at(40.0)
    v = TimedValves()
    v.hw(CHARGE, 3500)
    for _ in range(4):  # a loop holds the valve open until the tick past the deadline
        v.step(a, 1000, CHARGE)
    v.step(a, 1000, CHARGE)  # ... and may not yet have noticed: the timer has closed it
    assert v.valve == 0
    stepped(b, [(1, True, False)] * 3 + [(0.5, True, False), (0.5, False, False), (1, False, False)])
    assert settle(a) == settle(b)


def test_a_valve_the_loop_closes_early_stays_closed_and_the_next_pulse_is_timed_afresh():
    a, b = plant_at(40.0), plant_at(40.0)
    v = TimedValves()
    v.hw(DISCHARGE, 5000)
    v.step(a, 1000, DISCHARGE)
    v.step(a, 1000, DISCHARGE)
    v.step(a, 1000, 0)  # a fault closed it: the timer is cancelled
    assert v.valve == 0
    v.hw(DISCHARGE, 500)
    v.step(a, 1000, DISCHARGE)
    stepped(b, [(1, False, True)] * 2 + [(1, False, False), (0.5, False, True), (0.5, False, False)])
    assert settle(a) == settle(b)


def test_the_rig_measures_a_pulse_between_whole_milliseconds_between_their_changes():
    dp = {}
    for on_us in (3000, 3500, 4000):
        rig = SimRig(0.6)
        rig.start_kpa = 40.0
        s = rig.experiment(CHARGE, on_us)
        dp[on_us] = s.p_after_pa - s.p_before_pa
    assert dp[3000] + 200 < dp[3500] < dp[4000] - 200  # the valve opens steeply here (0.16 -> 0.98 kPa)


def test_the_oracle_times_its_pulse_finer_than_the_tick():
    plant = plant_at(41.0)
    charge, on_us = oracle.best_pulse(plant, 41.5, 41.0)
    assert charge and on_us % 1000 != 0
    ends = [oracle._settled_after(plant, True, t, 1e-3, 4000) for t in (on_us, on_us // 1000 * 1000,
                                                                        (on_us // 1000 + 1) * 1000)]
    # whole ms land 0.32 and 0.44 kPa off; the oracle's 3.406 ms within 0.003 (the valve lets go
    # inside the plant's step)
    assert abs(ends[0] - 41.5) < 0.5 * min(abs(e - 41.5) for e in ends[1:])


@pytest.mark.parametrize("kpa, from_us, reach", [(10.0, 40000, "zoo:4"), (20.0, 6800, "zoo:4"), (41.0, 3000, None)])
def test_a_pulse_changes_the_settled_pressure_continuously_with_its_length(kpa, from_us, reach):
    # The armature's pull-in and release fall inside the plant's steps: 0.1 ms more on-time is
    # 0.1 ms more gas, not nothing until the next whole tick (the close delay used to end on one,
    # and a 40 ms charge at zoo:4 went up in treads of 130 Pa a millisecond, 1.3 dead zones).
    from sim.plugin import make_plant

    plant = make_plant(0.6 if reach is None else None, reach)
    ends = []
    for on_us in range(from_us, from_us + 1600, 100):
        plant.reset(kpa)
        ends.append(oracle._settled_after(plant, True, on_us, 1e-3, 3000))
    steps = [b - a for a, b in zip(ends, ends[1:])]
    assert min(steps) > 0  # every 0.1 ms moves it
    assert max(steps) < 4 * min(steps)  # and by about as much as the next (the valve's opening bends it)

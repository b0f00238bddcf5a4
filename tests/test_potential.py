"""host/potential.py, and the inversion along it (host/invert.py), on a synthetic trajectory."""

import numpy as np

from host import invert, potential
from host.plans import FastPlan
from tests.test_invert import sample
from shared.lut import Lut
from shared.valves import CHARGE, DISCHARGE

DELAY_US = 4000  # the toy valve's dead time: a pulse moves the pressure for on_us less this


def slope_us_per_pa(p):
    """A piston's vent: slow while the piston moves back (a large volume), fast once it sits on
    its stop below 8 kPa, slowest at the knee between: about what S fitted to zoo:0's vents
    says (45 us/Pa at 3 kPa, 100 at 9, 62 at 57)."""
    knee = 45.0 * np.exp(-(((p - 9500.0) / 3500.0) ** 2))  # the slopes fitted to zoo:0's vents
    return 45.0 + 20.0 / (1.0 + np.exp(-(p - 9000.0) / 2000.0)) + knee


NODES = np.arange(0, 70001, 100.0)
S = np.concatenate(([0.0], np.cumsum(slope_us_per_pa(NODES[:-1] + 50) * 100)))


def vent_end(p0, on_us):
    """Where a vent of on_us from p0 settles: the trajectory run for on_us less the delay (the
    floor at 0 Pa)."""
    return float(np.interp(np.interp(p0, NODES, S) - max(0.0, on_us - DELAY_US), S, NODES, left=0.0))


def vent_time(p0, p1):
    return float(np.interp(p0, NODES, S) - np.interp(p1, NODES, S)) + DELAY_US


class TrajectoryRig:
    """A rig whose charge fills towards its supply (an exponential) and whose vent follows S."""

    def __init__(self, supply_pa=100000.0, fill_us=1500000.0):
        self.p, self.supply_pa, self.fill_us = 0.0, supply_pa, fill_us

    def experiment(self, valve, on_us, target_pa=None):
        if target_pa is not None:
            self.p = float(target_pa)
        if valve == CHARGE:
            end = self.p + (self.supply_pa - self.p) * (1.0 - np.exp(-max(0, on_us - DELAY_US) / self.fill_us))
        else:
            end = vent_end(self.p, on_us)
        s = sample(valve, on_us, self.p, end - self.p)
        s.target_pa = target_pa
        self.p = float(s.p_after_pa)
        return s


def calibrate(rig=None):
    plan, rig, samples = FastPlan(900000), rig or TrajectoryRig(), []
    while (req := plan.next_request(samples)) is not None:
        samples.append(rig.experiment(req.valve, req.on_us, req.target_pa))
    return samples


def test_the_potential_fitted_to_long_vents_gives_the_time_between_any_two_pressures():
    samples = calibrate()
    pot = potential.fit(samples, DISCHARGE)
    assert pot is not None
    for p0, p1 in ((50000, 5000), (32000, 5000), (41000, 20000), (14000, 9000)):
        # Up to a constant (the delay, and where S starts): the difference of two such times is exact.
        fitted = pot.duration(p0, p0 - p1, DISCHARGE) - pot.duration(50000, 45000, DISCHARGE)
        true = vent_time(p0, p1) - vent_time(50000, 5000)
        assert abs(fitted - true) < 0.015 * vent_time(p0, p1), (p0, p1, fitted, true)


def test_a_charge_that_ran_into_the_supply_does_not_bend_the_potential():
    # A quick fill (300 ms towards a 100 kPa supply): the plan's longest charge from empty
    # settles near the supply, past TOP_PA, where S cannot tell its time (its end would count
    # as TOP_PA, 0.5 s early).  All others lie on the fill's trajectory, S = -fill ln(supply - p),
    # and S must tell them.
    samples = calibrate(TrajectoryRig(supply_pa=100000.0, fill_us=300000.0))
    assert any(s.p_after_pa >= potential.TOP_PA for s in samples if s.valve == CHARGE)
    pot = potential.fit(samples, CHARGE)
    assert pot is not None

    def fill_time(p0, p1):
        return 300000.0 * np.log((100000.0 - p0) / (100000.0 - p1))

    for p0, p1 in ((5000, 50000), (20000, 45000), (30000, 55000)):
        fitted = pot.duration(p0, p1 - p0, CHARGE) - pot.duration(5000, 10000, CHARGE)
        true = fill_time(p0, p1) - fill_time(5000, 15000)
        assert abs(fitted - true) < 0.005 * fill_time(p0, p1), (p0, p1, fitted, true)


def test_no_potential_where_no_one_trajectory_tells_the_on_times():
    rng = np.random.default_rng(1)
    samples = [sample(DISCHARGE, int(t), p0, -rng.uniform(1000, 0.8 * p0))
               for t in (60000, 120000, 240000, 480000, 960000) for p0 in range(10000, 55001, 5000)]
    assert potential.fit(samples, DISCHARGE) is None
    assert potential.fit(samples[:5], DISCHARGE) is None  # too few to tell


def test_a_vent_across_the_knee_is_timed_along_the_trajectory_not_along_lines(monkeypatch):
    # Between two of the plan's rungs the pressure falls slowly past the knee, then fast: a line
    # between the rungs' ends times 50 -> 5 kPa short, as the table of zoo:0 did (3.23 s, not 3.29).
    samples = calibrate()
    blob, _ = invert.build_blob(samples, 900000, {})
    monkeypatch.setattr(potential, "fit", lambda samples, valve: None)
    lines, _ = invert.build_blob(samples, 900000, {})
    for p0, p1 in ((50000, 5000), (32500, 5000), (45000, 6250)):
        true = vent_time(p0, p1)
        along, straight = (Lut(bytearray(b)).on_time_us(p0, p1 - p0) for b in (blob, lines))
        assert abs(along - true) < 0.005 * true, (p0, p1, along, true)
        assert abs(straight - true) > 2 * abs(along - true), (p0, p1, straight, along, true)

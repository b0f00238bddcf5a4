"""What no controller can beat on a moving reference with a budget of valve openings.

On-off valves hold the pressure between openings and move it at the valve's rate during one.
Followed in n openings, a reference leaves at least the error of a sawtooth: each opening sweeps
the error across a band J, whose mean square is J**2 / 12, and the bands can be sized along the
reference optimally.  The bound is generous to the controller: no valve delay, every band swept
exactly, and where the valve is slower than the reference the error is counted as none.
"""

import numpy as np

from sim.plugin import make_plant


def valve_rates(plant):
    """Pressure rate (kPa/s) with one valve fully open, from rest, at 0-60 kPa in 2.5 kPa steps:
    (pressures, charge rates, discharge rates), from the plant's true pressure."""
    ps = [2.5 * k for k in range(25)]
    rates = {True: [], False: []}
    for p0 in ps:
        for charge in (True, False):
            plant.reset(p0)
            for _ in range(10):  # the valve opens (delay and stroke)
                plant.step(1e-3, charge, not charge)
            a = plant.true_kpa
            for _ in range(10):
                plant.step(1e-3, charge, not charge)
            rates[charge].append(abs(plant.true_kpa - a) / 0.01)
    return ps, rates[True], rates[False]


def nominal_rates(orifice_mm):
    return valve_rates(make_plant(orifice_mm, None, None))


def budget_rmse(signal, openings, rates=None):
    """Least RMSE (kPa) of `signal` followed in `openings` openings.  With rates=None each opening
    is an instant jump and costs travel J; with valve rates v (valve_rates) it is a ramp at v
    against the reference's slope s and covers J v / (v - s), so it costs less where the valve is
    barely faster.  For g = s (instant) or s (1 - s / v): (integral of g^(2/3))^(3/2) /
    (openings sqrt(12 T)).  No openings: the reference about where it starts."""
    t = np.arange(0.0, signal.duration_s, 1e-3)
    ref = np.array([signal(x) for x in t])
    if openings <= 0:
        return float(np.sqrt(np.mean((ref - signal.p0_kpa) ** 2)))
    slope = np.gradient(ref, t)
    g = np.abs(slope)
    if rates is not None:
        ps, up, down = rates
        v = np.where(slope > 0, np.interp(ref, ps, up), np.interp(ref, ps, down))
        g = np.where(g < v, g * (1 - g / v), 0.0)  # where the valve cannot keep up, one opening
    return float(np.trapezoid(g ** (2 / 3), t) ** 1.5 / (openings * (12 * signal.duration_s) ** 0.5))

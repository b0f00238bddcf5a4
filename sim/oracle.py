"""The physical limit for step signals: per step, the single pulse that settles exactly on the
target, found by bisection on a copy of the plant (DESIGN: "Oracle").  Its pulses end on the
microsecond, as a board's timer ends them (sim/timed.py), and the search resolves RES_US."""

import copy

from sim.characterize import pressure
from sim.timed import TimedValves
from shared.valves import CHARGE, DISCHARGE

SETTLE_S = 4.0
RES_US = 10  # finer than any calibrated table's time unit (14 us at 0.6 mm)


def _pulse(plant, valve, on_us, dt_us):
    # Step the plant through a pulse of on_us from a tick's start; the sensed kPa after it.
    valves = TimedValves()
    valves.hw(valve, on_us)
    sensed = None
    while valves.valve:
        sensed = valves.step(plant, dt_us, valve)
    return sensed


def _settled_after(plant, charge, on_us, dt_s, settle_ticks):
    sim = copy.deepcopy(plant)
    sensed = _pulse(sim, CHARGE if charge else DISCHARGE, on_us, int(round(dt_s * 1e6)))
    for _ in range(settle_ticks):
        sensed = sim.step(dt_s, False, False)
    return pressure(sim, sensed)


def best_pulse(plant, target_kpa, now_kpa, dt_s=1e-3, max_us=6000000):
    """(charge?, on_us) of the one pulse whose settled pressure lands nearest the target."""
    charge = target_kpa > now_kpa
    settle = int(SETTLE_S / dt_s)

    def past(on_us):
        return (_settled_after(plant, charge, on_us, dt_s, settle) - target_kpa) * (1 if charge else -1) >= 0

    lo, hi = 0, 1000
    while hi < max_us and not past(hi):
        lo, hi = hi, min(max_us, hi * 2)
    while hi - lo > RES_US:
        mid = (lo + hi) // 2
        lo, hi = (lo, mid) if past(mid) else (mid, hi)
    end_lo = _settled_after(plant, charge, lo, dt_s, settle)
    end_hi = _settled_after(plant, charge, hi, dt_s, settle)
    return charge, (lo if abs(end_lo - target_kpa) <= abs(end_hi - target_kpa) else hi)


def run(plant, signal, dt_s=1e-3, states=None):
    """The oracle's closed loop, in the same record format as sim.loop.run; with a list as states,
    a copy of the plant at each step's start is appended to it."""
    if not signal.is_step:
        raise ValueError("the oracle is defined for step signals only")
    plant.reset(signal.p0_kpa)
    out = {"t": [], "ref": [], "p": [], "sensed": [], "charge": [], "discharge": []}
    n = int(round(signal.duration_s / dt_s))
    dt_us = int(round(dt_s * 1e6))
    starts = {int(round(a / dt_s)): ref for a, _, ref in signal.steps}
    sensed = signal.p0_kpa
    valves = TimedValves()
    for k in range(n):
        if k in starts:
            if states is not None:
                states.append(copy.deepcopy(plant))
            now = pressure(plant, sensed)
            charge, on_us = best_pulse(plant, starts[k], now, dt_s)
            valves = TimedValves()  # a step's pulse replaces any still running
            if on_us:
                valves.hw(CHARGE if charge else DISCHARGE, on_us)
        bits = valves.valve
        sensed = valves.step(plant, dt_us, bits)
        out["t"].append((k + 1) * dt_s)
        out["ref"].append(signal(k * dt_s))
        out["p"].append(pressure(plant, sensed))
        out["sensed"].append(sensed)
        out["charge"].append(bits == CHARGE)
        out["discharge"].append(bits == DISCHARGE)
    return out

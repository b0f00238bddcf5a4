"""The physical limit for step signals: per step, the single pulse that settles exactly on the
target, found by bisection on a copy of the plant (DESIGN: "Oracle")."""

import copy

from sim.characterize import pressure


SETTLE_S = 4.0


def _settled_after(plant, charge, ticks, dt_s, settle_ticks):
    sim = copy.deepcopy(plant)
    sensed = None
    for _ in range(ticks):
        sensed = sim.step(dt_s, charge, not charge)
    for _ in range(settle_ticks):
        sensed = sim.step(dt_s, False, False)
    return pressure(sim, sensed)


def best_pulse(plant, target_kpa, now_kpa, dt_s=1e-3, max_ticks=6000):
    """(charge?, ticks) of the one pulse whose settled pressure lands nearest the target."""
    charge = target_kpa > now_kpa
    settle = int(SETTLE_S / dt_s)
    lo, hi = 0, 1
    while hi < max_ticks and (_settled_after(plant, charge, hi, dt_s, settle) - target_kpa) * (1 if charge else -1) < 0:
        lo, hi = hi, min(max_ticks, hi * 2)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        past = (_settled_after(plant, charge, mid, dt_s, settle) - target_kpa) * (1 if charge else -1) >= 0
        lo, hi = (lo, mid) if past else (mid, hi)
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
    starts = {int(round(a / dt_s)): ref for a, _, ref in signal.steps}
    sensed = signal.p0_kpa
    pulse_left, charge = 0, False
    for k in range(n):
        if k in starts:
            if states is not None:
                states.append(copy.deepcopy(plant))
            now = pressure(plant, sensed)
            charge, pulse_left = best_pulse(plant, starts[k], now, dt_s)
        on = pulse_left > 0
        pulse_left -= 1 if on else 0
        c, d = on and charge, on and not charge
        sensed = plant.step(dt_s, c, d)
        out["t"].append((k + 1) * dt_s)
        out["ref"].append(signal(k * dt_s))
        out["p"].append(pressure(plant, sensed))
        out["sensed"].append(sensed)
        out["charge"].append(c)
        out["discharge"].append(d)
    return out

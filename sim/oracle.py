"""The physical limit for step signals: per step, the single pulse that settles exactly on the
target, found by bisection on a copy of the plant (DESIGN: "Oracle").  step_plans weighs other
ways to take a step (a longer or shorter pulse, or two), for the report that asks what they could
buy."""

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


def step_errors(plant, target_kpa, pulses, step_s, dt_s=1e-3):
    """Squared error (kPa^2 s) over one step, and over its second half (the SS window), of a copy
    of the plant driven by pulses [(start tick, ticks, charge), ...]."""
    sim = copy.deepcopy(plant)
    n = int(round(step_s / dt_s))
    total = ss = 0.0
    for k in range(n):
        c = d = False
        for start, ticks, charge in pulses:
            if start <= k < start + ticks:
                c, d = charge, not charge
        e = (pressure(sim, sim.step(dt_s, c, d)) - target_kpa) ** 2 * dt_s
        total += e
        if 2 * k >= n:
            ss += e
    return total, ss


def step_plans(plant, target_kpa, now_kpa, step_s, scales, fractions, waits_s, dt_s=1e-3):
    """Ways to take one step, each yielded as (first ticks, wait ticks, second ticks, second
    charges?, squared error, SS squared error): first the best single pulse (wait = second = 0);
    then that pulse stretched by each of scales (still one opening); then two openings, the
    first a fraction of the best single pulse and the second, after a wait, the pulse that then
    settles on the target."""
    charge, ticks = best_pulse(plant, target_kpa, now_kpa, dt_s)
    for s in (1.0,) + tuple(scales):
        t = max(1, int(round(ticks * s)))
        yield (t, 0, 0, charge) + step_errors(plant, target_kpa, [(0, t, charge)], step_s, dt_s)
    for f in fractions:
        t1 = int(ticks * f)
        sim = copy.deepcopy(plant)
        for _ in range(t1):
            sim.step(dt_s, charge, not charge)
        for w_s in waits_s:
            wait = int(round(w_s / dt_s))
            at = copy.deepcopy(sim)
            for _ in range(wait):
                at.step(dt_s, False, False)
            c2, t2 = best_pulse(at, target_kpa, now_kpa, dt_s)  # now_kpa: the same valve again
            pulses = [(0, t1, charge), (t1 + wait, t2, c2)]
            yield (t1, wait, t2, c2) + step_errors(plant, target_kpa, pulses, step_s, dt_s)

"""What other ways to take a large step could buy, each carried out perfectly (sim.plus_report's
findings).  Per step, from the oracle's own state at its start: its best single pulse made longer
or shorter (still one opening), or two pulses (step_plans).  Across steps: the choice that lowers
the RMSE most within a count of added openings and an SS bound, found exactly (best_plans)."""

import copy

from sim import oracle
from sim.characterize import pressure
from sim.evaluate import DT_S
from sim.plugin import make_plant
from sim.signals import get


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
    charge, ticks = oracle.best_pulse(plant, target_kpa, now_kpa, dt_s)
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
            c2, t2 = oracle.best_pulse(at, target_kpa, now_kpa, dt_s)  # now_kpa: the same valve again
            pulses = [(0, t1, charge), (t1 + wait, t2, c2)]
            yield (t1, wait, t2, c2) + step_errors(plant, target_kpa, pulses, step_s, dt_s)


SINGLE_SCALES = (0.5, 0.6, 0.7, 0.75, 0.8, 0.85, 0.9, 0.94, 0.96, 0.98, 1.02, 1.04, 1.1, 1.2)  # of the best
SPLIT_FRACTIONS = (0.2, 0.35, 0.5, 0.65, 0.8)  # of the single pulse, for the first of two
SPLIT_WAITS_S = (0.1, 0.25, 0.5, 0.75, 1.0)  # between the two


def plan_changes(orifice):
    """Per large-step step, from the oracle's own state at its start, for each plan of
    step_plans but the single best pulse (the scaled single pulses, then the splits):
    the change in squared error and in SS squared error (kPa^2 s) against that pulse, and the
    openings it adds (0 or 1)."""
    sig = get("large-step")
    states = []
    oracle.run(make_plant(orifice, None, None), sig, DT_S, states)
    changes = []
    for (a, b, ref), plant in zip(sig.steps, states):
        single, *plans = step_plans(plant, ref, plant.true_kpa, b - a, SINGLE_SCALES, SPLIT_FRACTIONS,
                                           SPLIT_WAITS_S, DT_S)
        changes.append([(p[4] - single[4], p[5] - single[5], 1 if p[2] else 0) for p in plans])
    return changes


def _pareto(cands):
    # Those (change in squared error, in SS squared error, ...) that no other beats on both.
    out = []
    for c in sorted(cands, key=lambda c: (c[1], c[0])):
        if not out or c[0] < out[-1][0]:
            out.append(c)
    return out


def _choices(steps, extra):
    """Every choice of plans worth weighing, as (change in squared error, in SS squared error,
    [(step index, plan index), ...]): per count of added openings, only the choices that no other
    beats on both are carried from step to step, so the best under any SS bound is among them."""
    fronts = {0: [(0.0, 0.0, ())]}  # openings added -> choices
    for i, options in enumerate(steps):
        grown = {}
        for used, front in fronts.items():
            for d, e, chosen in front:
                grown.setdefault(used, []).append((d, e, chosen))
                for k, (dd, de, n) in enumerate(options):
                    if used + n <= extra:
                        grown.setdefault(used + n, []).append((d + dd, e + de, chosen + ((i, k),)))
        fronts = {used: _pareto(c) for used, c in grown.items()}
    return [c for f in fronts.values() for c in f]


def spans(signal):
    # the signal's length and its SS window's (each step's second half), s
    return signal.duration_s, sum(b - a for a, b, _ in signal.steps) / 2


def best_plans(steps, rmse, ss_rmse, signal, extra, ss_bound=None):
    """(RMSE, SS RMSE, [(step index, plan index), ...]) of a run if each step took the plan of
    `steps` (plan_changes) chosen for it, or its single best pulse: the choice that lowers the
    RMSE most while the plans add at most `extra` openings and the SS RMSE stays within ss_bound
    (None: whatever it becomes); None if no choice keeps it."""
    span, ss_span = spans(signal)
    sse, ss = rmse ** 2 * span, ss_rmse ** 2 * ss_span
    room = float("inf") if ss_bound is None else ss_bound ** 2 * ss_span - ss + 1e-9
    fits = [c for c in _choices(steps, extra) if c[1] <= room]
    if not fits:
        return None
    d, e, chosen = min(fits, key=lambda c: c[0])
    return ((sse + d) / span) ** 0.5, ((ss + e) / ss_span) ** 0.5, list(chosen)


def least_ss(steps, rmse, ss_rmse, signal, extra, rmse_bound):
    """The least SS RMSE of a choice as best_plans weighs them whose RMSE is within rmse_bound,
    or None if there is none."""
    span, ss_span = spans(signal)
    sse, ss = rmse ** 2 * span, ss_rmse ** 2 * ss_span
    fits = [c[1] for c in _choices(steps, extra) if c[0] <= rmse_bound ** 2 * span - sse + 1e-9]
    return ((ss + min(fits)) / ss_span) ** 0.5 if fits else None


def describe_plans(chosen, signal):
    """'5->41 kPa in two, at 0.35 / 0.75 s; 50->5 kPa at 0.98x; ...': the steps best_plans
    chose, each with its single pulse's scale, or its first pulse as a fraction of the single
    one and the wait before the second."""
    n, m = len(SPLIT_WAITS_S), len(SINGLE_SCALES)
    out = []
    for i, k in chosen:
        before = signal.steps[i - 1][2] if i else signal.p0_kpa
        what = (f"at {SINGLE_SCALES[k]:g}x" if k < m else
                f"in two, at {SPLIT_FRACTIONS[(k - m) // n]:g} / {SPLIT_WAITS_S[(k - m) % n]:g} s")
        out.append(f"{before:g}->{signal.steps[i][2]:g} kPa {what}")
    return "; ".join(out) or "no step"

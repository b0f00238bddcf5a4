"""What other ways to take a large step could buy, each carried out perfectly (sim.plus_report's
findings).  Per step, from the oracle's own state at its start: its best single pulse made longer
or shorter (still one opening), or two pulses (step_plans).  Across steps: the choice that lowers
the RMSE most within a count of added openings and an SS bound, found exactly (best_plans)."""

import copy

from sim import oracle
from sim.characterize import pressure, run_valve
from sim.evaluate import DT_S
from sim.plugin import die, make_plant
from sim.signals import get


def best_ticks(plant, target_kpa, now_kpa, dt_s=1e-3):
    """The oracle's best single pulse in the whole ticks that these plans are made of."""
    charge, on_us = oracle.best_pulse(plant, target_kpa, now_kpa, dt_s)
    return charge, max(1, int(round(on_us / (dt_s * 1e6))))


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
    charge, ticks = best_ticks(plant, target_kpa, now_kpa, dt_s)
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
            c2, t2 = best_ticks(at, target_kpa, now_kpa, dt_s)  # now_kpa: the same valve again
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
    return _root(sse + d, span), _root(ss + e, ss_span), list(chosen)


def _root(sq, span):
    # The plans' changes were measured on the oracle's run; added to a run that already does
    # better than the oracle on some step, a squared error can come out below 0: it is 0.
    return (max(0.0, sq) / span) ** 0.5


def least_ss(steps, rmse, ss_rmse, signal, extra, rmse_bound):
    """The least SS RMSE of a choice as best_plans weighs them whose RMSE is within rmse_bound,
    or None if there is none."""
    span, ss_span = spans(signal)
    sse, ss = rmse ** 2 * span, ss_rmse ** 2 * ss_span
    fits = [c[1] for c in _choices(steps, extra) if c[0] <= rmse_bound ** 2 * span - sse + 1e-9]
    return _root(ss + min(fits), ss_span) if fits else None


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


# Any plan of up to three openings a step, SS error left aside: does the switch goal leave room
# for hysteresis' RMSE at all?  (the plus report's table, and this module's command line)

# Where the descent starts: (pulse as a fraction of the oracle's, wait s, pulse, ...) per opening count
FREE_STARTS = {1: ((1.0,),), 2: ((0.35, 0.4, 0.3), (0.2, 0.8, 0.5)), 3: ((0.3, 0.5, 0.2, 0.9, 0.15),)}


def descend(cost, x, step=64):
    """(cost, x) at a local minimum of cost over integer vectors: coordinate descent, each
    coordinate moved by step while that helps, the step then halved down to 1."""
    fx = cost(x)
    while step >= 1:
        moved = True
        while moved:
            moved = False
            for i in range(len(x)):
                for s in (step, -step):
                    y = x[:i] + [x[i] + s] + x[i + 1:]
                    fy = cost(y)
                    if fy < fx:
                        x, fx, moved = y, fy, True
        step //= 2
    return fx, x


def train(x, charge):
    """Pulses [(start tick, ticks, charge), ...] of x = [pulse, wait, pulse, ...] in ticks."""
    pulses, t = [], 0
    for i in range(0, len(x), 2):
        pulses.append((t, x[i], charge))
        t += x[i] + (x[i + 1] if i + 1 < len(x) else 0)
    return pulses


def free_plan(plant, target_kpa, step_s, charge, ticks, openings, dt_s=1e-3):
    """(squared error over the step, [pulse, wait, pulse, ...] ticks): the plan of `openings`
    pulses with the least squared error that descent finds from FREE_STARTS, SS error ignored."""
    def cost(x):
        if min(x) < 1:
            return float("inf")
        return step_errors(plant, target_kpa, train(x, charge), step_s, dt_s)[0]

    starts = [[max(1, int(round(v * (ticks if i % 2 == 0 else 1 / dt_s)))) for i, v in enumerate(s)]
              for s in FREE_STARTS[openings]]
    return min(descend(cost, x) for x in starts)


def floor_error(plant, target_kpa, step_s, charge, dt_s=1e-3):
    """Squared error over the step with the valve held open until the target is first reached and
    the pressure then held there: the pressure rises no faster than that, so no plan does better."""
    total = 0.0
    for p in run_valve(copy.deepcopy(plant), step_s, charge, not charge, dt_s):
        if (p - target_kpa) * (1 if charge else -1) >= 0:
            break
        total += (p - target_kpa) ** 2 * dt_s
    return total


def _least(options, most_extra):
    """Per count of added openings 0..most_extra, (least total, [option index per step]) over
    steps whose options are [(openings added, squared error), ...], one option a step."""
    best = {0: (0.0, [])}
    for opts in options:
        grown = {}
        for used, (total, chosen) in best.items():
            for k, (n, e) in enumerate(opts):
                if used + n <= most_extra and (used + n not in grown or total + e < grown[used + n][0]):
                    grown[used + n] = (total + e, chosen + [k])
        best = grown
    out, run = [], None
    for used in range(most_extra + 1):  # "at most `used` added": the best of every count up to it
        if used in best and (run is None or best[used][0] < run[0]):
            run = best[used]
        out.append(run)
    return out


def any_plan(plant_steps, most_extra, progress=lambda m: None, dt_s=1e-3):
    """For 0..most_extra added openings, the least squared error (kPa^2 s) over every step of
    plant_steps [(plant at the step's start, target, step s), ...], each step taking its best
    single pulse or a free_plan of two or three openings.  Branch and bound: a step not yet
    searched stands in with its floor_error; of those a best choice picks, the one that might gain
    most is searched next, until the best choices pick searched steps only."""
    options, searched, oracles = [], [], []
    for plant, target, step_s in plant_steps:
        charge, ticks = best_ticks(plant, target, plant.true_kpa, dt_s)
        single = free_plan(plant, target, step_s, charge, ticks, 1, dt_s)[0]
        floor = floor_error(plant, target, step_s, charge, dt_s)
        options.append([(0, single), (1, floor), (2, floor)])
        searched.append(False)
        oracles.append((charge, ticks))
    while True:
        best = _least(options, most_extra)
        open_ = {i for _, chosen in best for i, k in enumerate(chosen) if k and not searched[i]}
        if not open_:
            return [total for total, _ in best]
        i = max(open_, key=lambda i: options[i][0][1] - options[i][1][1])  # the most it might gain
        plant, target, step_s = plant_steps[i]
        progress(f"searching two and three openings for step {i + 1} (to {target:g} kPa)")
        options[i] = [options[i][0]] + [(n - 1, free_plan(plant, target, step_s, *oracles[i], n, dt_s)[0])
                                        for n in (2, 3)]
        searched[i] = True


def least_rmse(orifice, most_extra, progress=lambda m: None):
    """The least large-step RMSE (kPa) any_plan finds on the built-in plant, for each count of
    openings added to the oracle's one a step, 0..most_extra."""
    sig = get("large-step")
    states = []
    oracle.run(make_plant(orifice, None, None), sig, DT_S, states)
    totals = any_plan([(p, ref, b - a) for (a, b, ref), p in zip(sig.steps, states)], most_extra, progress, DT_S)
    return [(t / sig.duration_s) ** 0.5 for t in totals]


def main(argv=None):
    import argparse
    import sys

    ap = argparse.ArgumentParser(prog="python -m sim.step_search", description=(
        "The least large-step RMSE any plan reaches with a given number of valve openings (up to three a step, "
        "each pulse length and wait found by coordinate descent on the plant, SS error ignored)."))
    ap.add_argument("--orifice", type=float, default=0.6, help="built-in plant's orifice, mm (default 0.6)")
    ap.add_argument("--most-extra", type=int, default=6, help="openings beyond one a step to try, at most (default 6)")
    a = ap.parse_args(argv)
    if not 0 <= a.most_extra <= 2 * len(get("large-step").steps):
        ap.error("--most-extra must be between 0 and two a step")
    try:
        make_plant(a.orifice, None, None)
    except ValueError as e:
        die(str(e))
    least = least_rmse(a.orifice, a.most_extra, lambda m: print(m, file=sys.stderr, flush=True))
    n = len(get("large-step").steps)
    print("| openings | least RMSE, kPa |\n|---|---|")
    for k, r in enumerate(least):
        print(f"| {n + k} | {r:.2f} |")


if __name__ == "__main__":
    main()

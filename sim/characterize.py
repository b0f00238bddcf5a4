"""Measure a plant's physical facts the way the paper states them (Sec. IV-V, Table I, Fig. 2).

Everything here drives the plant only through the plug-in interface (``reset``/``step``) and
reads ``true_kpa`` where the plant has it (the sensed value otherwise), so the same report
works for the built-in plant and for any plug-in.

    python -m sim.characterize --orifice 0.9 [--json] [--plot FILE.png]
"""

import argparse
import json

from sim.plugin import add_plant_options, plant_from_args, plant_name

DT_S = 1e-3
TABLE_I_WINDOW_S = 0.020
RANGE_KPA = (0.0, 55.0)
GRID_KPA = (0.0, 2.5, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0, 35.0, 40.0, 45.0, 50.0, 55.0)


def pressure(plant, sensed):
    """The true pressure when the plant exposes it, else the sensed one."""
    return getattr(plant, "true_kpa", sensed)


def run_valve(plant, seconds, charge, discharge, dt_s=DT_S):
    """Hold the valves for ``seconds``; return the pressure after every tick."""
    out = []
    for _ in range(int(round(seconds / dt_s))):
        out.append(pressure(plant, plant.step(dt_s, charge, discharge)))
    return out


def step_response(plant, p0_kpa, charge, seconds, dt_s=DT_S):
    """Open one valve and hold it from a settled p0; the pressure trace (starting at p0)."""
    plant.reset(p0_kpa)
    return [pressure(plant, p0_kpa)] + run_valve(plant, seconds, charge, not charge, dt_s)


def largest_window_change(trace, window_s=TABLE_I_WINDOW_S, lo=RANGE_KPA[0], hi=RANGE_KPA[1], dt_s=DT_S):
    """Largest |change| over any window of ``window_s`` that starts inside [lo, hi] kPa."""
    w = int(round(window_s / dt_s))
    best = 0.0
    for i in range(len(trace) - w):
        if lo <= trace[i] <= hi:
            best = max(best, abs(trace[i + w] - trace[i]))
    return best


def table_i_bands(plant, dt_s=DT_S):
    """Table I: the largest change in 20 ms of open valve over 0-55 kPa, (inflation, deflation).

    As in the paper, taken from step responses: charging from the bottom of the range and
    discharging from its top, with a sliding 20 ms window whose start lies within the range.
    """
    up = step_response(plant, RANGE_KPA[0], True, 1.0, dt_s)
    down = step_response(plant, RANGE_KPA[1], False, 1.0, dt_s)
    return largest_window_change(up, dt_s=dt_s), largest_window_change(down, dt_s=dt_s)


def rise_time_10_90(plant, seconds=3.0, dt_s=DT_S):
    """10-90 % rise of a charging step from 0 kPa, towards the pressure it reaches."""
    trace = step_response(plant, 0.0, True, seconds, dt_s)
    final = trace[-1]
    t10 = next(i for i, p in enumerate(trace) if p >= 0.1 * final)
    t90 = next(i for i, p in enumerate(trace) if p >= 0.9 * final)
    return (t90 - t10) * dt_s


def pulse(plant, p0_kpa, charge, t_on_s, settle_s=4.0, dt_s=DT_S):
    """One timed pulse from a settled p0: pressures at close, at the extreme, and settled."""
    plant.reset(p0_kpa)
    during = run_valve(plant, t_on_s, charge, not charge, dt_s)
    after = run_valve(plant, settle_s, False, False, dt_s)
    at_close = during[-1] if during else p0_kpa
    extreme = max(during + after) if charge else min(during + after)
    return {"p0_kpa": p0_kpa, "at_close_kpa": at_close, "peak_kpa": extreme, "settled_kpa": after[-1],
            "dp_kpa": after[-1] - p0_kpa}


def dead_zone_curve(plant, charge, t_on_s=0.02, pressures=GRID_KPA, settle_s=4.0):
    """Settled change of the shortest calibration pulse at each initial pressure."""
    return [pulse(plant, p, charge, t_on_s, settle_s)["dp_kpa"] for p in pressures]


def relaxation(plant, charge, t_on_s=0.05, p0_kpa=None, settle_s=4.0):
    """How far the pressure moves back from its extreme once a pulse has closed (kPa, positive =
    against the pulse): the extreme, not the command's end, since a valve closes late."""
    p0 = (20.0 if charge else 40.0) if p0_kpa is None else p0_kpa
    r = pulse(plant, p0, charge, t_on_s, settle_s)
    return (r["peak_kpa"] - r["settled_kpa"]) if charge else (r["settled_kpa"] - r["peak_kpa"])


def settled_pulse(plant, p0_kpa, charge, dp_kpa, settle_s=4.0):
    """The on-time (s) of the pulse from p0 whose settled change is dp_kpa (bisection)."""
    lo, hi = 0.0, 0.5
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        moved = pulse(plant, p0_kpa, charge, mid, settle_s)["dp_kpa"]
        if (moved if charge else -moved) < dp_kpa:
            lo = mid
        else:
            hi = mid
    return hi


def relaxation_left(plant, charge=True, p0_kpa=30.0, dp_kpa=5.0, after_s=1.0, settle_s=6.0):
    """How far from where it settles (kPa) the pressure still is ``after_s`` after the valve closed,
    for a pulse from p0 that changes the settled pressure by dp_kpa: the paper holds small steps
    2 s and measures their steady state within them, so this is ~0 on its rig."""
    t_on = settled_pulse(plant, p0_kpa, charge, dp_kpa, settle_s)
    plant.reset(p0_kpa)
    run_valve(plant, t_on, charge, not charge)
    after = run_valve(plant, settle_s, False, False)
    return abs(after[int(round(after_s / DT_S)) - 1] - after[-1])


def shortest_change(plant, p0_kpa=30.0, charge=True, step_s=2.5e-4, settle_s=4.0):
    """The smallest settled change (kPa) any pulse makes from p0: the first on-time on a 0.25 ms
    grid that moves the pressure by more than 0.02 kPa.  Below 20 ms the valve opens partly."""
    t = step_s
    while t < 0.05:
        moved = abs(pulse(plant, p0_kpa, charge, t, settle_s)["dp_kpa"])
        if moved > 0.02:
            return moved
        t += step_s
    return None


def report(plant):
    infl, defl = table_i_bands(plant)
    return {
        "rise_10_90_s": rise_time_10_90(plant),
        "table_i_kpa": {"inflation": infl, "deflation": defl},
        "min_pulse_from_0_kpa": pulse(plant, 0.0, True, 0.02)["dp_kpa"],
        "relaxation_kpa": {"inflation": relaxation(plant, True), "deflation": relaxation(plant, False)},
        "relaxation_left_1s_kpa": {"inflation": relaxation_left(plant, True), "deflation": relaxation_left(plant, False)},
        "shortest_change_30_kpa": {"inflation": shortest_change(plant, 30.0, True),
                                   "deflation": shortest_change(plant, 30.0, False)},
        "dead_zone_kpa": {
            "pressures_kpa": list(GRID_KPA),
            "inflation": dead_zone_curve(plant, True),
            "deflation": dead_zone_curve(plant, False),
        },
    }


def plot_report(rep, path, title):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    dz = rep["dead_zone_kpa"]
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.plot(dz["pressures_kpa"], dz["inflation"], "o-", label="inflation (charge valve)")
    ax.plot(dz["pressures_kpa"], [-d for d in dz["deflation"]], "s-", label="deflation (discharge valve)")
    ax.set_xlabel("initial pressure (kPa)")
    ax.set_ylabel("settled |dP| of a 20 ms pulse (kPa)")
    ax.set_title(f"Dead-zone curve: {title}")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fmt_kpa(v):
    return "none" if v is None else f"{v:.2f} kPa"


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m sim.characterize", description=__doc__.split("\n\n")[0])
    add_plant_options(ap)
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--plot", metavar="FILE.png", help="draw the dead-zone curve")
    args = ap.parse_args(argv)
    plant = plant_from_args(args)
    rep = report(plant)
    name = plant_name(args.orifice, args.plant)
    if args.plot:
        plot_report(rep, args.plot, name)
    if args.json:
        params = getattr(plant, "params", None)
        print(json.dumps(dict(rep, plant=name, **({"params": params} if params else {}))))
        return
    dz = rep["dead_zone_kpa"]
    print(f"plant: {name}")
    print(f"  10-90 % rise from 0 kPa       {rep['rise_10_90_s']:.3f} s")
    print(f"  Table I, 20 ms of open valve  inflation {rep['table_i_kpa']['inflation']:.2f} kPa, "
          f"deflation {rep['table_i_kpa']['deflation']:.2f} kPa")
    print(f"  20 ms pulse from 0 kPa        {rep['min_pulse_from_0_kpa']:.2f} kPa settled")
    print(f"  relaxation after 50 ms        inflation {rep['relaxation_kpa']['inflation']:.2f} kPa, "
          f"deflation {rep['relaxation_kpa']['deflation']:.2f} kPa")
    left, short = rep["relaxation_left_1s_kpa"], rep["shortest_change_30_kpa"]
    print(f"  left 1 s after a 5 kPa pulse  inflation {left['inflation']:.2f} kPa, deflation {left['deflation']:.2f} kPa")
    print(f"  smallest change from 30 kPa   inflation {fmt_kpa(short['inflation'])}, deflation {fmt_kpa(short['deflation'])}")
    print("  dead zone (settled dP of 20 ms), kPa:")
    print("    P_i   " + " ".join(f"{p:6.1f}" for p in dz["pressures_kpa"]))
    print("    infl  " + " ".join(f"{d:6.2f}" for d in dz["inflation"]))
    print("    defl  " + " ".join(f"{d:6.2f}" for d in dz["deflation"]))


if __name__ == "__main__":
    main()

"""results/PLANT.md: each built-in plant's facts beside the paper's, open loop and closed loop.

Open loop (``sim.characterize``): the 10-90 % rise, Table I, the 20 ms pulse from 0 kPa, the
relaxation and how much of it is left 1 s after the valve closes.  Closed loop: hysteresis with
the Table I bands on the three test signals, the one controller the paper specifies fully, so
its Table II rows describe the paper's rig.  ``violations`` lists the bounds a plant breaks; the
default plant keeps them all (tests/test_plant.py checks every orifice).

    python -m sim.plant_report [--out results/PLANT.md]
"""

import argparse
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from shared.hysteresis import TABLE_I_BANDS_PA
from sim import characterize as ch
from sim.plugin import make_plant

ORIFICES = (0.35, 0.6, 0.9)
FAMILIES = ("paper", "slow-wall")
SIGNALS = ("large-step", "small-step", "dynamic")
TABLE_I = {um / 1000: (infl / 1000, defl / 1000) for um, (infl, defl) in TABLE_I_BANDS_PA.items()}  # kPa
# Table II, hysteresis rows: (RMSE, SS RMSE, openings) per orifice and signal.
HYSTERESIS = {
    0.35: {"large-step": (14.77, 0.22, 7), "small-step": (1.58, 0.96, 18), "dynamic": (3.17, 0.70, 358)},
    0.6: {"large-step": (6.14, 0.98, 7), "small-step": (1.36, 1.29, 18), "dynamic": (3.37, 3.41, 211)},
    0.9: {"large-step": (5.73, 4.20, 6), "small-step": (5.22, 5.21, 7), "dynamic": (7.18, 7.16, 103)},
}
TOL = 0.25  # DESIGN: each physical fact within +-25 %
RISE_S, MIN_PULSE_KPA = 0.19, 1.60
LARGE_STEP_OPENINGS = 1.5  # at most this times the paper's hysteresis openings on large steps
LEFT_1S_KPA = 0.2  # relaxation left 1 s after a ~5 kPa pulse closes, mid range


def measure(name):
    """Every fact of one built-in plant (``paper-0.9``, ``slow-wall-0.6``, ...) as a dict."""
    from sim.evaluate import evaluate

    fam, d = name.rsplit("-", 1)
    d = float(d)
    plant = make_plant(None, name)
    infl, defl = ch.table_i_bands(plant)
    facts = {
        "name": name, "family": fam, "orifice": d,
        "rise_s": ch.rise_time_10_90(plant),
        "table_i": (infl, defl),
        "min_pulse_kpa": ch.pulse(plant, 0.0, True, 0.02)["dp_kpa"],
        "left_1s_kpa": max(ch.relaxation_left(plant, True), ch.relaxation_left(plant, False)),
        "relaxation_kpa": (ch.relaxation(plant, True), ch.relaxation(plant, False)),
        "shortest_30_kpa": (ch.shortest_change(plant, 30.0, True), ch.shortest_change(plant, 30.0, False)),
        "dz20_30_kpa": ch.pulse(plant, 30.0, True, 0.02)["dp_kpa"],
    }
    for sig in SIGNALS:
        m, _ = evaluate("hysteresis", sig, d, None if fam == "paper" else name)
        facts[sig] = (m["rmse_kpa"], m["ss_rmse_kpa"], m["switches"])
    return facts


def violations(f):
    """What a plant's facts break of ``BOUNDS`` (an empty list for a plant that keeps them)."""
    out = []
    d = f["orifice"]

    def near(what, got, paper):
        if abs(got - paper) > TOL * paper:
            out.append(f"{what} {got:.3g} is not within 25 % of the paper's {paper}")

    near("Table I inflation", f["table_i"][0], TABLE_I[d][0])
    near("Table I deflation", f["table_i"][1], TABLE_I[d][1])
    if d == 0.9:
        near("10-90 % rise", f["rise_s"], RISE_S)
    if d == 0.35:
        near("20 ms pulse from 0 kPa", f["min_pulse_kpa"], MIN_PULSE_KPA)
    if f["left_1s_kpa"] > LEFT_1S_KPA:
        out.append(f"{f['left_1s_kpa']:.2f} kPa of relaxation left 1 s after the valve closes (at most {LEFT_1S_KPA})")
    limit = LARGE_STEP_OPENINGS * HYSTERESIS[d]["large-step"][2]
    if f["large-step"][2] > limit:
        out.append(f"hysteresis opens {f['large-step'][2]} times on large-step (at most {limit:g})")
    return out


def measure_all(names, workers=2):
    with ProcessPoolExecutor(workers) as pool:
        return list(pool.map(measure, names))


def _cell(got, paper):
    return f"{got[0]:.2f} / {got[1]:.2f} / {got[2]} ({paper[0]} / {paper[1]} / {paper[2]})"


def write(facts, path):
    lines = ["# The simulated plants against the paper", "",
             "Made by `make demo` (`python -m sim.plant_report`). `paper-D` is the default plant, `slow-wall-D` the "
             "first one (its wall relaxes for about 3 s), both `sim/plant.py` with `sim/plants/*.toml`. Paper figures "
             "in brackets; the closed-loop columns are hysteresis with the Table I bands on our reconstructed signals "
             "(`python -m sim.evaluate --controller hysteresis`), RMSE / SS RMSE in kPa / valve openings.", "",
             "## Open loop", "",
             "| plant | Table I inflation, kPa | deflation | 10-90 % rise, s (0.19 at 0.9) | 20 ms from 0 kPa, kPa "
             "(1.60 at 0.35) | 20 ms from 30 kPa | smallest change from 30 kPa, infl / defl | relaxation after 50 ms, "
             "infl / defl | left 1 s after a 5 kPa pulse (<= 0.2) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for f in facts:
        t1, p1 = f["table_i"], TABLE_I[f["orifice"]]
        sc = " / ".join("-" if v is None else f"{v:.2f}" for v in f["shortest_30_kpa"])
        lines.append(f"| {f['name']} | {t1[0]:.2f} ({p1[0]}) | {t1[1]:.2f} ({p1[1]}) | {f['rise_s']:.3f} | "
                     f"{f['min_pulse_kpa']:.2f} | {f['dz20_30_kpa']:.2f} | {sc} | {f['relaxation_kpa'][0]:.2f} / "
                     f"{f['relaxation_kpa'][1]:.2f} | {f['left_1s_kpa']:.2f} |")
    lines += ["", "## Closed loop: hysteresis (the paper's Table II rows)", "",
              "| plant | large-step | small-step | dynamic | bounds kept |", "|---|---|---|---|---|"]
    for f in facts:
        paper = HYSTERESIS[f["orifice"]]
        bad = violations(f)
        lines.append(f"| {f['name']} | " + " | ".join(_cell(f[s], paper[s]) for s in SIGNALS)
                     + f" | {'all' if not bad else '; '.join(bad)} |")
    lines += ["", "The bounds: every physical fact within 25 % of the paper's, hysteresis opening at most "
              f"{LARGE_STEP_OPENINGS:g}x the paper's times on large steps, and at most {LEFT_1S_KPA} kPa of relaxation "
              "left 1 s after a pulse closes. The default plant keeps them all (tests/test_plant.py); the slow wall "
              "breaks the last two, which is why it is a variant. What no plant here reproduces, and why, is in "
              "docs/plants.md.", ""]
    Path(path).write_text("\n".join(lines))
    return lines


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m sim.plant_report", description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="results/PLANT.md")
    a = ap.parse_args(argv)
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    lines = write(measure_all([f"{fam}-{d:g}" for fam in FAMILIES for d in ORIFICES]), a.out)
    print("\n".join(lines))


if __name__ == "__main__":
    main()

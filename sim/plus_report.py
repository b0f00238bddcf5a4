"""inverse-plus against the paper's controllers, its ablation and its drift cases (issue #7).

    python -m sim.plus_report --out results/PLUS.md

Per orifice (0.6, 0.9 mm): every signal with hysteresis, inverse, inverse-plus and (steps) the
oracle; inverse-plus with each refinement switched off in turn; and the drift cases, calibrated
on the nominal plant and run on a drifted one without recalibrating (small-step played 3 times,
SS RMSE after the first 20 pulses), with adaptation on and off.  The goals checked are the
issue's; a miss is reported as a miss.
"""

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from shared.inverse_plus import ALL, OPTION_NAMES
from sim.evaluate import calibrated_lut, evaluate
from sim.signals import get, repeat

ORIFICES = (0.6, 0.9)
SIGNALS = ("large-step", "small-step", "dynamic")
DRIFTS = (("nominal", None), ("supply 70 kPa", {"supply_kpa": 70}), ("30 % stiffer wall", {"wall_stiffness_scale": 1.3}),
          ("orifice clogged 25 %", {"orifice_area_scale": 0.75}))


NO_ADAPT = ALL & ~dict(OPTION_NAMES)["adapt"]
NO_SUPPLY = ALL & ~dict(OPTION_NAMES)["supply"]
NO_ECONOMY = ALL & ~dict(OPTION_NAMES)["economy"]


def _job(job):
    kind, o, sig, ctl, opts, args = job
    blob = calibrated_lut(o, None, None)
    s = repeat(get(sig), 3) if kind == "drift" else sig
    res, _ = evaluate(ctl, s, o, None, args, lut_blob=blob, plus_opts=opts,
                      ss_after_pulses=20 if kind == "drift" else 0)
    return job, res


def all_jobs():
    jobs = []
    for o in ORIFICES:
        for s in SIGNALS:
            for c in ("hysteresis", "inverse", "inverse-plus") + (("oracle",) if s != "dynamic" else ()):
                jobs.append(("main", o, s, c, ALL, None))
            for name, bit in OPTION_NAMES:
                jobs.append(("ablate", o, s, "inverse-plus", ALL & ~bit, None))
        for _, args in DRIFTS:
            for opts in (ALL, NO_ADAPT, NO_SUPPLY):
                jobs.append(("drift", o, "small-step", "inverse-plus", opts, args))
    return jobs


def key(job):
    return job[:5] + (json.dumps(job[5]),)


def run_all(progress):
    jobs = all_jobs()
    for o in ORIFICES:
        calibrated_lut(o, None, None, progress)  # once, before the workers need it
    out = {}
    t0 = time.time()
    with ProcessPoolExecutor(2) as ex:
        for k, (job, res) in enumerate(ex.map(_job, jobs), 1):
            out[key(job)] = res
            progress(f"[{k}/{len(jobs)}] {job[0]} {job[1]} mm {job[2]} {job[3]} opts={job[4]} "
                     f"-> RMSE {res['rmse_kpa']:.2f}, SS {res['ss_rmse_kpa']:.2f}, {res['switches']} switches "
                     f"({time.time() - t0:.0f} s)")
    return out


def jump_bound(openings):
    """RMSE of the dynamic signal followed in `openings` instant jumps, each sized in proportion
    to the cube root of the reference's slope there (the optimum for a sawtooth): for slope s
    over duration T, (integral of |s|^(2/3))^(3/2) / (openings sqrt(12 T))."""
    import numpy as np

    sig = get("dynamic")
    t = np.arange(0.0, sig.duration_s, 1e-3)
    slope = np.abs(np.gradient(np.array([sig(x) for x in t]), t))
    return float(np.trapezoid(slope ** (2 / 3), t) ** 1.5 / (openings * (12 * sig.duration_s) ** 0.5))


def report(out):
    get_ = lambda kind, o, s, c, opts=ALL, args=None: out[key((kind, o, s, c, opts, args))]  # noqa: E731
    lines = ["# inverse-plus (issue #7)", "", "Made by `python -m sim.plus_report --out results/PLUS.md`. Tables are "
             "calibrated in-process (fast plan) on the nominal plant; RMSE and SS RMSE in kPa.", ""]
    checks = []
    for o in ORIFICES:
        lines += [f"## {o} mm", "", "| signal | controller | RMSE | SS RMSE | switches |", "|---|---|---|---|---|"]
        for s in SIGNALS:
            for c in ("hysteresis", "inverse", "inverse-plus", "oracle"):
                if c == "oracle" and s == "dynamic":
                    continue
                r = get_("main", o, s, c)
                lines.append(f"| {s} | {c} | {r['rmse_kpa']:.2f} | {r['ss_rmse_kpa']:.2f} | {r['switches']} |")
            p, inv, hy = get_("main", o, s, "inverse-plus"), get_("main", o, s, "inverse"), get_("main", o, s, "hysteresis")
            checks.append((f"{o} mm {s}: RMSE <= inverse and hysteresis", p["rmse_kpa"],
                           min(inv["rmse_kpa"], hy["rmse_kpa"]), "<="))
            checks.append((f"{o} mm {s}: SS RMSE <= inverse and hysteresis", p["ss_rmse_kpa"],
                           min(inv["ss_rmse_kpa"], hy["ss_rmse_kpa"]), "<="))
            if s == "dynamic":
                checks.append((f"{o} mm dynamic: switches <= 2x hysteresis", p["switches"], 2 * hy["switches"], "<="))
            else:
                orc = get_("main", o, s, "oracle")
                checks.append((f"{o} mm {s}: switches <= 1.2x oracle", p["switches"], 1.2 * orc["switches"], "<="))
                if s == "large-step":
                    checks.append((f"{o} mm large-step: RMSE <= 1.1x oracle", p["rmse_kpa"], 1.1 * orc["rmse_kpa"], "<="))
        lines.append("")
        lines += [f"### Ablation at {o} mm: each refinement off in turn", "",
                  "| switched off | " + " | ".join(f"{s} RMSE / SS / switches" for s in SIGNALS) + " |",
                  "|---|" + "---|" * len(SIGNALS)]
        for label, opts in [("nothing (all on)", ALL)] + [(n, ALL & ~b) for n, b in OPTION_NAMES]:
            kind = "main" if opts == ALL else "ablate"
            cells = []
            for s in SIGNALS:
                r = get_(kind, o, s, "inverse-plus", opts)
                cells.append(f"{r['rmse_kpa']:.2f} / {r['ss_rmse_kpa']:.2f} / {r['switches']}")
            lines.append(f"| {label} | " + " | ".join(cells) + " |")
        lines.append("")
        lines += [f"### Drift at {o} mm (table from the nominal plant; small-step x3, SS RMSE after 20 pulses)", "",
                  "| plant | all on: SS RMSE | adaptation off | supply compensation off | all on / nominal |",
                  "|---|---|---|---|---|"]
        nominal = get_("drift", o, "small-step", "inverse-plus", ALL, None)["ss_rmse_kpa"]
        for label, args in DRIFTS:
            on, off, nos = (get_("drift", o, "small-step", "inverse-plus", x, args)["ss_rmse_kpa"]
                            for x in (ALL, NO_ADAPT, NO_SUPPLY))
            lines.append(f"| {label} | {on:.2f} | {off:.2f} | {nos:.2f} | {on / nominal:.2f} |")
            if args:
                checks.append((f"{o} mm {label}: SS within 10 % of nominal (or < 1 kPa)", on,
                               max(1.1 * nominal, 1.0), "<="))
        lines.append("")
    lines += ["## The issue's goals, checked", "", "| goal | inverse-plus | bound | holds |", "|---|---|---|---|"]
    for name, v, bound, _ in checks:
        lines.append(f"| {name} | {v:.2f} | {bound:.2f} | {'yes' if v <= bound + 1e-9 else 'no'} |")
    dyn = {o: {c: get_("main", o, "dynamic", c) for c in ("hysteresis", "inverse", "inverse-plus")} for o in ORIFICES}
    figures = {f"{k}{tag}": v for o, tag in ((0.6, "6"), (0.9, "9")) for k, v in (
        ("inv", dyn[o]["inverse"]["rmse_kpa"]), ("n_inv", dyn[o]["inverse"]["switches"]),
        ("p", dyn[o]["inverse-plus"]["rmse_kpa"]), ("n_p", dyn[o]["inverse-plus"]["switches"]),
        ("bound", 2 * dyn[o]["hysteresis"]["switches"]),
        ("e", get_("ablate", o, "dynamic", "inverse-plus", NO_ECONOMY)["rmse_kpa"]),
        ("n_e", get_("ablate", o, "dynamic", "inverse-plus", NO_ECONOMY)["switches"]))}
    figures["zig9"] = 4950 / (figures["bound9"] * 12 ** 0.5)
    for tag in ("6", "9"):
        figures["opt" + tag] = jump_bound(figures["bound" + tag])
    figures["gap6"] = 100 * (1 - figures["inv6"] / figures["opt6"])
    return lines + ["", FINDINGS.format(**figures)]


FINDINGS = """## What the figures say: why the misses miss, and what each refinement does

- **Large steps: RMSE below hysteresis with at most 1.2x the oracle's switches.** On this plant
  the two goals conflict. To settle 45 kPa higher the wall must take in more air than the
  unexpanded actuator holds even at the supply pressure, so any pulse that lands there in one
  opening keeps the valve open while the wall expands, and the pressure runs up towards the
  supply first (overshoot 46 kPa at 0.6 mm, 55 kPa at 0.9 mm: the oracle's own figures). Hysteresis
  has lower RMSE because it closes at the first crossing and feeds the wall in many openings (55 at
  0.6 mm). inverse-plus keeps the one-pulse-per-step economy and lands where the oracle does
  (RMSE within 1.1x the oracle, SS RMSE like the oracle); beating hysteresis' RMSE there takes
  hysteresis' switch count.
- **Dynamic: RMSE below inverse with at most 2x hysteresis' switches.** The chirp moves the
  reference 4950 kPa in all (55 cycles of +-22.5 kPa). A 0.9 mm valve fills at up to 720 kPa/s
  against the chirp's 141 kPa/s peak, so each opening moves the pressure in a jump. A pressure
  that zigzags around the reference in N equal jumps has RMSE = 4950 / (N sqrt 12): {zig9:.2f} kPa
  at the goal's {bound9} openings; even jumps sized optimally along the chirp (in proportion to the
  cube root of its slope) leave {opt9:.2f} kPa at {bound9}, above inverse's {inv9:.2f}. On an earlier
  table a lead/dwell grid (lead 35-70 ms, dwell 60-120 ms) lay on RMSE x openings = 1420-1560 kPa,
  near the equal-jump curve, so at 0.9 mm the two goals exclude each other; inverse-plus takes the
  RMSE goal ({p9:.2f} with {n_p9} openings, inverse {n_inv9}). At 0.6 mm the optimal-jump bound is
  {opt6:.2f} kPa at the goal's {bound6} openings. inverse-plus gets below it ({p6:.2f} kPa with
  {n_p6}) because the low end of each fast fall is valve-limited, with the discharge valve open
  throughout; matching inverse's {inv6:.2f} would need {gap6:.0f} % below the bound. Nothing tried
  got there; scaled to {bound6} openings (RMSE x openings held), each variant lay at 1.44-1.50 kPa:
  lead/dwell grids (lead 20-65 ms, dwell 30-80 ms), a dwell that shrinks with the reference
  slope, a 5 ms decision period, aiming past the reference by a quarter of the table's
  resolution so that the zigzag centres on it (1.40 kPa with 820 openings), holding a valve open
  while it barely keeps up, and skipping the dwell then. The ablation rows show the trade:
  without ECONOMY (no dwell, so each pulse aims only 15 ms ahead) the RMSE is {e6:.2f} / {e9:.2f} kPa
  at 0.6 / 0.9 mm, below inverse's, with {n_e6} / {n_e9} openings, fewer than inverse's and about
  twice inverse-plus'. Where accuracy matters more than valve life, switch ECONOMY off.
- **A step just inside the dead zone.** On the stiffer wall at 0.9 mm each step lands a little
  high, so the next 5 kPa step up at 45-55 kPa asks for 4.4-4.6 kPa, just under the charge dead
  zone there (the shortest pulse makes 4.7-5.1 kPa). Left alone, those errors put the drift case
  over its bound (figures in this bullet were measured on an earlier table, when the rule was
  added: 3.13 kPa SS RMSE against 2.80). With ECONOMY a step whose error is within an eighth of
  the dead zone fires the shortest pulse, which lands within that eighth; errors further inside
  still open nothing. Firing from three quarters of the dead zone instead lowered the 0.6 mm
  small-step SS RMSE (0.61 kPa) but raised its RMSE above inverse's (2.68 against 2.64): each
  2 kPa step at 10-12 kPa then fires, and so does the step back. Adaptation does not learn from
  changes within twice the dead zone, so it cannot move this decision.
- **Adaptation** learns from every clean pulse. A wall relaxes for seconds and the next step
  usually comes first, so a pulse's settled end is extrapolated 1 s after it (Aitken's
  delta-squared over three block means 0.2 s apart, within 0.1 kPa of the end on this plant) when
  it has not settled by then: about one observation per 2 s step. The drift tables show it
  bringing the stiffer wall at 0.6 mm back to the nominal SS RMSE (adaptation off stays over the
  10 % bound); elsewhere the nominal table is already as good as these signals allow, and
  adaptation keeps it there. Pulses whose change is within twice the dead zone do not adapt: their
  change is the valve's opening, and learning from it moved every longer cell of the row.
- **Supply compensation** lands single charges closer on a weak supply (tests/test_plus_plant.py:
  at 70 kPa, 6-8 kPa charges from 30, 40 and 45 kPa land 1.6, 2.3, 2.6 kPa off without it and
  0.4, 1.0, 0.1 kPa with it); in the small-step drift runs it is worth little either way (its
  column), since there the SS RMSE is set by the steps below the dead zone and by relaxation.
- **Residual correction** looks once per pulse, as soon as its end is known (extrapolated or
  settled), and aims from that end rather than from the reading still on its way; on these runs
  the remaining errors are then inside the table's resolution, where it correctly does nothing.
  At rest it still follows a reference that creeps too slowly to be a step and tops up a leak
  (tests/core/test_plus.py); looking again and again instead chased the relaxation's tail with
  pulses whose own relaxation outlasted the step.
"""


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m sim.plus_report", description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="results/PLUS.md")
    a = ap.parse_args(argv)
    out = run_all(lambda m: print(m, file=sys.stderr, flush=True))
    text = "\n".join(report(out))
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(text)
    print(text)


if __name__ == "__main__":
    main()

"""Score the controllers across both zoos: plants (``zoo:N`` and the built-in ones) and references.

    python -m sim.zoo --plants 20 --signals 2 [--controllers hysteresis,inverse,...] [--json] [--plot FILE.png]
    python -m sim.zoo --plants 10 --first-plant 20 --builtin '' --signals 2 --first-signal 3 --no-paper-signals
                                                   (members and references nobody tuned on: held out)

Every plant gets its own fast-plan table (``sim.evaluate.calibrated_lut``, cached in
results/cache), and every controller runs on every (plant, reference). The references are the
paper's three signals and ``--signals`` seeds of each zoo kind (``zoo:steps:S``, ``zoo:grasp:S``,
``zoo:creep:S``, ``zoo:chirp:S``). For each controller it reports, as median, 90th percentile and
worst over the pairs: the RMSE over the oracle's (where the oracle is defined: step references
whose every hold lasts at least ``ORACLE_MIN_HOLD_S``), over inverse's, and over the better of
inverse's and hysteresis'; and the valve openings over the oracle's. Each run's metrics are cached,
keyed by its names and the code and plant files it comes from (``code``).

A pair's figures move with the sensor's noise, which moves the calibration's chain, the table and
the loop: across three noise seeds, inverse-plus on zoo:10 with zoo:chirp:1 gave 0.085 to 0.338 kPa.
``--noise-seeds K`` runs every plant on K seeds, each calibrated anew, and judges each pair by
the medians over them.
"""

import argparse
import functools
import hashlib
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from host.plans import SHORT_MOVE_PA
from sim.bounds import budget_rmse, valve_rates
from sim.cache import cached, plant_files, reach
from sim.evaluate import CALIBRATION_ROOTS, TABLE_CONTROLLERS
from sim.plugin import PlantSpecError, die, make_plant
from sim.signals import get as get_signal

BUILTIN_PLANTS = ("paper-0.35", "paper-0.6", "paper-0.9", "slow-wall-0.6", "slow-wall-0.9")
PAPER_SIGNALS = ("large-step", "small-step", "dynamic")
KINDS = ("steps", "grasp", "creep", "chirp")
CONTROLLERS = ("hysteresis", "inverse", "inverse-plus", "oracle")
ORACLE_MIN_HOLD_S = 0.5  # one pulse a step is the limit only where a step has time to settle
# What a run's metrics come from: every module the loop that runs it (sim/evaluate.py) reaches by
# import, but not the modules only another controller runs (a change to inverse-plus re-runs
# inverse-plus alone), and the plant's files and the data a controller reads.  The two modules
# that pick a controller by its name (shared/controllers.py, sim/evaluate.py) import them all; no
# other module a run reaches may import one (tests/test_zoo.py).  The calibration reaches a run
# only through its table: a run on one is keyed by the table's digest, not by the sweep's code
# (a change to the plan re-runs only the pairs whose tables it changed).
RUNS_ONLY = {"hysteresis": ("shared/hysteresis.py",), "inverse-plus": ("shared/inverse_plus.py",),
             "oracle": ("sim/oracle.py",), "pid-pwm": ("sim/pidpwm.py", "sim/tune.py")}
DATA = {"pid-pwm": ("sim/tuning.json",)}


@functools.lru_cache(maxsize=None)
def code(controller):
    """The files a run of controller is keyed by (see RUNS_ONLY)."""
    skip = {f for c, files in RUNS_ONLY.items() if c != controller for f in files} | set(CALIBRATION_ROOTS)
    return tuple(sorted(reach("sim/evaluate.py", skip) | set(plant_files()))) + DATA.get(controller, ())


def plant_list(n, builtin=BUILTIN_PLANTS, first=0):
    return list(builtin) + [f"zoo:{k}" for k in range(first, first + n)]


def signal_list(m, first=1, paper=True):
    return list(PAPER_SIGNALS if paper else ()) + [f"zoo:{kind}:{s}" for kind in KINDS for s in range(first, first + m)]


def oracle_defined(signal_name):
    sig = get_signal(signal_name)
    return sig.is_step and min(b - a for a, b, _ in sig.steps) >= ORACLE_MIN_HOLD_S


NOISE_SEED0 = 1000  # --noise-seeds: the plant's own sensor-noise seed, then 1001, 1002, ...
METRICS = ("rmse_kpa", "ss_rmse_kpa", "switches")


def noise_args(k):
    """The plant arguments of noise variant k: 0 is the plant as it is."""
    return None if k == 0 else {"seed": NOISE_SEED0 + k}


def _calibrate(variant):
    from sim.evaluate import calibrated_lut

    plant, k = variant
    calibrated_lut(None, plant, noise_args(k))
    return variant


def run_key(plant, signal, controller, args):
    """A run's cache key besides its files (code): its names, and the digest of its table."""
    key = [plant, signal, controller] + ([args] if args else [])
    if controller in TABLE_CONTROLLERS:
        from sim.evaluate import calibrated_lut

        key.append(hashlib.sha1(calibrated_lut(None, plant, args)).hexdigest())
    return key


def _run(job):
    plant, signal, controller, k = job
    args = noise_args(k)

    def compute():
        from sim.evaluate import evaluate

        res, _ = evaluate(controller, signal, None, plant, args)
        return json.dumps({m: res[m] for m in METRICS}).encode()

    return job, json.loads(cached("zoo-run", "json", code(controller), run_key(plant, signal, controller, args),
                                  compute))


def _median(runs):
    # A pair's figures over its noise variants: each metric's median (for 1, that run's own).
    out = {m: float(np.median([r[m] for r in runs])) for m in METRICS}
    if len(runs) > 1:
        out["rmse_by_noise_kpa"] = [r["rmse_kpa"] for r in runs]
    return out


def run_all(plants, sigs, controllers, workers=2, progress=print, noise_seeds=1):
    """{(plant, signal, controller): metrics} for every pair the controllers are defined on.

    With noise_seeds K > 1 every plant also runs on K - 1 more sensor-noise seeds, each with its
    own calibration (the whole of a user's path: the noise moves a calibration's chain, its table
    and every closed loop), and a pair's metrics are the medians over the K."""
    variants = [(p, k) for p in plants for k in range(noise_seeds)]
    jobs = [(p, s, c, k) for p, k in variants for s in sigs for c in controllers
            if c != "oracle" or oracle_defined(s)]
    by = {}
    with ProcessPoolExecutor(workers) as pool:
        for n, (plant, k) in enumerate(pool.map(_calibrate, variants), 1):
            progress(f"[calibrate {n}/{len(variants)}] {plant}{f' noise {k}' if k else ''}: table ready")
        for n, (job, res) in enumerate(pool.map(_run, jobs), 1):
            by.setdefault(job[:3], []).append(res)
            if n % 25 == 0 or n == len(jobs):
                progress(f"[run {n}/{len(jobs)}] {job[0]} {job[1]} {job[2]}: RMSE {res['rmse_kpa']:.2f} kPa")
    return {j: _median(runs) for j, runs in by.items()}


def _stats(values):
    v = np.asarray([x for x in values if np.isfinite(x)], float)
    if not len(v):
        return None
    return {"median": float(np.median(v)), "p90": float(np.percentile(v, 90)), "worst": float(v.max()), "n": len(v)}


def ratios(results, controllers):
    """Per controller, the lists of per-pair ratios the report summarises."""
    pairs = sorted({(p, s) for p, s, _ in results})
    out = {}
    for c in controllers:
        r = {"rmse/oracle": [], "rmse/inverse": [], "rmse/best(inverse,hysteresis)": [], "openings/oracle": []}
        for p, s in pairs:
            me = results.get((p, s, c))
            if me is None:
                continue
            ora, inv, hyst = (results.get((p, s, k)) for k in ("oracle", "inverse", "hysteresis"))
            if ora:
                r["rmse/oracle"].append(me["rmse_kpa"] / ora["rmse_kpa"])
                r["openings/oracle"].append(me["switches"] / max(1, ora["switches"]))
            if inv:
                r["rmse/inverse"].append(me["rmse_kpa"] / inv["rmse_kpa"])
            if inv and hyst:
                r["rmse/best(inverse,hysteresis)"].append(me["rmse_kpa"] / min(inv["rmse_kpa"], hyst["rmse_kpa"]))
        out[c] = r
    return out


def summarise(results, controllers):
    return {c: {k: _stats(v) for k, v in r.items()} for c, r in ratios(results, controllers).items()}


def table(summary):
    lines = ["| controller | RMSE / oracle | RMSE / inverse | RMSE / best of inverse and hysteresis | openings / oracle |",
             "|---|---|---|---|---|"]

    def cell(s):
        return "-" if s is None else f"{s['median']:.2f} / {s['p90']:.2f} / {s['worst']:.2f} (n={s['n']})"

    for c, s in summary.items():
        lines.append(f"| {c} | {cell(s['rmse/oracle'])} | {cell(s['rmse/inverse'])} | "
                     f"{cell(s['rmse/best(inverse,hysteresis)'])} | {cell(s['openings/oracle'])} |")
    lines.append("")
    lines.append("Each cell: median / 90th percentile / worst over the (plant, reference) pairs, and how many.")
    return lines


def _kind(signal):
    """"step" (the oracle's references), "chirp" (continuous ones), or the zoo kind / paper name."""
    if signal == "large-step" or signal.startswith("zoo:steps:"):
        return "step"
    if signal == "dynamic" or signal.startswith("zoo:chirp:"):
        return "chirp"
    return signal.split(":")[1] if signal.startswith("zoo:") else signal


def goals(results, c="inverse-plus"):
    """The goals of the zoo issue for controller c: (goal, figure, holds, where it fails)."""
    pairs = sorted({(p, s) for p, s, _ in results})

    def get(p, s, k):
        return results.get((p, s, k))

    rows = []
    best, over_inv = [], []
    for p, s in pairs:
        me, inv, hyst = get(p, s, c), get(p, s, "inverse"), get(p, s, "hysteresis")
        if me and inv and hyst:
            m, i, h = me["rmse_kpa"], inv["rmse_kpa"], hyst["rmse_kpa"]
            best.append((m <= min(i, h) * 1.0001, p, s, m / i))
            over_inv.append((m / i, p, s))
    if best:
        share = sum(b[0] for b in best) / len(best)
        rows.append((f"{c} RMSE <= min(inverse, hysteresis) on >= 90 % of pairs", f"{100 * share:.0f} %",
                     share >= 0.9, [f"{p} {s}" for b, p, s, _ in best if not b]))
        # What the pairs it loses have in common: at or below inverse, so hysteresis alone is lower
        # (its sag below a hold starts a release nearer: docs/controllers.md), or a hair above
        # inverse (steps at the one-pulse limit, creeps within a table's resolution).
        lost = sorted((r, p, s) for b, p, s, r in best if not b)
        hyst_only = sum(1 for r, _, _ in lost if r <= 1.0001)
        hair = sum(1 for r, _, _ in lost if 1.0001 < r <= 1.01)
        rows.append((f"where {c} is above min(inverse, hysteresis): at or below inverse (hysteresis lower) / "
                     "within 1 % above inverse / further above it",
                     f"{hyst_only} / {hair} / {len(lost) - hyst_only - hair}", None,
                     [f"{p} {s} {r:.2f}x" for r, p, s in reversed(lost) if r > 1.01]))
        worst = max(over_inv)
        rows.append((f"{c} RMSE never above 1.1x inverse's", f"worst {worst[0]:.2f} ({worst[1]} {worst[2]})",
                     worst[0] <= 1.1, [f"{p} {s}" for r, p, s in over_inv if r > 1.1]))
    steps = [(get(p, s, c), get(p, s, "oracle"), p, s) for p, s in pairs if _kind(s) in ("step", "small-step")]
    steps = [x for x in steps if x[0] and x[1]]
    if steps:
        r = [(m["rmse_kpa"] / o["rmse_kpa"], p, s) for m, o, p, s in steps]
        med = float(np.median([x for x, _, _ in r]))
        worst = max(r)
        opens = float(np.median([m["switches"] / max(1, o["switches"]) for m, o, _, _ in steps]))
        rows.append((f"step references: {c} RMSE <= 1.15x the oracle's in the median", f"{med:.2f}", med <= 1.15, []))
        rows.append((f"step references: {c} RMSE <= 1.5x the oracle's in the worst case",
                     f"{worst[0]:.2f} ({worst[1]} {worst[2]})", worst[0] <= 1.5,
                     [f"{p} {s}" for x, p, s in r if x > 1.5]))
        rows.append((f"step references: {c} openings <= 1.2x the oracle's in the median", f"{opens:.2f}",
                     opens <= 1.2, []))
    small = [(get(p, "small-step", c), get(p, "small-step", "oracle"), p) for p in sorted({p for p, _ in pairs})]
    small = [x for x in small if x[0] and x[1]]
    if small:
        r = [(m["ss_rmse_kpa"] / o["ss_rmse_kpa"], o["ss_rmse_kpa"], p) for m, o, p in small]
        med = float(np.median([x for x, _, _ in r]))
        rows.append((f"small steps: {c} SS RMSE <= 2x the oracle's in the median", f"{med:.2f}", med <= 2.0,
                     [f"{p} (oracle {o:.4f} kPa)" for x, o, p in sorted(r, key=lambda x: x[1]) if x > 2.0]))
        # The oracle knows the plant and lands within pascals where nothing relaxes through the
        # SS window; a table leaves errors within half its smallest change, whose floor is the
        # plan's smallest move.  Judged where the oracle's own figure is above what that leaves.
        floor = SHORT_MOVE_PA / 1000 / 12 ** 0.5
        above = [x for x, o, _ in r if o >= floor]
        rows.append((f"small steps where the oracle's SS RMSE is at least {floor:.3f} kPa (a table's smallest move, "
                     f"{SHORT_MOVE_PA / 1000:.1f} kPa, over sqrt 12): {c} / oracle, median, on how many plants",
                     f"{np.median(above):.2f} on {len(above)} of {len(r)}" if above else f"none of {len(r)}",
                     None, []))
    chirps = [(get(p, s, c), get(p, s, "inverse"), get(p, s, "hysteresis"), p, s)
              for p, s in pairs if _kind(s) == "chirp"]
    chirps = [x for x in chirps if all(x[:3])]
    if chirps:
        fail = [f"{p} {s}" for m, i, h, p, s in chirps
                if m["rmse_kpa"] > min(i["rmse_kpa"], h["rmse_kpa"]) * 1.0001 or m["switches"] > 2 * h["switches"]]
        rows.append((f"chirps: {c} RMSE <= min(inverse, hysteresis) with openings <= 2x hysteresis'",
                     f"{len(chirps) - len(fail)} of {len(chirps)}", not fail, fail))
        reach = in_reach([(p, s, min(i["rmse_kpa"], h["rmse_kpa"]), 2 * h["switches"]) for _, i, h, p, s in chirps])
        rows.append(("chirps: within reach of any controller at 2x hysteresis' openings (sim/bounds.py); "
                     f"where {c} misses", f"{sum(reach.values())} of {len(chirps)}", None,
                     [f"{p} {s}" for p, s in sorted(reach) if reach[(p, s)] and f"{p} {s}" in fail]))
    return rows


def in_reach(chirps):
    """Per (plant, signal, RMSE to reach, openings allowed): whether the least RMSE of any
    controller within those openings, at the plant's valve rates, is at or below it."""
    rates = {}
    out = {}
    for p, s, goal, openings in chirps:
        if p not in rates:
            rates[p] = valve_rates(make_plant(None, p))
        out[(p, s)] = budget_rmse(get_signal(s), openings, rates[p]) <= goal
    return out


def report(results, controllers):
    """The summary table, then the goals for inverse-plus with the pairs where each fails."""
    lines = table(summarise(results, controllers))
    if "inverse-plus" in controllers:
        lines += ["", "| goal (inverse-plus) | figure | holds | pairs where it fails |", "|---|---|---|---|"]
        for goal, fig, ok, fails in goals(results):
            shown = ", ".join(fails[:8]) + (f" and {len(fails) - 8} more" if len(fails) > 8 else "")
            lines.append(f"| {goal} | {fig} | {'-' if ok is None else 'yes' if ok else 'no'} | {shown} |")
    return lines


def plot(results, controllers, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    r = ratios(results, controllers)
    keys = ("rmse/oracle", "rmse/best(inverse,hysteresis)", "openings/oracle")
    fig, axes = plt.subplots(1, len(keys), figsize=(5 * len(keys), 4))
    for ax, key in zip(axes, keys):
        data = [r[c][key] or [float("nan")] for c in controllers]
        ax.boxplot(data, whis=(0, 100))
        ax.set_xticks(range(1, len(controllers) + 1), controllers, rotation=20, fontsize=8)
        ax.axhline(1.0, color="k", lw=0.6, ls="--")
        ax.set_yscale("log")
        ax.set_title(key, fontsize=10)
        ax.grid(alpha=0.3)
    fig.suptitle("Across the plant and reference zoos (whiskers: best and worst)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m sim.zoo", description=__doc__.split("\n\n")[0])
    ap.add_argument("--plants", type=int, default=20, help="zoo members zoo:0 .. zoo:N-1, besides the built-in plants")
    ap.add_argument("--builtin", default=",".join(BUILTIN_PLANTS), help="built-in plants besides the zoo's "
                    "(comma-separated; '' for none)")
    ap.add_argument("--first-plant", type=int, default=0, help="the first zoo member (N for zoo:N ..): members "
                    "the controllers were never changed on")
    ap.add_argument("--signals", type=int, default=2, help="seeds of each zoo reference kind, besides the paper's")
    ap.add_argument("--first-signal", type=int, default=1, help="the first seed of each zoo reference kind")
    ap.add_argument("--paper-signals", action=argparse.BooleanOptionalAction, default=True,
                    help="the paper's three signals too")
    ap.add_argument("--controllers", default=",".join(CONTROLLERS),
                    help=f"comma-separated, of {', '.join(CONTROLLERS)} and pid-pwm")
    ap.add_argument("--noise-seeds", type=int, default=1, help="run every plant on this many sensor-noise seeds, "
                    "each calibrated anew, and judge each pair by its medians (1: the plant's own seed only)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", action="store_true", help="print one JSON object: the summary and every run")
    ap.add_argument("--plot", metavar="FILE.png", help="draw the ratios' distributions")
    a = ap.parse_args(argv)
    controllers = [c.strip() for c in a.controllers.split(",") if c.strip()]
    bad = [c for c in controllers if c not in CONTROLLERS + ("pid-pwm",)]
    if bad or min(a.plants, a.signals, a.first_plant, a.first_signal) < 0 or a.noise_seeds < 1:
        die(f"--controllers {bad[0]!r}: unknown" if bad else
            "--plants, --signals, --first-plant and --first-signal must be >= 0, --noise-seeds >= 1")
    log = lambda m: print(m, file=sys.stderr, flush=True)  # stdout is the report (or the JSON) alone
    try:
        builtin = [b.strip() for b in a.builtin.split(",") if b.strip()]
        for b in builtin:
            make_plant(None, b)  # an unknown name fails here, in one line
        results = run_all(plant_list(a.plants, builtin, a.first_plant),
                          signal_list(a.signals, a.first_signal, a.paper_signals), controllers, a.workers, log,
                          a.noise_seeds)
    except PlantSpecError as e:
        die(str(e))
    summary = summarise(results, controllers)
    if a.plot:
        plot(results, controllers, a.plot)
    if a.json:
        print(json.dumps({"summary": summary, "runs": [{"plant": p, "signal": s, "controller": c, **m}
                                                       for (p, s, c), m in sorted(results.items())]}))
    else:
        print("\n".join(report(results, controllers)))


if __name__ == "__main__":
    main()

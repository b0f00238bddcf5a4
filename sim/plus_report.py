"""inverse-plus against the paper's controllers, its ablation and its drift cases (issue #7).

    python -m sim.plus_report --out results/PLUS.md [--seeds 2,3]

Per orifice (0.6, 0.9 mm): every signal with hysteresis, inverse, inverse-plus and (steps) the
oracle; inverse-plus with each refinement switched off in turn; and the drift cases, calibrated
on the nominal plant and run on a drifted one without recalibrating (small-step played 3 times,
SS RMSE after the first 20 pulses), all on and with residual correction, adaptation and supply
compensation each off.  The goals checked are the issue's; a miss is reported as a miss.
--seeds checks the signal goals again on plants with other noise seeds, each calibrated afresh
(make bench does, for seeds 2 and 3).  Beside the report, plus-0.6.png and plus-0.9.png show the
nominal runs.
"""

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from shared.inverse_plus import ALL, OPTION_NAMES
from sim.bounds import budget_rmse, nominal_rates
from sim.cache import cached, plant_files
from sim.evaluate import calibrated_lut, evaluate
from sim.loop import thinned
from sim.plugin import die
from sim.signals import get, repeat
from sim.step_search import best_plans, describe_plans, least_rmse, least_ss, plan_changes, spans

ORIFICES = (0.6, 0.9)
SIGNALS = ("large-step", "small-step", "dynamic")
DRIFTS = (("nominal", None), ("supply 70 kPa", {"supply_kpa": 70}), ("30 % stiffer wall", {"wall_stiffness_scale": 1.3}),
          ("orifice clogged 25 %", {"orifice_area_scale": 0.75}))
ANY_EXTRA = 6  # openings beyond the oracle's on large-step that the search of any plan goes up to
SEARCH_CODE = ("sim/step_search.py", "sim/oracle.py", "sim/timed.py", "sim/signals.py", "sim/characterize.py", "sim/plugin.py")


NO_RESIDUAL = ALL & ~dict(OPTION_NAMES)["residual"]
NO_ADAPT = ALL & ~dict(OPTION_NAMES)["adapt"]
NO_SUPPLY = ALL & ~dict(OPTION_NAMES)["supply"]
NO_ECONOMY = ALL & ~dict(OPTION_NAMES)["economy"]


def _job(job):
    kind, o, sig, ctl, opts, args = job
    if kind in ("plans", "any"):  # minutes each, and the same until the plant or the search changes
        name, compute = ("steps", lambda: plan_changes(o)) if kind == "plans" else ("least", lambda: least_rmse(o, ANY_EXTRA))
        data = cached(f"{kind}-{o:g}", "json", SEARCH_CODE + tuple(plant_files()), [o, ANY_EXTRA],
                      lambda: json.dumps(compute()).encode())
        return job, {name: json.loads(data)}
    # a drift runs on the nominal plant's table; a main run on another noise seed, on its own
    blob = calibrated_lut(o, None, args if kind == "main" else None)
    s = repeat(get(sig), 3) if kind == "drift" else sig
    res, run = evaluate(ctl, s, o, None, args, lut_blob=blob, plus_opts=opts,
                        ss_after_pulses=20 if kind == "drift" else 0)
    if kind == "main" and args is None:
        res["run"] = thinned(run)  # for the plots
    return job, res


def controllers(signal):
    return ("hysteresis", "inverse", "inverse-plus") + (("oracle",) if signal != "dynamic" else ())


def seed_args(seeds):
    """Plant args of the nominal plant (None) and of each other noise seed."""
    return [None] + [{"seed": n} for n in seeds]


def all_jobs(seeds=()):
    jobs = [(k, o, "large-step", "oracle", 0, None) for k in ("any", "plans") for o in ORIFICES]  # the longest first
    for o in ORIFICES:
        for s in SIGNALS:
            for args in seed_args(seeds):
                jobs += [("main", o, s, c, ALL, args) for c in controllers(s)]
            for name, bit in OPTION_NAMES:
                jobs.append(("ablate", o, s, "inverse-plus", ALL & ~bit, None))
        for _, args in DRIFTS:
            for opts in (ALL, NO_RESIDUAL, NO_ADAPT, NO_SUPPLY):
                jobs.append(("drift", o, "small-step", "inverse-plus", opts, args))
    return jobs


def key(job):
    return job[:5] + (json.dumps(job[5]),)


def _calibrate(plant):
    calibrated_lut(*plant)


def run_all(progress, seeds=()):
    """Every job's result by key(job); seeds: other plant noise seeds to check the goals on."""
    jobs = all_jobs(seeds)
    out = {}
    t0 = time.time()
    plants = [(o, None, a) for o in ORIFICES for a in seed_args(seeds)]
    progress(f"tables for {len(plants)} plants (fast plan, cached in results/cache) ...")
    with ProcessPoolExecutor(2) as ex:
        list(ex.map(_calibrate, plants))  # each table once, before the jobs need it
        for k, (job, res) in enumerate(ex.map(_job, jobs), 1):
            out[key(job)] = res
            what = {"plans": "other plans of every step", "any": "the least RMSE of any plan, by openings"}.get(
                job[0]) or f"RMSE {res['rmse_kpa']:.2f}, SS {res['ss_rmse_kpa']:.2f}, {res['switches']} switches"
            progress(f"[{k}/{len(jobs)}] {job[0]} {job[1]} mm {job[2]} {job[3]} opts={job[4]} -> {what} "
                     f"({time.time() - t0:.0f} s)")
    return out


def signal_goals(get_, o, args=None):
    """The issue's goals on the three signals at one orifice, [(name, inverse-plus, bound), ...],
    from the main runs on the plant args names."""
    out = []
    for s in SIGNALS:
        p, inv, hy = (get_("main", o, s, c, ALL, args) for c in ("inverse-plus", "inverse", "hysteresis"))
        out.append((f"{o} mm {s}: RMSE <= inverse and hysteresis", p["rmse_kpa"], min(inv["rmse_kpa"], hy["rmse_kpa"])))
        out.append((f"{o} mm {s}: SS RMSE <= inverse and hysteresis", p["ss_rmse_kpa"],
                    min(inv["ss_rmse_kpa"], hy["ss_rmse_kpa"])))
        if s == "dynamic":
            out.append((f"{o} mm dynamic: switches <= 2x hysteresis", p["switches"], 2 * hy["switches"]))
        else:
            orc = get_("main", o, s, "oracle", ALL, args)
            out.append((f"{o} mm {s}: switches <= 1.2x oracle", p["switches"], 1.2 * orc["switches"]))
            if s == "large-step":
                out.append((f"{o} mm large-step: RMSE <= 1.1x oracle", p["rmse_kpa"], 1.1 * orc["rmse_kpa"]))
    return out


def holds(v, bound):
    return v <= bound + 1e-9


def report(out, seeds=()):
    get_ = lambda kind, o, s, c, opts=ALL, args=None: out[key((kind, o, s, c, opts, args))]  # noqa: E731
    cmd = "python -m sim.plus_report --out results/PLUS.md" + (" --seeds " + ",".join(map(str, seeds)) if seeds else "")
    lines = ["# inverse-plus (issue #7)", "", f"Made by `{cmd}`. Tables are calibrated in-process (fast plan) on the "
             "nominal plant; RMSE and SS RMSE in kPa. inverse-plus has every refinement on here (`all`), so that "
             "the ablation can switch each off; its default is judged across the zoos (BENCHMARKS.md).", ""]
    checks = []
    for o in ORIFICES:
        lines += [f"## {o} mm", "", "| signal | controller | RMSE | SS RMSE | switches |", "|---|---|---|---|---|"]
        for s in SIGNALS:
            for c in controllers(s):
                r = get_("main", o, s, c)
                lines.append(f"| {s} | {c} | {r['rmse_kpa']:.2f} | {r['ss_rmse_kpa']:.2f} | {r['switches']} |")
        checks += signal_goals(get_, o)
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
                  "| plant | all on: SS RMSE | residual off | adaptation off | supply compensation off | all on / nominal |",
                  "|---|---|---|---|---|---|"]
        nominal = get_("drift", o, "small-step", "inverse-plus", ALL, None)["ss_rmse_kpa"]
        for label, args in DRIFTS:
            on, nor, off, nos = (get_("drift", o, "small-step", "inverse-plus", x, args)["ss_rmse_kpa"]
                                 for x in (ALL, NO_RESIDUAL, NO_ADAPT, NO_SUPPLY))
            lines.append(f"| {label} | {on:.2f} | {nor:.2f} | {off:.2f} | {nos:.2f} | {on / nominal:.2f} |")
            if args:
                checks.append((f"{o} mm {label}: SS within 10 % of nominal (or < 1 kPa)", on, max(1.1 * nominal, 1.0)))
        lines.append("")
    lines += ["## The issue's goals, checked", "", "| goal | inverse-plus | bound | holds |", "|---|---|---|---|"]
    for name, v, bound in checks:
        lines.append(f"| {name} | {v:.2f} | {bound:.2f} | {'yes' if holds(v, bound) else 'no'} |")
    if seeds:
        lines += ["", "### The same goals on other plant noise seeds", "",
                  "Each seed's plant calibrated afresh (fast plan); cells are inverse-plus / bound.", "",
                  "| goal | seed 1 (above) | " + " | ".join(f"seed {n}" for n in seeds) + " |",
                  "|---|---|" + "---|" * len(seeds)]
        for o in ORIFICES:
            for row in zip(*(signal_goals(get_, o, a) for a in seed_args(seeds))):
                cells = [f"{'holds' if holds(v, b) else 'misses'}: {v:.2f} / {b:.2f}" for _, v, b in row]
                lines.append(f"| {row[0][0]} | " + " | ".join(cells) + " |")
    least = {o: get_("any", o, "large-step", "oracle", 0)["least"] for o in ORIFICES}
    n_orc = {o: get_("main", o, "large-step", "oracle")["switches"] for o in ORIFICES}
    lines += ["", "## Large steps: the least RMSE of any plan, by openings", "",
              "`python -m sim.step_search --orifice D`: up to three openings a step, every pulse's length and the waits "
              "found by coordinate descent on the plant, the SS error left aside (the findings below say how). "
              "Hysteresis, for comparison: " + "; ".join(
                  f"{get_('main', o, 'large-step', 'hysteresis')['rmse_kpa']:.2f} kPa with "
                  f"{get_('main', o, 'large-step', 'hysteresis')['switches']} openings at {o} mm" for o in ORIFICES) + ".", "",
              "| openings | " + " | ".join(f"{o} mm" for o in ORIFICES) + " |", "|---|" + "---|" * len(ORIFICES)]
    for k in range(ANY_EXTRA + 1):
        lines.append(f"| oracle's + {k} | " + " | ".join(f"{n_orc[o] + k}: {least[o][k]:.2f}" for o in ORIFICES) + " |")
    dyn = {o: {c: get_("main", o, "dynamic", c) for c in ("hysteresis", "inverse", "inverse-plus")} for o in ORIFICES}
    figures = {f"{k}{tag}": v for o, tag in ((0.6, "6"), (0.9, "9")) for k, v in (
        ("inv", dyn[o]["inverse"]["rmse_kpa"]), ("n_inv", dyn[o]["inverse"]["switches"]),
        ("p", dyn[o]["inverse-plus"]["rmse_kpa"]), ("n_p", dyn[o]["inverse-plus"]["switches"]),
        ("bound", 2 * dyn[o]["hysteresis"]["switches"]),
        ("e", get_("ablate", o, "dynamic", "inverse-plus", NO_ECONOMY)["rmse_kpa"]),
        ("n_e", get_("ablate", o, "dynamic", "inverse-plus", NO_ECONOMY)["switches"]))}
    for o, tag in ((0.6, "6"), (0.9, "9")):
        for k, args in (("nom", None), ("wall", dict(DRIFTS)["30 % stiffer wall"])):
            for suffix, opts in (("", ALL), ("_off", NO_RESIDUAL)):
                figures[f"r_{k}{suffix}{tag}"] = get_("drift", o, "small-step", "inverse-plus", opts, args)["ss_rmse_kpa"]
    large = get("large-step")
    for o, tag in ((0.6, "6"), (0.9, "9")):
        figures["opt" + tag] = budget_rmse(get("dynamic"), figures["bound" + tag])
        figures["ramp" + tag] = budget_rmse(get("dynamic"), figures["bound" + tag], nominal_rates(o))
        p, h, inv = (get_("main", o, "large-step", c) for c in ("inverse-plus", "hysteresis", "inverse"))
        # the openings the switch goal leaves other plans (none once inverse-plus has used them)
        extra = min(ANY_EXTRA, max(0, int(1.2 * get_("main", o, "large-step", "oracle")["switches"] + 1e-9)
                                   - p["switches"]))
        plans = get_("plans", o, "large-step", "oracle", 0)["steps"]
        ss_bound = min(inv["ss_rmse_kpa"], h["ss_rmse_kpa"])
        pick = lambda bound: best_plans(plans, p["rmse_kpa"], p["ss_rmse_kpa"], large, extra, bound)  # noqa: E731
        best, bss, chosen = pick(ss_bound) or (float("inf"), p["ss_rmse_kpa"], [])  # inf: even its own SS is over it
        free, fss, _ = pick(None)
        edge = least_ss(plans, p["rmse_kpa"], p["ss_rmse_kpa"], large, extra, h["rmse_kpa"])
        need = next((n_orc[o] + k for k, r in enumerate(least[o]) if r <= h["rmse_kpa"]), None)
        figures["any" + tag] = (
            f"With every pulse length and wait free (up to three openings a step, SS error left aside), "
            f"{n_orc[o] + extra} openings reach {least[o][extra]:.2f} kPa; " +
            ("one opening a step, made shorter, already reaches hysteresis' RMSE: what binds is the SS bound."
             if need == n_orc[o] else
             f"hysteresis' RMSE takes {need} ({need / n_orc[o]:.1f}x the oracle's)." if need else
             f"even {n_orc[o] + ANY_EXTRA} openings leave {least[o][-1]:.2f} kPa, above hysteresis'."))
        figures.update({k + tag: v for k, v in (
            ("n_p_ls", p["switches"]), ("extra", extra), ("ssb", ss_bound), ("bss", bss),
            ("best", f"{best:.2f} kPa" if best < float("inf") else "out of reach (no plan searched keeps it)"),
            ("plan", f"; the plan: {describe_plans(chosen, large)}" if best < float("inf") else ""),
            ("free", free), ("fss", fss), ("hy", h["rmse_kpa"]), ("n_hy", h["switches"]),
            ("verdict", "so the goals conflict" if best > h["rmse_kpa"] else "so the goals need not conflict"),
            ("fverdict", "above hysteresis' error: no such plan meets the goal, whatever its SS error"
             if free > h["rmse_kpa"] else "below hysteresis' error"))})
        if edge is not None and edge <= ss_bound:
            # how far a second pulse may miss: the squared error the SS bound leaves that plan, shared
            # out over its second pulses' second halves
            room = (ss_bound ** 2 - edge ** 2) * spans(large)[1]
            half_step = (large.steps[0][1] - large.steps[0][0]) / 2
            figures["room" + tag] = (f"of the plans below hysteresis' RMSE, the one with the least SS error leaves "
                                     f"{room:.2f} kPa^2 s of the SS bound's squared error: a second pulse that "
                                     f"lands {(room / (max(1, extra) * half_step)) ** 0.5:.2f} kPa off through a "
                                     f"step's second half uses its share.")
        else:
            figures["room" + tag] = "no plan below hysteresis' RMSE keeps the SS bound."
    ps, up, down = nominal_rates(0.6)
    figures["up6"], figures["down6"] = up[11], down[11]  # at 27.5 kPa, the chirp's middle
    return lines + ["", FINDINGS.format(**figures)]


FINDINGS = """## What the figures say

Every figure here is measured on the default plant; the goals above are checked as they stand,
and the misses are misses (the zoo issue judges inverse-plus across plants: BENCHMARKS.md,
"Across the zoos"). What issue #7 found on the first default plant, whose wall relaxes for about
3 s, holds of that plant, now `slow-wall-D`: docs/controllers.md, "On a slow wall".

- **Large steps, against hysteresis within 1.2x the oracle's openings.** inverse-plus opens
  {n_p_ls6} times at 0.6 mm and {n_p_ls9} at 0.9 mm, which leaves {extra6} and
  {extra9} openings for other plans (the oracle opens once a step). Searched on the plant (per step: the single pulse 0.5-1.2x as
  long, or two pulses; the exact best choice across steps):
  - **0.6 mm:** keeping the SS RMSE within its bound ({ssb6:.2f} kPa) the least RMSE is {best6},
    against hysteresis' {hy6:.2f} ({n_hy6} openings), {verdict6}; with the SS RMSE free,
    {free6:.2f} kPa (SS {fss6:.2f}), {fverdict6}. {any6}
  - **0.9 mm:** within the SS bound ({ssb9:.3f} kPa) the least RMSE is {best9}, against
    hysteresis' {hy9:.2f} ({n_hy9} openings), {verdict9}{plan9}. With the SS RMSE free,
    {free9:.2f} kPa (SS {fss9:.2f}). {any9} At 0.9 mm, {room9}
- **Dynamic, against inverse within 2x hysteresis' openings.** Openings sized optimally along the
  chirp, as instant jumps, leave {opt6:.2f} kPa at 0.6 mm's {bound6} openings and {opt9:.2f} at
  0.9 mm's {bound9}; as ramps at the plant's valve rates ({up6:.0f} kPa/s charging and
  {down6:.0f} kPa/s venting at 27.5 kPa, 0.6 mm), {ramp6:.2f} and {ramp9:.2f}. inverse-plus:
  {p6:.2f} kPa with {n_p6} openings at 0.6 mm, {p9:.2f} with {n_p9} at 0.9 mm (inverse: {inv6:.2f}
  with {n_inv6}, {inv9:.2f} with {n_inv9}); without ECONOMY {e6:.2f} / {e9:.2f} kPa with {n_e6} /
  {n_e9} openings.
- **Residual correction in the drift cases** (small-step x3): SS RMSE {r_nom6:.2f} with it and
  {r_nom_off6:.2f} without on the nominal plant at 0.6 mm ({r_nom9:.2f} and {r_nom_off9:.2f} at
  0.9 mm), {r_wall6:.2f} and {r_wall_off6:.2f} on the stiffer wall ({r_wall9:.2f} and
  {r_wall_off9:.2f}).
"""


PLOT_CONTROLLERS = (("hysteresis", "tab:orange", 1.0), ("inverse", "0.55", 1.0), ("inverse-plus", "tab:blue", 1.2))
DYNAMIC_ZOOM_S = 6.0  # the chirp's last seconds, where it is fastest


def plot(out, directory):
    """results/plus-<orifice>.png: each signal's nominal runs of hysteresis, inverse and
    inverse-plus over the reference (the chirp's end zoomed in); returns the paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    for o in ORIFICES:
        fig, axes = plt.subplots(len(SIGNALS), 1, figsize=(13, 9))
        for ax, s in zip(axes, SIGNALS):
            t0 = get(s).duration_s - DYNAMIC_ZOOM_S if s == "dynamic" else 0.0
            for i, (c, colour, lw) in enumerate(PLOT_CONTROLLERS):
                r = out[key(("main", o, s, c, ALL, None))]
                run = r["run"]
                k = next(j for j, t in enumerate(run["t"]) if t >= t0)
                if i == 0:
                    ax.plot(run["t"][k:], run["ref"][k:], "k--", lw=0.9, label="reference")
                ax.plot(run["t"][k:], run["p"][k:], color=colour, lw=lw,
                        label=f"{c}: RMSE {r['rmse_kpa']:.2f} kPa, {r['switches']} openings")
            ax.set_title(s + (f" (the last {DYNAMIC_ZOOM_S:g} s; figures for the whole run)" if t0 else ""), fontsize=10)
            ax.set_ylabel("kPa")
            ax.grid(alpha=0.3)
            ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
        axes[-1].set_xlabel("time (s)")
        fig.suptitle(f"inverse-plus at {o} mm: pressure against the reference")
        fig.tight_layout()
        path = Path(directory) / f"plus-{o:g}.png"
        fig.savefig(path, dpi=90)
        plt.close(fig)
        paths.append(path)
    return paths


def write(out, path, seeds=()):
    """Write the report to path and its plots beside it; returns the report's lines."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = report(out, seeds)
    pictures = [f"![inverse-plus at {o} mm]({p.name})" for o, p in zip(ORIFICES, plot(out, path.parent))]
    path.write_text("\n".join(lines[:4] + pictures + [""] + lines[4:]))
    return lines


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m sim.plus_report", description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="results/PLUS.md")
    ap.add_argument("--seeds", default="", help="other plant noise seeds to check the goals on, e.g. 2,3 "
                                                "(each plant calibrated afresh)")
    a = ap.parse_args(argv)
    try:
        seeds = tuple(int(n) for n in a.seeds.split(",")) if a.seeds else ()
    except ValueError:
        die(f"--seeds {a.seeds!r}: use integers joined by commas, e.g. 2,3")
    out = run_all(lambda m: print(m, file=sys.stderr, flush=True), seeds)
    print("\n".join(write(out, a.out, seeds)))


if __name__ == "__main__":
    main()

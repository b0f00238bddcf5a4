"""`make demo`: the main job against the simulated rig, end to end.

1. A virtual board (0.9 mm) is started, flashed with `make flash`'s installer, calibrated over
   serial by host/calibrate.py, given its table, and asked for a reference step; the telemetry
   shows how it settled.
2. Each orifice (0.35, 0.6, 0.9 mm) is calibrated in-process with the fast plan (cached in
   results/cache), and hysteresis, inverse and pid-pwm run the paper's three test signals,
   with the oracle (the physical limit) on the step signals.
3. results/TABLE.md puts the figures beside the paper's Table II; results/*.png are the
   response plots (Figs. 7-9) and the tables (Fig. 5).
4. results/PLUS.md: inverse-plus against them, its ablation and its drift cases (sim.plus_report),
   with results/plus-*.png.
"""

import json
import multiprocessing
import subprocess
import sys
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from host.plans import FAST_BUDGET
from shared.lut import Lut
from sim import plant_report
from sim.evaluate import calibrated_lut, evaluate
from sim.loop import thinned

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "results"
ORIFICES = (0.35, 0.6, 0.9)
PLANTS = [f"{fam}-{d:g}" for fam in plant_report.FAMILIES for d in ORIFICES]
SIGNALS = ("large-step", "small-step", "dynamic")
CONTROLLERS = ("hysteresis", "inverse", "pid-pwm", "oracle")
# Experiments of the over-serial calibration: a quick plan (the in-process one is full).  At 150 the
# long vents (up to 3.2 s at 0.9 mm) are measured only from the top, and held-out p95 was 2-6 kPa.
BOARD_BUDGET = 200

# The paper's Table II: (RMSE, SS RMSE, switches) per orifice, signal, controller; the hysteresis
# rows are sim.plant_report's, which the plant was fitted to.
PAPER_INVERSE = {
    (0.35, "large-step"): (14.56, 0.49, 9), (0.35, "small-step"): (1.14, 0.45, 37), (0.35, "dynamic"): (3.45, 1.07, 785),
    (0.6, "large-step"): (6.30, 1.90, 12), (0.6, "small-step"): (1.01, 0.93, 26), (0.6, "dynamic"): (2.04, 2.12, 670),
    (0.9, "large-step"): (4.51, 1.85, 9), (0.9, "small-step"): (1.00, 0.98, 26), (0.9, "dynamic"): (3.34, 3.32, 425),
}
PAPER = {(d, s): {"hysteresis": plant_report.HYSTERESIS[d][s], "inverse": inv} for (d, s), inv in PAPER_INVERSE.items()}


def say(msg):
    print(msg, flush=True)


def _calibrate(orifice):
    return orifice, calibrated_lut(orifice, None, None)


def _run(job):
    orifice, signal, controller = job
    blob = (RESULTS / "cache" / f"lut-{orifice:g}.bin").read_bytes() if controller == "inverse" else None
    res, run = evaluate(controller, signal, orifice, lut_blob=blob)
    return job, res, thinned(run)


def board_session(out):
    """Flash, calibrate over serial, install and step a virtual 0.9 mm board."""
    from host.link import Link
    from sim.board import BoardProcess

    t0 = time.monotonic()
    try:
        with BoardProcess("--orifice", "0.9", "--blank") as board:
            r = subprocess.run([sys.executable, "host/flash.py", "--port", board.port], cwd=ROOT,
                               capture_output=True, text=True, timeout=180)
            if r.returncode:
                raise RuntimeError(r.stderr.strip())
            # A blank board every run: the last demo's sweep is not one to resume.
            (RESULTS / "board-samples.csv").unlink(missing_ok=True)
            r = subprocess.run([sys.executable, "host/calibrate.py", "--port", board.port, "--budget", str(BOARD_BUDGET),
                                "--holdout", "20", "--install", "--quiet", "--json",
                                "--out", str(RESULTS / "board-lut.bin"), "--raw", str(RESULTS / "board-samples.csv")],
                               cwd=ROOT, capture_output=True, text=True, timeout=1200)
            if r.returncode:
                raise RuntimeError(r.stderr.strip())
            out["calibration"] = json.loads(r.stdout)
            link = Link(board.port)
            link.request("STREAM 50")
            link.request("SET 0 5000")  # from a known start: the sweep may have ended anywhere
            t0_ms = None
            while True:
                f = link.telemetry(10)
                if f is None or (t0_ms is not None and int(f["t_ms"]) - t0_ms > 8000):
                    break
                t0_ms = int(f["t_ms"]) if t0_ms is None else t0_ms
            link.request("SET 0 30000")
            rows = []
            while not rows or rows[-1][0] - rows[0][0] < 6000:
                f = link.telemetry(10)
                if f is None:
                    break
                rows.append((int(f["t_ms"]), int(f["p0"]), int(f["v0"])))
            link.close()
            out["step"] = {"target_kpa": 30.0, "final_kpa": rows[-1][1] / 1000 if rows else None,
                           "pulses": (bool(rows) and rows[0][2] != 0)
                           + sum(1 for a, b in zip(rows, rows[1:]) if b[2] and not a[2])}
            out["port"] = board.port
    except Exception as e:  # the demo reports a failed board session and carries on
        out["error"] = str(e)
    out["wall_s"] = time.monotonic() - t0


def fmt(x, nd=2):
    return "-" if x is None else (f"{x:.{nd}f}" if isinstance(x, float) else str(x))


def write_table(results, board):
    lines = ["# Results: our simulator against the paper's Table II", "",
             "Made by `make demo` (`python -m sim.demo`). Plant: the default, `sim/plant.py` with "
             "`sim/plants/paper-*.toml` (docs/plants.md); "
             "1 ms plant tick and sensing; metrics as DESIGN.md defines them (RMSE and SS RMSE in kPa, switches = "
             "valve openings). Paper figures in brackets.", ""]
    for d in ORIFICES:
        lines += [f"## Orifice {d} mm", "", "| signal | controller | RMSE | SS RMSE | switches | rise 10-90 (s) | "
                  "overshoot (kPa) | paper RMSE / SS / switches |", "|---|---|---|---|---|---|---|---|"]
        for s in SIGNALS:
            for c in CONTROLLERS:
                r = results.get((d, s, c))
                if r is None:
                    continue
                p = PAPER.get((d, s), {}).get(c)
                paper = f"{p[0]} / {p[1]} / {p[2]}" if p else ""
                lines.append(f"| {s} | {c} | {fmt(r['rmse_kpa'])} | {fmt(r['ss_rmse_kpa'])} | {r['switches']} | "
                             f"{fmt(r.get('rise_10_90_s'), 3)} | {fmt(r.get('overshoot_kpa'), 1)} | {paper} |")
        lines.append("")
    lines += ["## The paper's claims, checked", "", "| claim | ours | paper | holds |", "|---|---|---|---|"]

    def ratio(d, s, a="inverse", b="hysteresis"):
        return results[(d, s, a)]["rmse_kpa"] / results[(d, s, b)]["rmse_kpa"]

    for s, goal, paper in (("large-step", 0.8, 0.79), ("small-step", 0.5, 0.19), ("dynamic", 0.7, 0.47)):
        q = ratio(0.9, s)
        lines.append(f"| 0.9 mm {s}: inverse / hysteresis RMSE <= {goal} | {q:.2f} | {paper} | "
                     f"{'yes' if q <= goal else 'no'} |")
    q = ratio(0.35, "large-step")
    lines.append(f"| 0.35 mm large-step: inverse within +-15 % of hysteresis | {q:.2f} | 0.99 | "
                 f"{'yes' if abs(q - 1) <= 0.15 else 'no'} |")
    for s in ("large-step", "small-step"):
        ss = results[(0.6, s, "inverse")]["ss_rmse_kpa"]
        lines.append(f"| 0.6 mm {s}: inverse SS RMSE <= 2 kPa | {ss:.2f} | {PAPER[(0.6, s)]['inverse'][1]} | "
                     f"{'yes' if ss <= 2 else 'no'} |")
    lines += ["", "Inverse over oracle (RMSE) on the step signals, the distance to the physical limit:", ""]
    for d in ORIFICES:
        lines.append(f"- {d} mm: large-step {ratio(d, 'large-step', 'inverse', 'oracle'):.2f}, "
                     f"small-step {ratio(d, 'small-step', 'inverse', 'oracle'):.2f}")
    lines += dead_zone_section(results)
    lines += ["", "## The plant behind these figures", "",
              "The default plant (`paper-D`, docs/plants.md) is fitted to the paper's open-loop facts and to its "
              "hysteresis rows only (results/PLANT.md puts them side by side); every inverse figure above is a "
              "prediction. A claim that fails here fails on that plant, with the fast plan's table (which measures "
              "pulses below 20 ms, where the valve opens partly). On the slow-wall variant (`slow-wall-D`), whose "
              "wall relaxes for about 3 s, one pulse a step overshoots while the wall expands and hysteresis keeps "
              "the lower large-step RMSE (docs/controllers.md); `python -m sim.zoo` scores the controllers across "
              "plants nobody tuned to (BENCHMARKS.md).", ""]
    if board:
        lines += ["## The virtual board (calibrated over serial)", ""]
        if "error" in board:
            lines.append(f"Board session failed: {board['error']}")
        else:
            c, st = board["calibration"], board["step"]
            h = c.get("holdout", {})
            lines.append(f"A virtual 0.9 mm board on {board['port']} was flashed, calibrated over serial with "
                         f"{c['experiments']} experiments ({c['rig_time_s']:.0f} s of rig time; held-out median "
                         f"{h.get('median_kpa', float('nan')):.2f} kPa, p95 {h.get('p95_kpa', float('nan')):.2f} kPa), "
                         f"given the table, and stepped from 5 to {st['target_kpa']:.0f} kPa: it settled at "
                         f"{fmt(st['final_kpa'])} kPa with {st['pulses']} pulse(s). Wall time {board['wall_s']:.0f} s. "
                         f"This is a quick plan ({c['experiments']} of the full plan's {FAST_BUDGET} experiments, "
                         f"{h.get('n', 0)} held-out pulses): its table is coarse at long pulses, and the held-out "
                         "p95 shows it; the full plan's figures are in BENCHMARKS.md.")
        lines.append("")
    (RESULTS / "TABLE.md").write_text("\n".join(lines) + "\n")
    return lines


def dead_zone_section(results):
    """Steady state at 0.9 mm beside the paper's, and how much of it the dead-zone curve explains."""
    from shared.lut import Lut
    from sim import signals

    lut = Lut((RESULTS / "cache" / "lut-0.9.bin").read_bytes())
    sig = signals.get("small-step")
    prev, missed, sq = sig.p0_kpa, [], 0.0
    for _, _, ref in sig.steps:
        step_pa = int(round((ref - prev) * 1000))
        if step_pa and abs(step_pa) < lut.resolution_pa(int(prev * 1000), step_pa):
            missed.append(f"{prev:g}->{ref:g}")
            sq += (ref - prev) ** 2
        prev = ref
    floor = (sq / len(sig.steps)) ** 0.5
    big, small = (results[(0.9, s, "inverse")]["ss_rmse_kpa"] for s in ("large-step", "small-step"))
    head = f"Inverse SS RMSE: large-step {big:.2f} kPa (paper 1.85), small-step {small:.2f} kPa (paper 0.98). "
    if not missed:
        why = ("The table's dead zone (the smallest change its shortest pulse makes, measured below 20 ms) is "
               f"smaller than every step of the small-step signal, so it reaches all {len(sig.steps)}; what is left "
               "is where its pulses land (the table's accuracy between the pressures and on-times the calibration "
               "measured).")
    else:
        why = (f"The table's dead zone (the smallest change its shortest pulse makes) rules out {len(missed)} of the "
               f"small-step signal's {len(sig.steps)} steps ({', '.join(missed)} kPa): no pulse the table knows makes "
               f"a change that small, so the controller rightly leaves them. Left alone they give an SS RMSE of "
               f"{floor:.2f} kPa against the measured {small:.2f}: "
               + ("the dead zone explains all of it." if floor >= 0.95 * small else
                  "the rest is where the other pulses land."))
    return ["", "## Steady state at 0.9 mm, and the dead zone", "", head + why, ""]


def plot_responses(runs):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    for s in SIGNALS:
        ctrls = [c for c in CONTROLLERS if (ORIFICES[0], s, c) in runs]
        fig, axes = plt.subplots(len(ctrls), len(ORIFICES), figsize=(15, 2.3 * len(ctrls)), sharex=True, squeeze=False)
        for j, d in enumerate(ORIFICES):
            for i, c in enumerate(ctrls):
                ax = axes[i][j]
                run = runs[(d, s, c)]
                ax.plot(run["t"], run["ref"], "k--", lw=0.8)
                ax.plot(run["t"], run["p"], lw=1.0)
                ax.set_title(f"{c}, {d} mm", fontsize=9)
                ax.grid(alpha=0.3)
                if j == 0:
                    ax.set_ylabel("kPa")
        for ax in axes[-1]:
            ax.set_xlabel("time (s)")
        fig.suptitle(f"{s}: reference (dashed) and pressure")
        fig.tight_layout()
        path = RESULTS / f"{s}.png"
        fig.savefig(path, dpi=90)
        plt.close(fig)
        paths.append(path)
    return paths


def plus_step():
    """inverse-plus against the paper's controllers, ablation and drift: results/PLUS.md."""
    from sim import plus_report

    say("[4/5] inverse-plus: comparison, ablation and drift (sim.plus_report) ...")

    def progress(msg):
        say(f"      {msg}")  # every job, numbered, as step 3 prints its loops

    lines = plus_report.write(plus_report.run_all(progress), RESULTS / "PLUS.md")
    goals = [ln for ln in lines if ln.endswith("| yes |") or ln.endswith("| no |")]
    held = sum(ln.endswith("| yes |") for ln in goals)
    return f"inverse-plus: {held} of {len(goals)} of its issue's goals hold (results/PLUS.md says which and why)"


def main():
    t0 = time.monotonic()
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "cache").mkdir(exist_ok=True)
    board = {}
    thread = threading.Thread(target=board_session, args=(board,), daemon=True)
    thread.start()
    say("[1/5] virtual board: flashing and calibrating over serial (in the background) ...")
    say("[2/5] calibrating the three orifices in-process (fast plan; cached in results/cache) ...")
    # Workers from a fork server, not forks of this process: a fork taken while the board thread
    # holds an import lock (its lazy imports) inherits it held, and the worker's own import of that
    # module waits for ever (host.rig, seen once in a fresh clone).
    with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("forkserver")) as pool:
        plant_report.write(list(pool.map(plant_report.measure, PLANTS)), RESULTS / "PLANT.md")
        say("      results/PLANT.md: the default and slow-wall plants beside the paper")
        for d, blob in pool.map(_calibrate, ORIFICES):
            (RESULTS / "cache" / f"lut-{d:g}.bin").write_bytes(blob)
            say(f"      {d} mm: table ready ({len(blob)} bytes)")
        jobs = [(d, s, c) for d in ORIFICES for s in SIGNALS for c in CONTROLLERS
                if not (c == "oracle" and s == "dynamic")]
        say(f"[3/5] running {len(jobs)} closed loops ...")
        results, runs = {}, {}
        for k, (job, res, run) in enumerate(pool.map(_run, jobs), 1):
            results[job], runs[job] = res, run
            say(f"      [{k:2d}/{len(jobs)}] {job[0]} mm {job[1]:10s} {job[2]:10s} RMSE {res['rmse_kpa']:6.2f} kPa, "
                f"{res['switches']} switches")
    from host.plots import plot_lut

    for d in ORIFICES:
        plot_lut(Lut((RESULTS / "cache" / f"lut-{d:g}.bin").read_bytes()), RESULTS / f"lut-{d:g}.png",
                 f"paper-{d} mm (fast plan)")
    plot_responses(runs)
    plus = plus_step()
    say("[5/5] waiting for the board session ...")
    thread.join()
    lines = write_table(results, board)
    print()
    print("\n".join(lines))
    say(plus)
    say(f"\nwrote results/TABLE.md, results/PLUS.md, results/PLANT.md, results/{{large-step,small-step,dynamic}}.png, "
        f"results/plus-*.png and results/lut-*.png in {time.monotonic() - t0:.0f} s")
    return 0 if "error" not in board else 1


if __name__ == "__main__":
    sys.exit(main())

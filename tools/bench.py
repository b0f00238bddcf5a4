"""`make bench`: speed figures, written to BENCHMARKS.md.

    python tools/bench.py [--out BENCHMARKS.md] [--quick] [--only SECTION]  (--help lists the sections)

Every figure is a median over repeats on this (shared, noisy) machine, and each is given beside
a baseline measured in the same run where the brief asks for a ratio.
"""

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from host.plans import FAST_BUDGET, RIG_TIME_RATIO  # noqa: E402
from host.toolchain import find  # noqa: E402
from sim.plant import Plant  # noqa: E402

REPEATS = 5
ZOO_PLANTS, ZOO_SIGNALS = 20, 2  # the zoo's seeds: members zoo:0 .. zoo:19, references seeds 1 and 2
# Held out: members and reference seeds that no controller change was judged on (issue #22).
HELD_PLANTS, HELD_FIRST_PLANT, HELD_SIGNALS, HELD_FIRST_SIGNAL = 10, 20, 2, 3
# A second such set, first run on 2026-12-25: the first had been looked into pair by pair.
HELD2_PLANTS, HELD2_FIRST_PLANT, HELD2_SIGNALS, HELD2_FIRST_SIGNAL = 10, 40, 2, 5
NOISE_SEEDS = 3  # both zoos: every plant on its own sensor-noise seed and two more, a pair judged by medians


def median_time(fn, repeats=REPEATS):
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def plant_speed(name, sim_s=20.0, dt=1e-3):
    """Simulated seconds per wall second for the plant alone, 1 ms tick, a pulse pattern."""
    from sim.plugin import make_plant

    plant = make_plant(None, name)
    n = int(sim_s / dt)

    def run():
        plant.reset(20.0)
        for i in range(n):
            phase = (i // 300) % 4
            plant.step(dt, phase == 0, phase == 2)

    return sim_s / median_time(run)


def core_costs(interp):
    """Run tools/bench_core.py on an interpreter; {name: value}."""
    if interp == "cpython":
        cmd, env = [sys.executable, "tools/bench_core.py"], dict(os.environ, PYTHONPATH=str(ROOT))
    else:
        exe = find("micropython")
        if not exe:
            return None
        cmd, env = [exe, "tools/bench_core.py"], dict(os.environ, MICROPYPATH=f"{ROOT}:.frozen")
    out = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, check=True).stdout
    return {k: v for k, v in (line.split() for line in out.splitlines())}


def float_reference_us(queries=5000):
    """Per-query cost of a float bilinear lookup with numpy on the same 13 x 51 grid."""
    rng = np.random.default_rng(0)
    cells = rng.integers(0, 60000, size=(13, 51)).astype(float)
    p0, dp, e0, de = 0.0, 4583.0, 250.0, 1000.0
    ps = rng.uniform(-2000, 58000, queries)
    es = rng.uniform(0, 50000, queries)

    def one(p, e):
        ip = np.clip((p - p0) / dp, 0, 12)
        i = min(int(np.floor(ip)), 11)
        fp = ip - i
        ie = np.clip((e - e0) / de, 0, 50)
        j = min(int(np.floor(ie)), 49)
        fe = ie - j
        c = cells[i:i + 2, j:j + 2]
        return float(np.array([1 - fp, fp]) @ c @ np.array([1 - fe, fe]))

    def run():
        for p, e in zip(ps, es):
            one(p, e)

    return median_time(run) / queries * 1e6


def core_section():
    cp, mp = core_costs("cpython"), core_costs("micropython")
    ref = float_reference_us()
    lines = [
        "## Board hot paths (tools/bench_core.py), microseconds per call",
        "",
        "The same file runs on each interpreter (`python tools/bench_core.py`,",
        "`MICROPYPATH=.:.frozen micropython tools/bench_core.py`). A controller's figure is the",
        "whole tick of a closed loop over a fixed pressure ramp, the `off` row the same loop with",
        "only the safety layer, so the difference is the controller itself.",
        "",
        "| path | CPython | MicroPython unix port (bytecode) | goal |",
        "|---|---|---|---|",
    ]
    mpv = (lambda k: mp[k]) if mp else (lambda k: "n/a")
    lines.append(f"| `Lut.on_time_us` | {cp['lookup']} | {mpv('lookup')} | |")
    for name in ("hysteresis", "inverse", "inverse-plus"):
        lines.append(f"| `{name}.update` (tick) | {cp[name]} | {mpv(name)} | <= 10 us (unix port) |")
    lines.append(f"| `Adapter.observe` (once per settled pulse) | {cp['adapt_observe']} | {mpv('adapt_observe')} | |")
    lines.append(f"| `off.update` (tick, baseline) | {cp['loop_overhead']} | {mpv('loop_overhead')} | |")
    lines += [
        "",
        f"Float reference, numpy bilinear per query on the same grid (CPython): {ref:.2f} us, "
        f"{ref / float(cp['lookup']):.1f}x the integer lookup on CPython.",
        "",
        f"Blob for the paper's grid (13 x 51 per valve): {cp['blob_bytes_per_valve']} bytes per valve, "
        "header and CRC shared out (goal <= 2048).",
        "",
    ]
    return lines


def closed_loop_section():
    from sim.evaluate import calibrated_lut, evaluate

    calibrated_lut(0.9, None, None)
    plant = plant_speed("paper-0.9")  # the same run's baseline: these machines are shared, and vary
    lines = ["## Closed loop (sim.evaluate), 0.9 mm, 1 ms plant tick", "",
             f"The plant alone ran at {plant:.0f}x real time in the same run (paper-0.9, as above); the last column "
             "is the loop's speed over that, which the machine's load moves less.", "",
             "| controller | signal | simulated s per wall s | goal | of the plant alone's |", "|---|---|---|---|---|"]
    for c in ("hysteresis", "inverse", "inverse-plus", "pid-pwm"):
        times = []
        for _ in range(3):
            t = time.perf_counter()
            evaluate(c, "dynamic", 0.9)
            times.append(time.perf_counter() - t)
        speed = 100.0 / statistics.median(times)
        lines.append(f"| {c} | dynamic (100 s) | {speed:.0f}x | {'>= 50x' if c == 'inverse' else ''} | "
                     f"{speed / plant:.2f} |")
        print(lines[-1], flush=True)
    return lines + [""]


def _calibrate_json(args):
    out = subprocess.run([sys.executable, "host/calibrate.py", "--sim", "--quiet", "--json", *args], cwd=ROOT,
                         capture_output=True, text=True, check=True).stdout
    return json.loads(out)


SEEDS = (1, 2, 3)  # plant noise seeds: a chained plan's path, and so its table, follows the noise


def plans_section(orifices=(0.35, 0.6, 0.9), holdout=200):
    """Fast against paper plan: rig time and held-out accuracy.

    A chain starts each experiment where the last one settled, so sensor noise moves the whole
    path, and every table carries its own noise: both plans run on three plant noise seeds, and
    the median over them is each one's figure.  All tables are judged on the same measured
    pulses (up to the paper's valve maximum, half of them drawn over each plan's first table's
    range).  The fast plan's ladder reaches past the paper's valve maximum, so its own-range
    figure (the goal at 0.9 mm) is given too."""
    from concurrent.futures import ThreadPoolExecutor

    from host import holdout as ho
    from host.plans import t_max_for
    from host.rig import SimRig
    from shared.lut import Lut

    tmp_dir = tempfile.TemporaryDirectory(prefix="pneu-bench-")
    tmp = Path(tmp_dir.name)
    jobs = [(d, plan, k) for d in orifices for plan in ("paper", "fast") for k in SEEDS]

    def one(j):
        d, plan, seed = j
        n = holdout if (plan, seed) == ("fast", SEEDS[0]) else 0
        return _calibrate_json(["--orifice", str(d), "--plant-args", json.dumps({"seed": seed}), "--plan", plan,
                                "--holdout", str(n), "--seed", "7", "--out", str(tmp / f"{plan}-{d}-{seed}.bin")])

    with tmp_dir, ThreadPoolExecutor(2) as pool:
        res = dict(zip(jobs, pool.map(one, jobs)))
        luts = {j: Lut((tmp / f"{j[1]}-{j[0]}-{j[2]}.bin").read_bytes()) for j in jobs}
    lines = ["## Calibration plans (host/calibrate.py --sim), rig time and held-out accuracy", "",
             f"Command: `python host/calibrate.py --sim --orifice D --plant-args '{{\"seed\": K}}' --plan fast|paper "
             f"--json`, each plan on plant noise seeds {', '.join(map(str, SEEDS))} (a chain's path follows the noise, "
             "and every table carries its own). Held-out: |settled dP - the table's prediction| on the same "
             f"{2 * holdout} measured random pulses for every table (tools/bench.py `plans_section`), on-times up to the "
             "paper's valve maximum.", "",
             "| orifice | plan | experiments | rig time | rig time ratio paper/fast | held-out median | held-out p95 |",
             "|---|---|---|---|---|---|---|"]
    own = []
    for d in orifices:
        cap = t_max_for(d)
        first = {plan: luts[(d, plan, SEEDS[0])] for plan in ("paper", "fast")}
        # Half drawn over each plan's range, with different seeds: where both tables reach the
        # cap, the same seed would draw the same pulses twice.
        pulses = [x[0] for plan, seed in (("paper", 7), ("fast", 8))
                  for x in ho.run(SimRig(d), first[plan], holdout, seed, t_max_us=cap, short_share=0)]
        figs = {j: ho.summary_kpa(ho.judge(luts[j], pulses)) for j in jobs if j[0] == d}
        paper_s = statistics.median(res[(d, "paper", k)]["rig_time_s"] for k in SEEDS)
        for plan in ("paper", "fast"):
            runs = [(d, plan, k) for k in SEEDS]
            for j in runs:
                r = res[j]
                ratio = f"{paper_s / r['rig_time_s']:.1f}x" if plan == "fast" else ""
                lines.append(f"| {d} mm | {plan}, seed {j[2]} | {r['experiments']} | {r['rig_time_s'] / 60:.1f} min | "
                             f"{ratio} | {figs[j]['median_kpa']:.3f} kPa | {figs[j]['p95_kpa']:.3f} kPa |")
            med = {k: statistics.median(figs[j][k] for j in runs) for k in ("median_kpa", "p95_kpa")}
            ratio = f"**{statistics.median(paper_s / res[j]['rig_time_s'] for j in runs):.1f}x**" if plan == "fast" else ""
            lines.append(f"| {d} mm | **{plan}, median of seeds** | | | {ratio} | **{med['median_kpa']:.3f} kPa** | "
                         f"**{med['p95_kpa']:.3f} kPa** |")
        h = res[(d, "fast", SEEDS[0])]["holdout"]
        own.append(f"{d} mm {h['median_kpa']:.3f} / {h['p95_kpa']:.3f} kPa")
        print("\n".join(lines[-8:]), flush=True)
    return lines + ["", "Goals at 0.9 mm: median <= 0.3 kPa, p95 <= 1 kPa; fast uses >= 10x less rig time at no worse "
                    f"held-out accuracy. On its own range (seed {SEEDS[0]}, {holdout} pulses of `--holdout "
                    f"{holdout} --seed 7`, which include the long pulses past the paper's valve maximum), the fast "
                    "table's median / p95: " + ", ".join(own) + ".", ""]


def _paper_estimate_s(meta, got):
    """The paper grid's rig time as the fast sweep estimates it, up to the nominal maximum or past it
    where the fast ladder reached further."""
    from host.plans import PaperPlan

    return PaperPlan(max(int(meta["t_max_us"]), max(s.on_us for s in got))).rig_time_estimate_s(got)


def zoo_plans_section(holdout=200):
    """The fast plan on every zoo plant: its held-out accuracy, and its rig time against the paper plan's."""
    from concurrent.futures import ThreadPoolExecutor

    from host import samples
    from sim import zoo

    plants = zoo.plant_list(ZOO_PLANTS)

    def one(p):
        with tempfile.TemporaryDirectory(prefix="pneu-bench-") as tmp:
            def cal(plan, *extra):
                n = holdout if plan == "fast" else 0
                r = _calibrate_json(["--plant", p, "--plan", plan, "--holdout", str(n), "--seed", "7",
                                     "--out", str(Path(tmp) / f"{plan}{len(extra)}.bin"), *extra])
                print(f"[zoo plans] {p} {plan} {' '.join(extra)}: {r['rig_time_s'] / 60:.1f} min of rig time",
                      flush=True)
                return r, samples.read(r["raw"])

            fast, (meta, got) = cal("fast")
            t_max = int(meta["t_max_us"])
            reach = max(s.on_us for s in got)
            paper = cal("paper")[0]
            # Where the fast ladder reached past the nominal maximum, the paper's grid over the same
            # on-times: the grid a paper user needs to cover the range on this plant.
            same = cal("paper", "--t-max", f"{reach / 1e6:g}")[0] if reach > t_max else paper
            fast["estimate_s"] = _paper_estimate_s(meta, got)
            return fast, paper, same, t_max, reach

    with ThreadPoolExecutor(2) as pool:
        res = dict(zip(plants, pool.map(one, plants)))
    lines = ["## The fast plan across the zoo (host/calibrate.py --sim --plant P)", "",
             f"Command: `python host/calibrate.py --sim --plant P --plan fast --holdout {holdout} --seed 7 --json`, "
             "and `--plan paper` for its rig time, on every plant of the zoo section. Held-out: "
             f"{holdout} random pulses over the fast table's own range, a quarter of them pulses "
             "shorter than 20 ms timed to the microsecond (host/holdout.py). Goals: median <= 0.3 kPa, p95 <= 1 kPa, >= 10x less rig "
             f"time than the paper plan. The fast plan stops at {FAST_BUDGET} experiments, or at 1/{RIG_TIME_RATIO:g} of the rig time "
             "it estimates the paper's grid would take on the plant (host/plans.py). Its ladder reaches past the "
             "paper's nominal valve maximum for the orifice where the plant needs longer pulses to cover the "
             "range; there the paper's grid is also run up to the fast ladder's longest pulse "
             "(`--t-max`), the grid a paper user needs on that plant, and the goal is judged against it.", "",
             "| plant | settle wait | fast: experiments, rig time | paper, nominal maximum: rig time, ratio | "
             "paper, the fast plan's on-times: maximum, rig time, ratio | paper time estimated / run | "
             "held-out median | held-out p95 |",
             "|---|---|---|---|---|---|---|---|"]
    nominal, same_r, errs, meds, p95s = [], [], [], [], []
    for p in plants:
        f, pp, same, t_max, reach = res[p]
        nominal.append((pp["rig_time_s"] / f["rig_time_s"], p))
        same_r.append((same["rig_time_s"] / f["rig_time_s"], p))
        errs.append((f["estimate_s"] / same["rig_time_s"], p))
        h = f["holdout"]
        meds.append((h["median_kpa"], p))
        p95s.append((h["p95_kpa"], p))
        own = (f"{reach / 1e6:.2f} s, {same['rig_time_s'] / 60:.1f} min, {same_r[-1][0]:.1f}x" if reach > t_max
               else f"{t_max / 1e6:.2f} s (nominal), as left")
        lines.append(f"| {p} | {f['settle_ms'] / 1000:.2f} s | {f['experiments']}, {f['rig_time_s'] / 60:.1f} min | "
                     f"{pp['rig_time_s'] / 60:.1f} min, {nominal[-1][0]:.1f}x | {own} | {errs[-1][0]:.2f} | "
                     f"{h['median_kpa']:.3f} kPa | {h['p95_kpa']:.3f} kPa |")

    def under(rows, goal):
        return [p for v, p in rows if v < goal]

    lines += ["", f"Over the {len(plants)} plants: held-out median worst {max(meds)[0]:.3f} kPa ({max(meds)[1]}), "
              f"p95 worst {max(p95s)[0]:.3f} kPa ({max(p95s)[1]}); rig time ratio to the paper's grid over the same "
              f"on-times median {statistics.median(v for v, _ in same_r):.1f}x, least {min(same_r)[0]:.1f}x "
              f"({min(same_r)[1]}), under 10x on {len(under(same_r, 10))} ({', '.join(under(same_r, 10)) or 'none'}); "
              f"to the paper's grid at the nominal maximum least {min(nominal)[0]:.1f}x ({min(nominal)[1]}), under "
              f"10x on {len(under(nominal, 10))} ({', '.join(under(nominal, 10)) or 'none'}). The paper's time "
              f"estimated from the fast sweep against the paper plan run: {min(errs)[0]:.2f} ({min(errs)[1]}) to "
              f"{max(errs)[0]:.2f} ({max(errs)[1]}), median {statistics.median(v for v, _ in errs):.2f}.", ""]
    return lines


def held_out_plans_section(holdout=200):
    """The fast plan on the held-out sets' plants: held-out accuracy, and its rig time against the
    paper grid's as estimated from its own sweep (the paper plan itself is run in the section above)."""
    from concurrent.futures import ThreadPoolExecutor

    from host import samples
    from sim import zoo

    plants = zoo.plant_list(HELD_PLANTS, (), HELD_FIRST_PLANT) + zoo.plant_list(HELD2_PLANTS, (), HELD2_FIRST_PLANT)

    def one(p):
        with tempfile.TemporaryDirectory(prefix="pneu-bench-") as tmp:
            r = _calibrate_json(["--plant", p, "--plan", "fast", "--holdout", str(holdout), "--seed", "7",
                                 "--out", str(Path(tmp) / "fast.bin")])
            r["estimate_s"] = _paper_estimate_s(*samples.read(r["raw"]))
            print(f"[held-out plans] {p}: {r['rig_time_s'] / 60:.1f} min of rig time", flush=True)
            return r

    with ThreadPoolExecutor(2) as pool:
        res = dict(zip(plants, pool.map(one, plants)))
    lines = ["## The fast plan on the held-out plants (host/calibrate.py --sim --plant P)", "",
             f"As above (`--plan fast --holdout {holdout} --seed 7`), on the plants of both held-out sets; no plan "
             "change was judged on them. The paper's rig time is estimated from the fast sweep (the section above "
             "compares that estimate with the paper plan run on the zoo's plants).", "",
             "| plant | settle wait | fast: experiments, rig time | paper, estimated: rig time, ratio | "
             "held-out median | held-out p95 |", "|---|---|---|---|---|---|"]
    for p in plants:
        f, h = res[p], res[p]["holdout"]
        lines.append(f"| {p} | {f['settle_ms'] / 1000:.2f} s | {f['experiments']}, {f['rig_time_s'] / 60:.1f} min | "
                     f"{f['estimate_s'] / 60:.1f} min, {f['estimate_s'] / f['rig_time_s']:.1f}x | "
                     f"{h['median_kpa']:.3f} kPa | {h['p95_kpa']:.3f} kPa |")
    meds = max((res[p]["holdout"]["median_kpa"], p) for p in plants)
    p95s = max((res[p]["holdout"]["p95_kpa"], p) for p in plants)
    ratio = min((res[p]["estimate_s"] / res[p]["rig_time_s"], p) for p in plants)
    return lines + ["", f"Over the {len(plants)} plants: held-out median worst {meds[0]:.3f} kPa ({meds[1]}), p95 worst "
                        f"{p95s[0]:.3f} kPa ({p95s[1]}); the estimated rig time ratio least {ratio[0]:.1f}x ({ratio[1]}).", ""]


def firmware_section():
    exe = find("micropython")
    if not exe:
        return ["## Firmware", "", "(no MicroPython unix port on this platform)", ""]
    out = subprocess.run([str(exe), "tools/bench_firmware.py"], cwd=ROOT, env=dict(os.environ, MICROPYPATH=f"{ROOT}:.frozen"),
                         capture_output=True, text=True, check=True).stdout
    v = dict(line.split(" ", 1) for line in out.splitlines())
    return ["## Firmware on the MicroPython unix port (tools/bench_firmware.py)", "",
            "`MICROPYPATH=.:.frozen micropython tools/bench_firmware.py`: the firmware on a fake machine "
            "(4 channels on I2C sensors, each with a table as large as a fast-plan calibration's: 45 x 61 per "
            "valve, 11.0 KiB), a real clock on this shared host.", "",
            "| figure | value |", "|---|---|",
            f"| RAM after booting 4 channels with tables (gc.mem_alloc) | {int(v['ram_after_boot_bytes']) / 1024:.1f} KiB |",
            f"| cost per loop tick, 4 channels | {v['tick_us_4ch']} us |",
            f"| loop period at a 1 ms tick: median / p99 / max | {v['period_median_us']} / {v['period_p99_us']} / "
            f"{v['period_max_us']} us |",
            f"| pulse timing error (actual - requested) for 20, 37, 100, 250 ms | {v['pulse_error_us']} us |", ""]


def board_cost_section():
    """The firmware tick in x86 instructions and the RP2040 estimate (tools/board_cost.py)."""
    from tools import board_cost

    if not find("micropython"):
        return ["## The tick on a Pico", "", "(no MicroPython unix port on this platform)", ""]
    res = board_cost.measure()
    by_ref = {"steps": res, **{r: board_cost.measure(reference=r) for r in board_cost.REFERENCES if r != "steps"}}
    return ["## The tick on a Pico (tools/board_cost.py)", "",
            "`python tools/board_cost.py`: `Board.step` on a fake machine under the unix port, built as `make flash` "
            "builds it for a board (mpy-cross bytecode, the tick's modules as viper code, here for x64), 1 channel on "
            "an analog sensor, 4 on I2C sensors; the fake plant's own cost subtracted; x86 instructions from "
            f"callgrind (a long run less a short one), and the RP2040 estimate: {res['estimate']} (the bytecode "
            "factor is fitted to the rp2 emulator's figures of issue #23, the viper one read from the code sizes; "
            "tools/board_cost.py gives both).", ""] + board_cost.table(res) + [
            "", "The same per reference (`--reference`): steps every 500 ms (above), a creep in 10 Pa rows every "
            "20 ms, and a triangle with a new value every tick, as a sequence of 1 ms rows or a chirp gives it. "
            "A reference that moves runs the full update of the table controllers and hysteresis on its rows "
            "(inverse-plus's window keeps the rows that fire nothing, once a row follows a row), so the mean tick "
            "rises with the rows' rate; `off` follows no reference:", ""] + board_cost.reference_table(by_ref) + [
            "", "How the tick is built, and how its cost came down from the emulator's 849 / 3237 us (1 / 4 channels "
            "of inverse-plus, before issue #23): docs/firmware.md, \"The tick on a Pico\".", ""]


def vboard_section():
    """Board time per wall second on the virtual board: a fast-plan calibration over its pty, and
    a closed loop (grasp cycles through the host API); the board's own log gives both times."""
    import re

    def run(cmds):
        proc = subprocess.Popen([sys.executable, "-m", "sim.board", "--pty", "--orifice", "0.9"], cwd=ROOT,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        port = proc.stdout.readline().split()[1]
        t0 = time.monotonic()
        for cmd in cmds:
            subprocess.run([sys.executable, *cmd(port)], cwd=ROOT, check=True, capture_output=True)
        wall = time.monotonic() - t0
        proc.terminate()
        err = proc.communicate(timeout=30)[1]
        board_s = float(re.search(r"vboard: ([\d.]+) s of board time", err).group(1))
        return board_s, wall

    with tempfile.TemporaryDirectory() as d:
        cal = run([lambda port: ["host/calibrate.py", "--port", port, "--quiet", "--out", f"{d}/lut.bin"]])
        loop = run([lambda port: ["examples/grasp.py", "--port", port, "--lut", f"{d}/lut.bin", "--plot", f"{d}/g.png"]]
                   * 3)
    lines = ["## The virtual board's speed (python -m sim.board)", "",
             "Board seconds per wall second, from the board's own log (`vboard: ... s of board time in ... s of wall "
             "time`), 0.9 mm, this 2-core machine. Goal: >= 20x, and the default fast plan calibrates over the pty in "
             "<= 3 min.", "", "| run | wall time | board time | board s per wall s |", "|---|---|---|---|",
             f"| `host/calibrate.py --port` (fast plan, at most {FAST_BUDGET} experiments, and 40 held out) | {cal[1]:.0f} s | {cal[0]:.0f} s "
             f"| {cal[0] / cal[1]:.1f}x |",
             f"| `examples/grasp.py --port` x3 (inverse-plus, closed loop) | {loop[1]:.0f} s | {loop[0]:.0f} s | "
             f"{loop[0] / loop[1]:.1f}x |", ""]
    return lines


def zoo_section():
    """Every controller on every (plant, reference) of both zoos, on the seeds fixed here."""
    from sim import zoo

    plants, sigs = zoo.plant_list(ZOO_PLANTS), zoo.signal_list(ZOO_SIGNALS)
    results = zoo.run_all(plants, sigs, zoo.CONTROLLERS, progress=lambda m: print(m, flush=True),
                          noise_seeds=NOISE_SEEDS)
    zoo.plot(results, zoo.CONTROLLERS, ROOT / "results/zoo.png")
    body = zoo.report(results, zoo.CONTROLLERS)
    return ["## Across the zoos (python -m sim.zoo)", "",
            f"Command: `python -m sim.zoo --plants {ZOO_PLANTS} --signals {ZOO_SIGNALS} --noise-seeds {NOISE_SEEDS}`. "
            f"Plants: {', '.join(plants[:len(zoo.BUILTIN_PLANTS)])} and zoo:0 .. zoo:{ZOO_PLANTS - 1}, each on its own "
            f"sensor-noise seed and on seeds {', '.join(str(zoo.NOISE_SEED0 + k) for k in range(1, NOISE_SEEDS))}, "
            f"each of those {NOISE_SEEDS} with its own fast-plan table; a pair's figures are the medians over them. "
            f"References: {', '.join(sigs)}. Plot: results/zoo.png.", ""] + body + [""]


def _held_out(title, n, first, signals, first_signal, note):
    from sim import zoo

    plants = zoo.plant_list(n, (), first)
    sigs = zoo.signal_list(signals, first_signal, paper=False)
    results = zoo.run_all(plants, sigs, zoo.CONTROLLERS, progress=lambda m: print(m, flush=True),
                          noise_seeds=NOISE_SEEDS)
    return [title, "",
            f"Command: `python -m sim.zoo --plants {n} --first-plant {first} --builtin '' --signals {signals} "
            f"--first-signal {first_signal} --no-paper-signals --noise-seeds {NOISE_SEEDS}`. Plants: {plants[0]} .. "
            f"{plants[-1]}, each on {NOISE_SEEDS} noise seeds as above; references: {', '.join(sigs)}. " + note, ""
            ] + zoo.report(results, zoo.CONTROLLERS) + [""]


def held_out_section():
    """The same score on zoo members and reference seeds that no controller change was judged on."""
    return _held_out(
        "## Held out: zoo members and references nobody tuned on (python -m sim.zoo)",
        HELD_PLANTS, HELD_FIRST_PLANT, HELD_SIGNALS, HELD_FIRST_SIGNAL,
        "The controllers were changed and judged on the zoo above, except two rules found on pairs here "
        "(inverse-plus fires no pulse against a creep's rows: held-out zoo:25 on zoo:creep:4 see-sawed; and "
        "it takes a relaxation's extrapolated end only once the next estimate agrees, on walls whose pulses "
        "are not cut: held-out zoo:29 and zoo:20 fired a correction on the first estimate and another back, "
        "docs/controllers.md, \"Where a relaxation ends\"), so the creeps, and the steps' openings, here are "
        "not held out for those rules, and inverse-plus's close_lag_us (5 ms, chosen on the zoo above) was "
        "checked here before it landed (docs/controllers.md, \"The lags\"). A short pulse's share of the 20 ms "
        "pulse's change, carried across the pressures (docs/lut-format.md), was found on zoo:25 on zoo:steps:4 "
        "here and judged on the held-out pulses of all 45 plants' calibrations, so the steps' openings here are "
        "not held out for it either; nor are the chirps for the rule that an aimed pulse's close on its run-on "
        "waits for a second rate (docs/controllers.md), found on zoo:21 on zoo:chirp:4 here. These check that "
        "what was measured there carries over. The second set below is held out for all of them but the "
        "short pulses' share.")


def held_out_2_section():
    """A second held-out set, for the rules that the first one's pairs prompted."""
    return _held_out(
        "## Held out, a second set (python -m sim.zoo)",
        HELD2_PLANTS, HELD2_FIRST_PLANT, HELD2_SIGNALS, HELD2_FIRST_SIGNAL,
        "First run on 2026-12-25, after every rule above had landed: no controller change was found or "
        "judged on these pairs before that run. Changes since are judged on the zoo, and checked on both "
        "held-out sets (the git log says which).")


def plus_section():
    """inverse-plus against the paper's controllers, ablation and drift (also results/PLUS.md)."""
    from sim import plus_report

    seeds = SEEDS[1:]  # the goals on the other plant noise seeds too (1 is the nominal plant's)
    body = plus_report.write(plus_report.run_all(lambda m: None, seeds), ROOT / "results/PLUS.md", seeds)
    return ["#" + line if line.startswith("#") else line for line in body]


# --only: the sections that can be re-run alone, each replacing its own in --out.
SECTIONS = {"board-cost": board_cost_section, "firmware": firmware_section, "vboard": vboard_section,
            "core": core_section, "closed-loop": closed_loop_section, "plans": plans_section,
            "zoo-plans": zoo_plans_section, "held-out-plans": held_out_plans_section,
            "zoo": zoo_section, "held-out": held_out_section, "held-out-2": held_out_2_section,
            "plus": plus_section}


def replace_section(text, section):
    """text with the section whose heading is section's first line replaced by section."""
    lines = text.split("\n")
    if section[0] not in lines:
        raise SystemExit(f"error: no section {section[0]!r} in the file to replace it in")
    a = lines.index(section[0])
    b = next((k for k in range(a + 1, len(lines)) if lines[k].startswith("## ")), len(lines))
    return "\n".join(lines[:a] + section + lines[b:])


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="BENCHMARKS.md")
    ap.add_argument("--quick", action="store_true", help="skip the calibration-plan comparison (minutes)")
    ap.add_argument("--only", choices=sorted(SECTIONS),
                    help="re-run one section and replace it in --out, the rest as it was")
    args = ap.parse_args()
    if args.only:
        out = Path(args.out)
        if not out.is_file():
            raise SystemExit(f"error: {out}: no such file to replace a section in (run without --only first)")
        section = SECTIONS[args.only]()  # minutes: read the file after, so another run's section stays
        out.write_text(replace_section(out.read_text(), section))
        print(f"wrote the {args.only} section of {out}")
        return
    lines = [
        "# Benchmarks",
        "",
        "Produced by `make bench` (`python tools/bench.py --out BENCHMARKS.md`; `--only SECTION` re-runs one "
        "section in place, as the git log says). Medians of "
        f"{REPEATS} repeats; {platform.python_implementation()} {platform.python_version()}, "
        f"{platform.machine()}, 2 shared cores. Re-run it rather than trusting old figures.",
        "",
        "## Plant alone (sim/plant.py), 1 ms tick, one core",
        "",
        "| plant | simulated s per wall s | goal |",
        "|---|---|---|",
    ]
    for d in (0.35, 0.6, 0.9):
        speed = plant_speed(f"paper-{d}")
        lines.append(f"| paper-{d} | {speed:.0f}x real time | >= 100x |")
        print(lines[-1], flush=True)
    zoo_speeds = sorted((plant_speed(f"zoo:{n}", sim_s=5.0), n) for n in range(ZOO_PLANTS))
    lines.append(f"| zoo:0 .. zoo:{ZOO_PLANTS - 1}, the slowest (zoo:{zoo_speeds[0][1]}) | {zoo_speeds[0][0]:.0f}x real "
                 f"time (median {statistics.median(v for v, _ in zoo_speeds):.0f}x) | >= 100x |")
    print(lines[-1], flush=True)
    lines.append("")
    lines += core_section()
    print("\n".join(lines[-12:]), flush=True)
    lines += closed_loop_section()
    lines += firmware_section()
    lines += board_cost_section()
    lines += vboard_section()
    print("\n".join(lines[-20:]), flush=True)
    if not args.quick:
        lines += plans_section()
        lines += zoo_plans_section()
        lines += held_out_plans_section()
        lines += zoo_section()
        lines += held_out_section()
        lines += held_out_2_section()
    lines += plus_section()
    Path(args.out).write_text("\n".join(lines) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()

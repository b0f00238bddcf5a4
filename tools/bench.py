"""`make bench`: speed figures, written to BENCHMARKS.md.

Every figure is a median over repeats on this (shared, noisy) machine, and each is given beside
a baseline measured in the same run where the brief asks for a ratio.
"""

import argparse
import platform
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from sim.plant import Plant  # noqa: E402

REPEATS = 5


def median_time(fn, repeats=REPEATS):
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def plant_speed(orifice, sim_s=20.0, dt=1e-3):
    """Simulated seconds per wall second for the plant alone, 1 ms tick, a pulse pattern."""
    plant = Plant(orifice)
    n = int(sim_s / dt)

    def run():
        plant.reset(20.0)
        for i in range(n):
            phase = (i // 300) % 4
            plant.step(dt, phase == 0, phase == 2)

    return sim_s / median_time(run)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="BENCHMARKS.md")
    args = ap.parse_args()
    lines = [
        "# Benchmarks",
        "",
        "Produced by `make bench` (`python tools/bench.py --out BENCHMARKS.md`). Medians of "
        f"{REPEATS} repeats; {platform.python_implementation()} {platform.python_version()}, "
        f"{platform.machine()}, 2 shared cores. Re-run it rather than trusting old figures.",
        "",
        "## Plant alone (sim/plant.py), 1 ms tick, one core",
        "",
        "| plant | simulated s per wall s | goal |",
        "|---|---|---|",
    ]
    for d in (0.35, 0.6, 0.9):
        speed = plant_speed(d)
        lines.append(f"| paper-{d} | {speed:.0f}x real time | >= 100x |")
        print(lines[-1], flush=True)
    Path(args.out).write_text("\n".join(lines) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()

"""`make demo`: the main job against the simulated rig.

For now it measures the simulated rig against the paper's physical facts for each orifice,
prints the comparison and writes results/PLANT.md with dead-zone plots.  The calibration and
closed-loop comparison join it as they land.
"""

import sys
import time
from pathlib import Path

from sim import characterize as ch
from sim.plant import Plant, available_orifices

RESULTS = Path("results")
PAPER_TABLE_I = {"0.35": (1.38, 0.62), "0.6": (7.74, 3.47), "0.9": (14.42, 6.56)}


def main():
    RESULTS.mkdir(exist_ok=True)
    rows = []
    t0 = time.monotonic()
    orifices = available_orifices()
    for i, d in enumerate(orifices, 1):
        print(f"[{i}/{len(orifices)}] characterising the {d} mm rig ...", flush=True)
        rep = ch.report(Plant(float(d)))
        ch.plot_report(rep, RESULTS / f"plant-{d}.png", f"paper-{d} mm")
        infl, defl = rep["table_i_kpa"]["inflation"], rep["table_i_kpa"]["deflation"]
        dz = rep["dead_zone_kpa"]
        mid = min(v for p, v in zip(dz["pressures_kpa"], dz["inflation"]) if 15 <= p <= 45)
        pi, pd = PAPER_TABLE_I.get(d, (float("nan"),) * 2)
        rows.append(f"| {d} mm | {infl:.2f} ({pi}) | {defl:.2f} ({pd}) | {rep['rise_10_90_s']:.3f} | "
                    f"{rep['min_pulse_from_0_kpa']:.2f} | {mid:.2f} | {rep['relaxation_kpa']['inflation']:.2f} / "
                    f"{rep['relaxation_kpa']['deflation']:.2f} |")
    table = "\n".join([
        "| orifice | Table I inflation, kPa (paper) | deflation (paper) | 10-90 % rise, s (paper 0.19 at 0.9) "
        "| 20 ms from 0 kPa, kPa (paper 1.60 at 0.35) | smallest 20 ms inflation in 15-45 kPa | "
        "relaxation after 50 ms, infl / defl, kPa |",
        "|---|---|---|---|---|---|---|",
        *rows,
    ])
    (RESULTS / "PLANT.md").write_text(
        "# The simulated rig against the paper\n\nMade by `make demo` (`python -m sim.demo`).\n\n"
        + table + "\n\nDead-zone plots: `results/plant-*.png`.\n")
    print()
    print(table)
    print(f"\nwrote results/PLANT.md and results/plant-*.png in {time.monotonic() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())

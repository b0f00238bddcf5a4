"""Closed loop on CPython: a plant, one of the shared/ controllers, and the board's integer view.

The controller sees what a board would: integer Pa from the sensed kPa, integer reference Pa
and a microsecond tick count (``shared.compat.ticks_add``, wrapping at 2**30).  Every tick is
recorded; ``--trace`` files let ``tools/replay.py`` feed the same inputs through the same code
on MicroPython and compare the outputs tick by tick.
"""

import json

from shared.compat import ticks_add
from shared.valves import CHARGE, DISCHARGE
from sim.timed import TimedValves

TRACE_FORMAT = "pneu-trace/1"


def to_pa(kpa):
    return int(round(kpa * 1000.0))


class Trace:
    """Writes a trace: one JSON header line, then ``now_us p_pa ref_pa out [supply_pa]`` per tick."""

    def __init__(self, path, controller, cfg, lut_blob=None):
        self.f = open(path, "w")
        header = {"format": TRACE_FORMAT, "controller": controller, "config": cfg,
                  "lut_hex": lut_blob.hex() if lut_blob else None}
        self.f.write(json.dumps(header) + "\n")

    def tick(self, now_us, p_pa, ref_pa, out, supply_pa=None):
        extra = "" if supply_pa is None else f" {supply_pa}"
        self.f.write(f"{now_us} {p_pa} {ref_pa} {out}{extra}\n")

    def close(self):
        self.f.close()


def run(plant, controller, reference, duration_s, p0_kpa, dt_s=1e-3, trace=None):
    """Run the loop; ``reference(t_s) -> kPa``.  Returns per-tick lists (t, ref, p, sensed, valves).

    The plant starts settled at p0_kpa.  Each tick: sense, decide, then apply the valves for one
    plant step, as a board's loop would; a pulse that the controller's pulse timer starts ends on
    its microsecond, as a board's one-shot timer ends it (sim/timed.py).
    """
    plant.reset(p0_kpa)
    n = int(round(duration_s / dt_s))
    dt_us = int(round(dt_s * 1e6))
    out = {"t": [], "ref": [], "p": [], "sensed": [], "charge": [], "discharge": []}
    sensed = p0_kpa
    now = 0
    has_true = hasattr(plant, "true_kpa")
    valves = TimedValves()
    if getattr(controller, "timer", None) is not None:
        controller.timer.hw = valves.hw
    feed_supply = hasattr(plant, "sensed_supply_kpa") and hasattr(controller, "supply_pa")
    for k in range(n):
        t = k * dt_s
        ref = reference(t)
        p_pa, ref_pa = to_pa(sensed), to_pa(ref)
        if feed_supply:
            controller.supply_pa = to_pa(plant.sensed_supply_kpa)
        bits = controller.update(now, p_pa, ref_pa)
        if trace:
            trace.tick(now, p_pa, ref_pa, bits, controller.supply_pa if feed_supply else None)
        charge, discharge = bool(bits & CHARGE), bool(bits & DISCHARGE)
        if valves.valve or valves.spent:  # a timed pulse runs, or has just ended
            sensed = valves.step(plant, dt_us, bits & (CHARGE | DISCHARGE))
        else:
            sensed = plant.step(dt_s, charge, discharge)
        out["t"].append(t + dt_s)
        out["ref"].append(ref)
        out["p"].append(plant.true_kpa if has_true else sensed)
        out["sensed"].append(sensed)
        out["charge"].append(charge)
        out["discharge"].append(discharge)
        now = ticks_add(now, dt_us)
    return out


def thinned(run, step=5):
    """Every step-th record of a run, enough for a plot (a 1 ms loop gives 5 ms points)."""
    return {k: v[::step] for k, v in run.items()}

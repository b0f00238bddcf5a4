"""Tune the pid-pwm baseline once per plant, by a documented search, and store the result.

    python -m sim.tune [--orifice D | --plant SPEC --plant-args JSON]

The search: every (kp, ki, kd) of the grid below runs a tuning signal that is none of the test
signals (steps 10 -> 30 -> 20 -> 45 -> 15 -> 25 kPa, 3 s each, from 10 kPa settled); the gains
with the lowest RMSE win.  Gains are duty fraction per kPa (kp), per kPa s (ki) and per kPa/s
(kd).  The built-in orifices' results live in sim/tuning.json; other plants are tuned on demand.
"""

import argparse
import itertools
import json
from pathlib import Path

from sim import loop, metrics
from sim.pidpwm import PidPwm
from sim.plugin import add_plant_options, make_plant, plant_from_args, plant_name
from sim.signals import Signal, _held

TUNING_FILE = Path(__file__).resolve().parent / "tuning.json"
KP = (0.02, 0.05, 0.1, 0.2, 0.4)
KI = (0.0, 0.02, 0.1, 0.3)
KD = (0.0, 0.005, 0.02)


def tuning_signal():
    refs = (10.0, 30.0, 20.0, 45.0, 15.0, 25.0)
    steps = [(3.0 * k, 3.0 * k + 3.0, r) for k, r in enumerate(refs)]
    return Signal("pid-tuning", 18.0, 10.0, steps, fn=_held(steps))


def tune(plant):
    sig = tuning_signal()
    best = None
    for kp, ki, kd in itertools.product(KP, KI, KD):
        run = loop.run(plant, PidPwm(kp, ki, kd), sig, sig.duration_s, sig.p0_kpa)
        err = metrics.rmse(run["ref"], run["p"])
        if best is None or err < best["rmse_kpa"]:
            best = {"kp": kp, "ki": ki, "kd": kd, "rmse_kpa": round(err, 4)}
    return best


def stored(key):
    if TUNING_FILE.exists():
        return json.loads(TUNING_FILE.read_text()).get(key)
    return None


def gains_for(key, orifice=None, spec=None, args=None):
    """Stored gains for a plant key, tuning (and, for built-in plants, storing) them if absent."""
    g = stored(key)
    if g is None:
        g = tune(make_plant(orifice, spec, args))
    return g


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m sim.tune", description=__doc__.split("\n\n")[0])
    add_plant_options(ap)
    a = ap.parse_args(argv)
    g = tune(plant_from_args(a))
    key = plant_name(a.orifice, a.plant)
    data = json.loads(TUNING_FILE.read_text()) if TUNING_FILE.exists() else {}
    data[key] = g
    TUNING_FILE.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n")
    print(f"{key}: {g} -> {TUNING_FILE}")


if __name__ == "__main__":
    main()

"""Closed-loop evaluation of one controller on one test signal (the paper's Sec. VI).

    python -m sim.evaluate --controller inverse --signal large-step --orifice 0.9 --json
    python -m sim.evaluate --controller hysteresis --signal ref.csv --plant my.py:Rig

Controllers: hysteresis (Table I bands; on a plug-in plant, measured the way the paper did),
inverse (the paper's; without --lut it first calibrates the plant it is given), pid-pwm (PID
driving 40 Hz PWM, gains from sim/tuning.json), oracle (step signals: the one pulse per step
that settles exactly on the target: the physical limit).  Plant tick and sensing are 1 ms.
"""

import argparse
import functools
import json
import sys
from pathlib import Path

from shared.controllers import config, make
from shared.hysteresis import TABLE_I_BANDS_PA
from shared.inverse_plus import DEFAULT, parse_opts
from shared.lut import Lut
from sim import loop, metrics, oracle, signals
from sim.cache import cached, plant_files, reach
from sim.plugin import (PlantSpecError, add_plant_options, canonical, die, make_plant, nominal_orifice, paper_orifice,
                        plant_name)

CONTROLLERS = ("hysteresis", "inverse", "inverse-plus", "pid-pwm", "oracle")
TABLE_CONTROLLERS = ("inverse", "inverse-plus")  # they run on the plant's own fast-plan table
CALIBRATION_ROOTS = ("host/plans.py", "host/invert.py", "host/rig.py")  # the sweep, from plan to blob
DT_S = 1e-3


def bands_for(orifice, spec, args, override=None):
    """(inflation, deflation) hysteresis bands in Pa: Table I on the paper's rig (``paper-D`` and
    ``slow-wall-D``), measured the paper's way on any other plant."""
    if override:
        return override
    d = paper_orifice(orifice, spec)
    if d is not None and round(d * 1000) in TABLE_I_BANDS_PA:
        return TABLE_I_BANDS_PA[round(d * 1000)]
    from sim.characterize import table_i_bands

    infl, defl = table_i_bands(make_plant(orifice, spec, args))
    return int(round(infl * 1000)), int(round(defl * 1000))


@functools.lru_cache(maxsize=None)
def calibration_code():
    """The files a calibration's table is keyed by: every one the sweep's modules reach by import."""
    return tuple(sorted(set().union(*(reach(f) for f in CALIBRATION_ROOTS))))


def calibrated_lut(orifice, spec, args, log=None):
    """A fast-plan calibration of this very plant, in-process, cached under results/cache (the key
    covers the calibration code and the plant's files as well as its arguments)."""
    orifice, spec = canonical(orifice, spec)

    def calibrate():
        from host.invert import InversionError, build_blob
        from host.plans import make_plan, t_max_for
        from host.rig import SimRig

        if log:
            log(f"calibrating {plant_name(orifice, spec)} in-process (fast plan) ...")
        rig = SimRig(orifice, spec, args)
        t_max = t_max_for(nominal_orifice(orifice, spec))
        plan = make_plan("fast", t_max)
        samples = []
        while (req := plan.next_request(samples)) is not None:
            samples.append(rig.experiment(req.valve, req.on_us, req.target_pa))
        meta = {"plant": plant_name(orifice, spec), "plan": "fast", "supply_kpa": rig.info()["supply_kpa"]}
        try:
            return build_blob(samples, t_max, {k: v for k, v in meta.items() if v != ""})[0]
        except InversionError as e:  # the plant's own fault, reported as one line where it was named
            raise PlantSpecError(f"{plant_name(orifice, spec)}: no table from its calibration: {e}") from None

    return cached("lut", "bin", calibration_code() + tuple(plant_files(spec)), [orifice, spec, args or ""], calibrate)


def evaluate(controller, signal, orifice=0.9, spec=None, args=None, lut_blob=None, bands=None, trace_path=None,
             log=None, plus_opts=DEFAULT, ss_after_pulses=0):
    """Run one closed loop; returns (metrics dict, run records)."""
    orifice, spec = canonical(orifice, spec)
    sig = signals.get(signal) if isinstance(signal, str) else signal
    plant = make_plant(orifice, spec, args)
    if controller == "oracle":
        run = oracle.run(plant, sig, DT_S)
        return metrics.summary(run, sig), run
    cfg_over = {"max_pa": 110000, "max_on_us": 6000000}
    blob = None
    if controller == "hysteresis":
        b_infl, b_defl = bands_for(orifice, spec, args, bands)
        cfg = config(dict(cfg_over, band_infl_pa=b_infl, band_defl_pa=b_defl))
        ctl = make("hysteresis", cfg)
    elif controller in TABLE_CONTROLLERS:
        blob = lut_blob if lut_blob is not None else calibrated_lut(orifice, spec, args, log)
        cfg = config(dict(cfg_over, plus_opts=plus_opts) if controller == "inverse-plus" else cfg_over)
        # inverse-plus adapts its table in place: give it a copy, never the caller's blob
        ctl = make(controller, cfg, Lut(bytearray(blob)))
    elif controller == "pid-pwm":
        from sim.pidpwm import PidPwm
        from sim.tune import gains_for

        g = gains_for(plant_name(orifice, spec), orifice, spec, args)
        ctl, cfg = PidPwm(g["kp"], g["ki"], g["kd"]), None
    else:
        raise ValueError(f"unknown controller {controller!r}")
    trace = loop.Trace(trace_path, controller, cfg, blob) if trace_path and cfg else None
    try:
        run = loop.run(plant, ctl, sig, sig.duration_s, sig.p0_kpa, DT_S, trace)
    finally:
        if trace:
            trace.close()
    return metrics.summary(run, sig, ss_after_pulses), run


def plot_run(run, path, title):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, av) = plt.subplots(2, 1, figsize=(10, 4.8), sharex=True, gridspec_kw={"height_ratios": [4, 1]})
    ax.plot(run["t"], run["ref"], "k--", lw=1, label="reference")
    ax.plot(run["t"], run["p"], lw=1.2, label="pressure")
    ax.set_ylabel("kPa")
    ax.legend(loc="upper right")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    av.step(run["t"], [1 if c else 0 for c in run["charge"]], where="post", lw=0.8, label="charge")
    av.step(run["t"], [-1 if d else 0 for d in run["discharge"]], where="post", lw=0.8, label="discharge")
    av.set_yticks([-1, 0, 1])
    av.set_xlabel("time (s)")
    av.legend(loc="upper right", fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m sim.evaluate", description=__doc__.split("\n\n")[0])
    ap.add_argument("--controller", required=True, choices=CONTROLLERS)
    ap.add_argument("--signal", required=True, help="large-step | small-step | dynamic | FILE.csv (t_s,ref_kpa)")
    add_plant_options(ap)
    ap.add_argument("--lut", help="LUT blob for inverse(-plus), e.g. calibrated on another plant "
                    "(default: calibrate this plant first)")
    ap.add_argument("--plus-opts", default="default", help="inverse-plus refinements: default "
                    "(residual,adapt,supply,aim) | all | none | residual,track,adapt,supply,economy,aim | "
                    "-name,... (all but those)")
    ap.add_argument("--repeat", type=int, default=1, help="run a step signal N times over (drift studies)")
    ap.add_argument("--ss-after-pulses", type=int, default=0, metavar="N",
                    help="SS RMSE only over samples after the Nth valve opening")
    ap.add_argument("--bands", help="hysteresis bands INFL,DEFL in kPa (default: Table I)")
    ap.add_argument("--json", action="store_true", help="print one JSON object of metrics")
    ap.add_argument("--plot", metavar="FILE.png", help="draw reference, pressure and valve states")
    ap.add_argument("--trace", metavar="FILE", help="record every controller input and output (tools/replay.py)")
    a = ap.parse_args(argv)
    try:
        sig = signals.get(a.signal)
        if a.repeat != 1:
            sig = signals.repeat(sig, a.repeat)
    except ValueError as e:
        die(str(e))
    try:
        plus_opts = parse_opts(a.plus_opts)
    except ValueError as e:
        die(f"--plus-opts {e}")
    if a.controller == "oracle" and not sig.is_step:
        die("the oracle is defined for step signals only")
    bands = None
    if a.bands:
        try:
            bi, bd = (float(x) for x in a.bands.split(","))
            if bi <= 0 or bd <= 0:
                raise ValueError
        except ValueError:
            die(f"--bands {a.bands!r}: expected two positive numbers INFL,DEFL in kPa")
        bands = (int(bi * 1000), int(bd * 1000))
    blob = None
    if a.lut:
        try:
            blob = Path(a.lut).read_bytes()
            Lut(blob)
        except OSError as e:
            die(f"--lut {a.lut}: cannot read ({e.strerror})")
        except ValueError as e:
            die(f"--lut {a.lut}: {e}")
    if a.trace and a.controller in ("oracle", "pid-pwm"):
        die("--trace records the shared/ controllers (hysteresis, inverse, inverse-plus)")
    try:
        res, run = evaluate(a.controller, sig, a.orifice, a.plant, a.plant_args or None, blob, bands, a.trace,
                            log=lambda m: print(m, file=sys.stderr), plus_opts=plus_opts,
                            ss_after_pulses=a.ss_after_pulses)
    except PlantSpecError as e:
        die(str(e))
    if a.plot:
        plot_run(run, a.plot, f"{a.controller} on {sig.name} ({plant_name(a.orifice, a.plant)})")
    if a.json:
        print(json.dumps(res))
    else:
        print(" ".join(f"{k}={v:.3f}" if isinstance(v, float) else f"{k}={v}" for k, v in res.items()))


if __name__ == "__main__":
    main()

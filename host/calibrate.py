"""Calibrate a valve channel and write its LUT blob (paper Sec. III-B, IV-B).

    python host/calibrate.py --port /dev/ttyACM0 [--channel N] [--out lut.bin]
    python host/calibrate.py --sim [--orifice D | --plant SPEC --plant-args JSON]

Runs a plan of settled-pulse experiments on the rig, keeps every raw sample on disk as it
goes (``--raw``; ``--resume`` continues an interrupted sweep), inverts them into the two
uniform tables, writes the blob, then checks it on held-out random pulses.
"""

import argparse
import json
import os
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from host import holdout  # noqa: E402
from host.invert import InversionError, build_blob  # noqa: E402
from host.plans import FAST_BUDGET, RIG_TIME_RATIO, make_plan, t_max_for  # noqa: E402
from host.samples import SampleLog, SamplesError  # noqa: E402
from shared.lut import Lut  # noqa: E402
from shared.valves import CHARGE  # noqa: E402
from sim.plugin import PlantSpecError, add_plant_options, die  # noqa: E402

SUPPLY_RANGE_KPA = (30.0, 120.0)


class Progress:
    """A one-line progress bar on stderr: experiments, rig time done and an estimate of the rest."""

    def __init__(self, label, quiet=False):
        self.label, self.quiet = label, quiet
        self.tty = sys.stderr.isatty()
        self.last = 0.0

    def show(self, done, remaining, rig_s):
        if self.quiet:
            return
        now = time.monotonic()
        total = done + remaining
        if self.tty and now - self.last < 0.1 and remaining:
            return
        if not self.tty and now - self.last < 5.0 and remaining:
            return
        self.last = now
        frac = done / total if total else 1.0
        bar = "#" * int(30 * frac) + "." * (30 - int(30 * frac))
        per = rig_s / done if done else 0.0
        line = (f"{self.label} [{bar}] {done}/{total}  rig time {fmt_s(rig_s)} done, "
                f"~{fmt_s(per * remaining)} to go")
        print(("\r" + line) if self.tty else line, end="" if self.tty else "\n", file=sys.stderr, flush=True)

    def end(self):
        if not self.quiet and self.tty:
            print(file=sys.stderr)


def fmt_s(s):
    return f"{int(s // 60)}m{int(s % 60):02d}s" if s >= 60 else f"{s:.1f}s"


def make_rig(args):
    if args.sim:
        from host.rig import SimRig

        try:
            return SimRig(args.orifice, args.plant, args.plant_args)
        except PlantSpecError as e:
            die(str(e))
    from host.link import LinkError, SerialRig

    try:
        return SerialRig(args.port, channel=args.channel)
    except LinkError as e:
        die(str(e))


def parse_args(argv):
    ap = argparse.ArgumentParser(prog="host/calibrate.py", description=__doc__.split("\n\n")[0])
    where = ap.add_mutually_exclusive_group(required=True)
    where.add_argument("--port", help="serial port of a board running our firmware (real or virtual)")
    where.add_argument("--sim", action="store_true", help="calibrate a simulated plant in-process")
    add_plant_options(ap)
    ap.add_argument("--channel", type=int, default=0, help="board channel to calibrate (default 0)")
    ap.add_argument("--plan", choices=("fast", "paper"), default="fast", help="experiment plan (default fast)")
    ap.add_argument("--out", default="lut.bin", help="LUT blob to write (default lut.bin)")
    ap.add_argument("--raw", help="raw samples CSV (default: next to --out, .csv)")
    ap.add_argument("--resume", action="store_true", help="continue the sweep recorded in --raw")
    ap.add_argument("--budget", type=int, help=f"at most this many experiments (fast plan; default: {FAST_BUDGET}, or "
                    f"1/{RIG_TIME_RATIO:g} of the paper plan's rig time estimated on the rig, whichever comes first)")
    ap.add_argument("--timeout", type=float, default=90.0, help="seconds to wait for one experiment (--port)")
    ap.add_argument("--install", action="store_true", help="upload the new table to the board (--port only)")
    ap.add_argument("--t-max", type=float, help="valve maximum on-time, s (default: the paper's for the orifice)")
    ap.add_argument("--holdout", type=int, default=40, help="random held-out pulses to check the table (default 40)")
    ap.add_argument("--holdout-max-ms", type=float, metavar="MS",
                    help="longest held-out pulse (default: as far as the table reaches), to compare plans on one range")
    ap.add_argument("--seed", type=int, default=1, help="seed of the held-out pulses")
    ap.add_argument("--plot", metavar="DIR", help="write lut.png (Fig. 5 style) and forward.png there")
    ap.add_argument("--json", action="store_true", help="print a JSON summary on stdout")
    ap.add_argument("--quiet", action="store_true", help="no progress bar")
    args = ap.parse_args(argv)
    if args.install and not args.port:
        ap.error("--install needs --port (a board to install the table on)")
    return args


def main(argv=None):
    args = parse_args(argv)
    out = Path(args.out)
    raw = Path(args.raw) if args.raw else out.with_suffix(".csv")
    for path in (out, raw):  # before the sweep, not after it: its samples must have a place to go
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            die(f"{path}: cannot make its directory ({e.strerror})")
    rig = make_rig(args)
    info = rig.info()
    orifice = info.get("orifice_mm") or (None if args.plant else args.orifice)
    t_max_us = int(args.t_max * 1e6) if args.t_max else t_max_for(orifice)
    plan = make_plan(args.plan, t_max_us, args.budget)
    meta = {"plan": plan.name, "channel": args.channel, "t_max_us": t_max_us,
            "date": datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"), **info}
    try:
        log = SampleLog(raw, meta, resume=args.resume)
    except SamplesError as e:
        die(str(e))
    meta = log.meta
    if log.samples:
        rig.resume_from(log.samples[-1])
    bar = Progress(f"calibrating ({plan.name})", args.quiet)
    rig_s = sum(s.rig_ms for s in log.samples) / 1000.0
    try:
        while True:
            req = plan.next_request(log.samples)
            if req is None:
                break
            bar.show(len(log.samples), plan.remaining(log.samples), rig_s)
            sample = rig.experiment(req.valve, req.on_us, req.target_pa)
            log.add(sample)
            rig_s += sample.rig_ms / 1000.0
    except KeyboardInterrupt:
        bar.end()
        die(f"interrupted: {len(log.samples)} experiments saved in {raw}; --resume continues", 130)
    except Exception as e:  # a rig that fails mid-sweep (timeout, disconnect) must not lose the data
        bar.end()
        die(f"{e}; {len(log.samples)} experiments saved in {raw}; --resume continues", 1)
    finally:
        log.close()
    bar.show(len(log.samples), 0, rig_s)
    bar.end()

    supply = meta.get("supply_kpa", "")
    if supply and not SUPPLY_RANGE_KPA[0] <= float(supply) <= SUPPLY_RANGE_KPA[1]:
        die(f"supply pressure {supply} kPa is outside {SUPPLY_RANGE_KPA[0]:g}-{SUPPLY_RANGE_KPA[1]:g} kPa; "
            f"no table written (raw data kept in {raw})", 1)
    blob_meta = {k: meta[k] for k in ("rig", "plant", "plant_args", "orifice_mm", "supply_kpa", "firmware",
                                      "plan", "channel", "date") if meta.get(k, "") != ""}
    try:
        blob, tables = build_blob(log.samples, t_max_us, blob_meta)
    except InversionError as e:
        die(f"{e}; no table written (raw data kept in {raw})", 1)
    tmp = out.with_suffix(out.suffix + ".tmp")
    tmp.write_bytes(blob)
    os.replace(tmp, out)
    lut = Lut(blob)

    summary = {"out": str(out), "raw": str(raw), "plan": plan.name, "experiments": len(log.samples),
               "rig_time_s": round(rig_s, 1), "blob_bytes": len(blob), "settle_ms": lut.header["settle_ms"],
               "along_trajectory": [("charge" if t.valve == CHARGE else "discharge") for t in tables
                                    if t.along_trajectory]}
    if args.holdout > 0:
        hbar = Progress("held-out check", args.quiet)
        cap = None if args.holdout_max_ms is None else int(args.holdout_max_ms * 1000)
        results = holdout.run(rig, lut, args.holdout, args.seed,
                              progress=lambda d, n, rig: hbar.show(d, n - d, rig), t_max_us=cap)
        hbar.end()
        summary["holdout"] = holdout.summary_kpa(results)
    if args.plot:
        from host.plots import plot_calibration

        summary["plots"] = [str(p) for p in plot_calibration(lut, tables, args.plot, info.get("plant", ""))]
    if args.install:
        summary["installed"] = rig.install(blob)
    rig.close()
    if args.json:
        print(json.dumps(summary))
    else:
        h = summary.get("holdout")
        acc = f", held-out |error| median {h['median_kpa']:.2f} kPa, p95 {h['p95_kpa']:.2f} kPa" if h else ""
        along = " and ".join(summary["along_trajectory"]) or "neither valve"
        print(f"wrote {out} ({len(blob)} bytes) from {summary['experiments']} experiments in "
              f"{fmt_s(rig_s)} of rig time{acc}; long pulses timed along the trajectory: {along}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

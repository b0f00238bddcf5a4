"""Inject each fault into a virtual board and measure how the firmware copes: RELIABILITY.md.

    python tools/reliability.py [--out RELIABILITY.md]

Per fault: a virtual 0.9 mm board (firmware in the MicroPython unix port) holds 30 kPa with the
hysteresis controller under a 60 kPa limit; the fault strikes at 5 s of plant time; telemetry
at 500 Hz gives the detection time and what the valves did; the supervisor gives the true peak
pressure; READ and CLEAR show the fault reported and latched.
"""

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from host.link import Link, LinkError  # noqa: E402
from sim.faults import KINDS  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
FAULT_AT_S = 5.0
LIMIT_KPA = 60.0
TABLE_I_20MS_KPA = 14.42  # 0.9 mm inflation: the allowed overshoot of the limit


def config(i2c):
    cfg = json.loads((ROOT / "firmware/config.json").read_text())
    cfg["limits"]["max_kpa"] = LIMIT_KPA
    ch = cfg["channels"][0]
    ch["controller"] = "hysteresis"
    if i2c:
        ch["sensor"] = {"type": "i2c", "bus": 0, "address": 40, "range_kpa": 103.421}
    return cfg


def scenario(kind):
    tmp = Path(tempfile.mkdtemp(prefix="pneu-rel-"))
    cfg_path = tmp / "config.json"
    cfg_path.write_text(json.dumps(config(kind.startswith("i2c"))))
    proc = subprocess.Popen([sys.executable, "-m", "sim.board", "--pty", "--orifice", "0.9", "--config", str(cfg_path),
                             "--fault", kind, "--fault-at", str(FAULT_AT_S)], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    port = proc.stdout.readline().split()[1]
    res = {"fault": kind}
    try:
        link = Link(port, timeout_s=10)
        link.request("SET 0 30000")
        link.request("STREAM 500")
        detected = after = None
        rows = []
        while True:
            f = link.telemetry(10)
            if f is None:
                break
            t, bits, v = int(f["t_ms"]), int(f["f0"]) & ~8, int(f["v0"])
            rows.append((t, int(f["p0"]), v, bits))
            if detected is None and bits and t >= FAULT_AT_S * 1000 - 50:
                detected = t
            if detected is not None and after is None and t >= detected + 50:
                after = v
            if t > (FAULT_AT_S + 4) * 1000:
                break
        link.request("STREAM 0")
        read1 = link.request("READ 0")["fault"]
        read2 = link.request("READ 0")["fault"]
        res.update(detected_ms=None if detected is None else detected - FAULT_AT_S * 1000,
                   valves_after={0: "closed", 1: "charging", 2: "venting"}.get(after, "-"),
                   reported=read1, latched=read1 == read2 and read1 not in ("none", "nolut"))
        link.close()
    except LinkError as e:
        res["error"] = str(e)
    finally:
        proc.terminate()
        _, err = proc.communicate(timeout=20)
    peak = [ln for ln in err.splitlines() if "true peak" in ln]
    res["peak_kpa"] = float(peak[-1].split("true peak ")[1].split()[0]) if peak else None
    return res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="RELIABILITY.md")
    ap.add_argument("--only", nargs="*", choices=sorted(KINDS))
    args = ap.parse_args(argv)
    rows = []
    for kind in args.only or KINDS:
        r = scenario(kind)
        rows.append(r)
        print(json.dumps(r), flush=True)
    lines = ["# Reliability", "", "Produced by `python tools/reliability.py` (each row: `python -m sim.board --pty "
             "--orifice 0.9 --config <60 kPa limit, hysteresis> --fault KIND --fault-at 5`, then 500 Hz telemetry).",
             "", f"Limit {LIMIT_KPA:g} kPa; allowed overshoot {TABLE_I_20MS_KPA} kPa (Table I, 0.9 mm). Detection is "
             "plant time from the fault to the first telemetry line that carries a fault bit (2 ms resolution).", "",
             "| fault | what it does | detected after | valves then | reported (READ) | latched | true peak after it |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        det = "not detected" if r.get("detected_ms") is None else f"{r['detected_ms']:.0f} ms"
        lines.append(f"| {r['fault']} | {KINDS[r['fault']]} | {det} | {r.get('valves_after', '-')} | "
                     f"{r.get('reported', r.get('error', '-'))} | {'yes' if r.get('latched') else 'no'} | "
                     f"{'-' if r.get('peak_kpa') is None else '%.1f kPa' % r['peak_kpa']} |")
    lines += ["", "Reading the table: sensor faults are caught within a tick (goal <= 20 ms) and close the valves; "
              "a charge valve stuck open is caught as a reading that venting cannot move, and vented, so the "
              "pressure stays under the limit. A stall is flagged by the 10 ms timer guard; on the virtual board "
              "the guard only runs when the loop resumes, so its figure is the stall's length (on a board the "
              "hardware timer fires during it, after 100 ms). Not detected yet: a frozen reading while no valve "
              "works (nothing to compare against), a slow leak to atmosphere and a lost supply (the controller "
              "just pulses again), and a power loss (the board reboots with its valves closed; there is nothing "
              "to latch). A noisy sensor is flagged, but as a leak.", ""]
    Path(args.out).write_text("\n".join(lines) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()

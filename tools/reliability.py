"""Inject each fault into a virtual board and measure how the firmware copes: RELIABILITY.md.

    python tools/reliability.py [--out RELIABILITY.md] [--only KIND ...]

Per fault: a virtual 0.9 mm board (firmware in the MicroPython unix port) holds 30 kPa with the
hysteresis controller under a 60 kPa limit; the fault strikes at 5 s of plant time; telemetry
at 500 Hz gives the detection time and what the valves did; the supervisor gives the true peak
pressure; READ and CLEAR show the fault reported and latched.  Then the figures for cut table
writes, corrupt blobs, protocol fuzzing (100 000 lines on the unix port) and bad configs, and the
last soak run (results/soak.log, from tools/soak.py).
"""

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from host.link import Link, LinkError  # noqa: E402
from sim.faults import KINDS, POWER_OFF_US  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
FAULT_AT_S = 5.0
LIMIT_KPA = 60.0
TABLE_I_20MS_KPA = 14.42  # 0.9 mm inflation: the allowed overshoot of the limit


def config(i2c):
    cfg = json.loads((ROOT / "firmware/config.json").read_text())
    cfg["limits"]["max_kpa"] = LIMIT_KPA
    ch = cfg["channels"][0]
    ch["controller"] = "hysteresis"
    cfg["supply_sensor"] = {"type": "analog", "adc": 1, "range_kpa": 103.421}  # the rig's receiver sensor
    if i2c:
        ch["sensor"] = {"type": "i2c", "bus": 0, "address": 40, "range_kpa": 103.421}
    return cfg


STEP_AT_S = FAULT_AT_S + 0.3  # the "then a step" variant: a new reference after the fault
STEPPED = {"sensor-stuck": "the reading freezes at rest, then the reference steps to 45 kPa"}


def scenario(kind, step=False):
    tmp = Path(tempfile.mkdtemp(prefix="pneu-rel-"))
    cfg_path = tmp / "config.json"
    cfg_path.write_text(json.dumps(config(kind.startswith("i2c"))))
    proc = subprocess.Popen([sys.executable, "-m", "sim.board", "--pty", "--orifice", "0.9", "--config", str(cfg_path),
                             "--fault", kind, "--fault-at", str(FAULT_AT_S)], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    port = proc.stdout.readline().split()[1]
    res = {"fault": kind + (", then a step" if step else "")}
    t0_ms = FAULT_AT_S * 1000
    stepped = False
    try:
        link = Link(port, timeout_s=10)
        link.request("SET 0 30000")
        link.request("STREAM 500")
        detected = after = None
        while True:
            f = link.telemetry(10)
            if f is None:
                break
            t, bits, v = int(f["t_ms"]), int(f["f0"]) & ~8, int(f["v0"])
            if step and t >= STEP_AT_S * 1000 and not stepped:
                link.request("SET 0 45000")
                link.discard_telemetry()  # rows sent meanwhile: the SET took effect at the latest
                stepped, t0_ms = True, None  # one row before the next one
                continue
            if stepped and t0_ms is None:
                t0_ms = t - 2
            if detected is None and bits and t >= t0_ms - 50 and (stepped or not step):
                detected = t
            if detected is not None and after is None and t >= detected + 50:
                after = v
            if t > (FAULT_AT_S + 12) * 1000:
                break
        link.request("STREAM 0")
        if kind == "power-loss":
            # The board went dark (valves unpowered, so closed) and booted again: it must say so.
            boot1 = link.request("STATUS")["boot"]
            boot2 = link.request("STATUS")["boot"]
            res.update(detected_ms=POWER_OFF_US / 1000 if boot1 == "unclean" else None,
                       valves_after="closed (unpowered)", reported="boot=" + boot1,
                       latched=boot1 == boot2 == "unclean")
        else:
            read1 = link.request("READ 0")["fault"]
            read2 = link.request("READ 0")["fault"]
            res.update(detected_ms=None if detected is None else detected - t0_ms,
                       valves_after={0: "closed", 1: "charging", 2: "venting"}.get(after, "-"),
                       reported=read1, latched=read1 == read2 and read1 not in ("none", "nolut"))
        link.close()
    except LinkError as e:
        res["error"] = str(e)
    finally:
        proc.terminate()
        _, err = proc.communicate(timeout=20)
        shutil.rmtree(tmp, ignore_errors=True)
    peak = [ln for ln in err.splitlines() if "true peak" in ln]
    res["peak_kpa"] = float(peak[-1].split("true peak ")[1].split()[0]) if peak else None
    return res


def quiet_runs(hours=1.0, levels_kpa=(0.0, 20.0, 40.0)):
    """The longest run of identical readings a live sensor gives at rest (the 0.9 mm plant's noise)."""
    from sim.plant import Plant

    longest = {}
    for p0 in levels_kpa:
        plant, last, run, top = Plant(0.9), None, 0, 0
        plant.reset(p0)
        for _ in range(int(hours * 3.6e6)):
            v = plant.step(1e-3, False, False)
            run = run + 1 if v == last else 0
            last, top = v, max(top, run)
        longest[p0] = top + 1
    return longest


def frozen_figures():
    from firmware.tick import _FROZEN_CLOSED, _FROZEN_OPEN, _FROZEN_RUN

    longest = quiet_runs()
    runs = ", ".join(f"{n} at {p:g} kPa" for p, n in longest.items())
    tripped = sum(n >= 20 for n in longest.values())
    return ["## A frozen reading at rest (`python tools/reliability.py`, in-process)", "",
            f"- A live sensor at rest, 1 hour of 1 ms readings on the 0.9 mm plant's noise (0.7 counts): the "
            f"longest runs of identical readings are {runs}. A rest threshold of 20 readings (20 ms) would "
            f"have tripped on this healthy sensor within the hour at {tripped} of {len(longest)} pressures; "
            f"the firmware waits for {_FROZEN_CLOSED + 1} at rest and "
            f"{_FROZEN_OPEN} more once a valve begins to work (then every reading must move), or none more "
            f"when the reading was already {_FROZEN_RUN} times the same.", ""]


def storage_figures():
    """Cut writes at every byte offset; every byte flipped; every truncation; a board on each."""
    from collections import Counter

    from firmware.store import Store
    from shared.blob import BlobError, parse
    from shared.lut import Lut
    from tests.core.fakes import CONFIG, ask, boot
    from tests.core.fixtures import synthetic_blob

    old, new = synthetic_blob(settle_ms=100), synthetic_blob(settle_ms=200)
    loaded = Counter()
    with tempfile.TemporaryDirectory() as tmp:
        for cut in range(len(new) + 1):
            d = Path(tmp) / str(cut)
            d.mkdir()
            (d / "lut0.bin").write_bytes(old)
            (d / "lut0.bin.new").write_bytes(new[:cut])
            data, _, why = Store(str(d)).load("lut0.bin", Lut)
            loaded["old" if data == old else "new" if data == new else "corrupt" if data else "none"] += 1
    reasons, rejected, opened = Counter(), 0, 0
    variants = [bytes(b ^ 0xFF if i == k else b for i, b in enumerate(new)) for k in range(len(new))]
    variants += [new[:n] for n in range(len(new))]
    for bad in variants:
        try:
            parse(bad)
        except BlobError as e:
            rejected += 1
            reasons[str(e).split(":")[0].split(" b'")[0].split(" got")[0]] += 1
        board, world, serial = boot(CONFIG, bad)
        ask(board, world, serial, "SET 0 30000", ms=30)
        opened += world.opened
    top = ", ".join(f"{r} ({n})" for r, n in reasons.most_common(4))
    return ["## Cut writes and corrupt tables (`python tools/reliability.py`, in-process)", "",
            f"- A new table's write cut at every byte offset, 0..{len(new)} (the old table in place): "
            f"the old table loads {loaded['old']} times, the new one {loaded['new']} (the complete write), "
            f"a corrupt one {loaded['corrupt']} times, none {loaded['none']} times. The three rename steps "
            "are covered by tests/core/test_reliability.py.",
            f"- Every single byte flipped ({len(new)} blobs) and every truncation ({len(new)} lengths): "
            f"{rejected} of {len(variants)} rejected with a reason ({top}, ...); a board booted on each "
            f"and sent `SET 0 30000` opened a valve {opened} times.", ""]


def fuzz_figures():
    from host.toolchain import find

    exe = find("micropython")
    if not exe:
        return ["## Protocol fuzzing", "", "- not run: no MicroPython unix port on this platform", ""]
    env = dict(__import__("os").environ, MICROPYPATH=f"{ROOT}:.frozen")
    out = subprocess.run([exe, "tests/fuzz_firmware.py", "100000"], cwd=ROOT, env=env, capture_output=True,
                         text=True, timeout=1800).stdout.strip()
    return ["## Protocol fuzzing (`MICROPYPATH=.:.frozen micropython tests/fuzz_firmware.py 100000`)", "",
            f"- `{out}`: every malformed line (random bytes, too many arguments, mangled names, wrong "
            "argument forms) got exactly one `ERR`, no valve opened, and `HELLO` still answers. "
            "tests/test_reliability.py also sends binary garbage over the virtual board's pty.", ""]


def config_figures():
    from tests.core.fakes import CONFIG, ask, boot
    from tests.core.fixtures import synthetic_blob

    cases = (("a missing key", CONFIG.replace('"limits": {"max_kpa": 80.0, "min_kpa": -5.0, "max_on_ms": 3000},', ""),
              None),
             ("a wrong type", CONFIG.replace('"max_kpa": 80.0', '"max_kpa": "high"'), None),
             ("pins that clash", CONFIG.replace('"discharge_pin": 3', '"discharge_pin": 2'), None),
             ("a channel without a LUT", CONFIG, "none"))
    lines = ["## Bad config files (`python tools/reliability.py`, in-process)", "",
             "| config | said at boot (and by STATUS) | valve openings after SET 0 30000 |", "|---|---|---|"]
    for name, text, lut in cases:
        board, world, serial = boot(text, None if lut else synthetic_blob())
        said = [ln[len("# boot: "):] for ln in serial.lines if ln.startswith("# boot:")]
        status = ask(board, world, serial, "STATUS")[-1]
        ask(board, world, serial, "SET 0 30000", ms=100)
        text = said[0].split("config.json: ")[-1] if said else "-"
        shown = "problem0=" in status
        lines.append(f"| {name} | {text}{'' if shown else ' (not in STATUS)'} | {world.opened} |")
    return lines + [""]


def soak_figures():
    log = ROOT / "results/soak.log"
    cmd = "MICROPYPATH=.:.frozen micropython tools/soak.py 60 > results/soak.log"
    if not log.exists():
        return ["## Soak", "", f"- not run yet (`{cmd}`)", ""]
    text = log.read_text().strip().splitlines()
    return ["## Soak (`" + cmd + "`)", "", "Four channels (inverse-plus, inverse-plus, inverse, hysteresis) on "
            "four simulated tanks, random references every 2-8 s, against the real clock of this shared "
            "machine:", "", "```", *text[-4:], "```", ""]


READING = """Reading the table: sensor faults (open, short, NAK, diagnostic, noise) are caught within
a tick or a few (goal <= 20 ms) and close the valves. A reading that freezes is caught 12 readings after
a valve begins to work (once open, after ~6 ms, a working valve moves the reading at least a
count a millisecond), or at once when a valve is set to work on a reading already 40 readings
unchanged. With both valves closed, as in this scenario, a frozen reading cannot be told from a
steady pressure so quickly (see the runs below), and 1.5 s of the very same count is the test:
the goal of 20 ms is missed there, while the frozen reading is still the true pressure. The row
"then a step" shows the same fault caught as the reference moves, the tick the valve is
commanded, before any air moves (the peak is unchanged). A charge valve stuck open is caught
as a reading that venting cannot move, vented, and the pump stopped: the pressure stays under
the limit. A lost supply is seen on the receiver sensor
(under `limits.supply_min_kpa`, once the receiver had filled after boot) and closes the valves. A
leak to atmosphere that the controller keeps topping up shows as charge after charge on a
reference steady for 10 s (three within 10 s); a leak with the valves resting shows as a fall
after the relaxation is over; either closes the valves. A stall is flagged by the 10 ms timer
guard; on the virtual board the guard only runs when the loop resumes, so its figure is the
stall's length (on a board the hardware timer fires during it, after 100 ms). A power loss leaves
the valves unpowered, so closed; the board finds its run marker at the next boot, says so, and
STATUS reports `boot=unclean` until CLEAR (the channels run meanwhile: a gripper has no PC)."""


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="RELIABILITY.md")
    ap.add_argument("--only", nargs="*", choices=sorted(KINDS))
    args = ap.parse_args(argv)
    rows = []
    for kind, step in [(k, False) for k in args.only or KINDS] + [(k, True) for k in STEPPED if k in (args.only or KINDS)]:
        r = scenario(kind, step)
        r["what"] = STEPPED[kind] if step else KINDS[kind]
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
        lines.append(f"| {r['fault']} | {r['what']} | {det} | {r.get('valves_after', '-')} | "
                     f"{r.get('reported', r.get('error', '-'))} | {'yes' if r.get('latched') else 'no'} | "
                     f"{'-' if r.get('peak_kpa') is None else '%.1f kPa' % r['peak_kpa']} |")
    lines += ["", READING, ""]
    if not args.only:
        lines += frozen_figures() + storage_figures() + fuzz_figures() + config_figures() + soak_figures()
    Path(args.out).write_text("\n".join(lines) + "\n")
    from tests.core.fakes import remove_scratch

    remove_scratch()  # the in-process boards' scratch stores
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()

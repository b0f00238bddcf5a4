"""What the firmware's loop tick costs on a Pico, without a Pico.

    python tools/board_cost.py [--json] [--ticks N] [--reference steps|creep|triangle]

Runs the firmware's Board.step (tools/board_tick.py: 1 channel on an analog sensor, 4 on I2C
sensors, each controller, a reference stepping every 500 ms, or creeping in 10 Pa rows every
20 ms, or a triangle with a new value every tick) under the MicroPython unix port, as
`make flash` builds it for a board (host/flash.build: mpy-cross bytecode, and the tick's modules
as viper code, here for x64), and reports, per tick: wall-clock microseconds on this machine, x86
instructions executed (valgrind's callgrind, where it is installed: the difference of a short and
a long run, so boot is not counted, less the fake plant's own cost), and an RP2040 estimate.

The estimate is the interpreter's instructions x RP2040_NS_PER_INSTRUCTION, plus the viper code's
own instructions x RP2040_NS_PER_NATIVE, plus SERIAL_POLL_US per serial poll and I2C_READ_US per
I2C sensor read (a bus transaction, which costs time the instructions do not show).  The
bytecode factor and the two terms come from the v1.28.0 rp2 port on a cycle-counting RP2040
emulator (issue #23), which measured Board.step of the firmware then (a212edd) at 580 / 608 /
639 / 849 us for 1 channel on an analog sensor (off / hysteresis / inverse / inverse-plus),
1752 / 1853 / 1992 / 3237 us for 4, and one select.poll of stdin at 59 us.  This script counted that firmware at
54697 / 55736 / 58388 / 81902 instructions for 1 channel: less the poll, 9.5-9.9 ns each, and
the median, 9.75, is the factor (within 2 % on every 1-channel figure).  For 4 channels
(160320 / 168362 / 178267 / 303048 instructions) the factor leaves 33-56 us per channel
unexplained; its median, 43 us, is the I2C term, and with it the 4-channel figures are within
3 %.  Those figures are all bytecode.  The viper code has no calibration point: its x86
instructions (callgrind's, in code with no symbol) count RP2040_NS_PER_NATIVE each, from the
code mpy-cross writes for both: firmware/tick.py is 11953 bytes of .mpy for x64 and 7031 for
armv6m, shared/window.py 5335 and 3636, which at 2 bytes a Thumb instruction and about 4.5 an
x64 one is 1.3-1.5 Thumb instructions per x64 one; at 1.2 cycles of 8 ns, 14 ns, the upper
end.  It is a small share (the table's "viper" column), so an error there moves the total
little.  Without valgrind the estimate is wall-clock x WALL_FACTOR (about 85x on a quiet machine;
noisy).  The emulator does not model the flash cache: real silicon is likely no faster.
"""

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from host.flash import build, local_arch  # noqa: E402
from host.toolchain import find  # noqa: E402

CONTROLLERS = ("off", "hysteresis", "inverse", "inverse-plus")
CHANNELS = (1, 4)
REFERENCES = ("steps", "creep", "triangle")  # tools/board_tick.py's, in its order
RP2040_NS_PER_INSTRUCTION = 9.75
RP2040_NS_PER_NATIVE = 14.0
SERIAL_POLL_US = 59.0
I2C_READ_US = 43.0
WALL_FACTOR = 85.0
GOALS_US = {1: 250.0, 4: 700.0}  # inverse-plus on every channel, within a 1 ms tick with headroom


def _native(out_file):
    # Instructions in code with no symbol: the viper code mpy-cross wrote (loaded at run time).
    r = subprocess.run(["callgrind_annotate", "--threshold=100", out_file], capture_output=True, text=True)
    return sum(int(m.group(1).replace(",", ""))
               for m in re.finditer(r"^\s*([\d,]+) \([^)]*\)\s+\?\?\?:0x[0-9a-f]+ ", r.stdout, re.M))


def _run(board, channels, controller, ticks, reference, valgrind=False):
    args = [str(channels), controller, str(ticks)]
    with tempfile.TemporaryDirectory(prefix="pneu-tick-") as flash:
        cmd = [find("micropython"), "tools/board_tick.py", *args, flash, reference]
        out_file = os.path.join(flash, "callgrind.out")
        if valgrind:
            cmd = [shutil.which("valgrind"), "--tool=callgrind", f"--callgrind-out-file={out_file}"] + cmd
        r = subprocess.run(cmd, cwd=ROOT, env=dict(os.environ, MICROPYPATH=f"{board}:{ROOT}:.frozen"),
                           capture_output=True, text=True)
        if r.returncode != 0:
            raise SystemExit(f"error: tools/board_tick.py {' '.join(args)} {reference} failed: "
                             f"{(r.stdout + r.stderr).strip().splitlines()[-1:]}")
        fields = dict(line.split(" ", 1) for line in r.stdout.splitlines() if " " in line)
        if valgrind:
            m = re.search(r"Collected : (\d+)", r.stderr)
            fields["instructions"] = int(m.group(1))
            fields["native"] = _native(out_file)
    return fields


def instructions_per_tick(board, channels, controller, ticks, reference):
    """(all, viper code's) x86 instructions per tick: a long run less a short one."""
    short = _run(board, channels, controller, ticks // 5, reference, valgrind=True)
    long = _run(board, channels, controller, ticks, reference, valgrind=True)
    n = ticks - ticks // 5
    return (long["instructions"] - short["instructions"]) / n, (long["native"] - short["native"]) / n


def measure(ticks=2500, wall_ticks=5000, workers=2, reference="steps"):
    """{"unix_us", "instructions", "rp2040_us", "native_instructions", "polls_per_tick", "i2c_reads_per_tick"},
    each {"1"|"4": {controller: value}}, on one of REFERENCES."""
    if not find("micropython"):
        raise SystemExit("error: no MicroPython unix port (make venv installs it)")
    if not find("mpy-cross"):
        raise SystemExit("error: no mpy-cross (make venv installs it)")
    callgrind = shutil.which("valgrind") is not None
    jobs = [(c, k) for c in CHANNELS for k in ("none",) + CONTROLLERS]
    with tempfile.TemporaryDirectory(prefix="pneu-board-") as tmp:
        board = build(Path(tmp) / "board", arch=local_arch())  # what make flash installs, for this machine
        wall = {j: _run(board, j[0], j[1], wall_ticks, reference) for j in jobs}  # one at a time: wall clock is noisy
        with ThreadPoolExecutor(workers) as pool:
            instr = (dict(zip(jobs, pool.map(lambda j: instructions_per_tick(board, j[0], j[1], ticks, reference),
                                             jobs)))
                     if callgrind else {})
    out = {"unix_us": {}, "instructions": {}, "rp2040_us": {}, "native_instructions": {}, "polls_per_tick": {},
           "i2c_reads_per_tick": {}}
    for c in CHANNELS:
        key = str(c)
        for name in out:
            out[name][key] = {}
        base_us = float(wall[(c, "none")]["us_per_tick"])
        for k in CONTROLLERS:
            us = float(wall[(c, k)]["us_per_tick"]) - base_us
            polls = float(wall[(c, k)]["polls_per_tick"])
            reads = float(wall[(c, k)]["i2c_reads_per_tick"])
            out["unix_us"][key][k] = round(us, 2)
            out["polls_per_tick"][key][k] = polls
            out["i2c_reads_per_tick"][key][k] = reads
            if callgrind:
                n = instr[(c, k)][0] - instr[(c, "none")][0]
                native = instr[(c, k)][1] - instr[(c, "none")][1]
                out["instructions"][key][k] = round(n)
                out["native_instructions"][key][k] = round(native)
                est = ((n - native) * RP2040_NS_PER_INSTRUCTION + native * RP2040_NS_PER_NATIVE) / 1000 \
                    + polls * SERIAL_POLL_US + reads * I2C_READ_US
            else:
                out["instructions"][key][k] = out["native_instructions"][key][k] = None
                est = us * WALL_FACTOR
            out["rp2040_us"][key][k] = round(est)
    out["estimate"] = (f"interpreter instructions x {RP2040_NS_PER_INSTRUCTION} ns + viper-code instructions x "
                       f"{RP2040_NS_PER_NATIVE} ns + {SERIAL_POLL_US:g} us per serial poll + "
                       f"{I2C_READ_US:g} us per I2C read"
                       if callgrind else f"no valgrind: unix-port wall clock x {WALL_FACTOR:g}")
    out["reference"] = reference
    return out


def table(res):
    lines = ["| channels | controller | unix port, us per tick | x86 instructions per tick | of them viper code "
             "| serial polls, I2C reads per tick | RP2040 estimate | goal |", "|---|---|---|---|---|---|---|---|"]
    for c in CHANNELS:
        key = str(c)
        for k in CONTROLLERS:
            n = res["instructions"][key][k]
            native = res["native_instructions"][key][k]
            goal = f"<= {GOALS_US[c]:.0f} us" if k == "inverse-plus" and res["reference"] == "steps" else ""
            lines.append(f"| {c} | {k} | {res['unix_us'][key][k]:.1f} | {n if n is not None else '-'} | "
                         f"{native if native is not None else '-'} | "
                         f"{res['polls_per_tick'][key][k]:g}, {res['i2c_reads_per_tick'][key][k]:g} | {res['rp2040_us'][key][k]} us | "
                         f"{goal} |")
    return lines


def reference_table(by_reference):
    """RP2040 estimates per reference ({reference: measure(...)}), a row per reference and channel count."""
    lines = ["| reference | channels | " + " | ".join(CONTROLLERS) + " |", "|---|---|" + "---|" * len(CONTROLLERS)]
    for ref, res in by_reference.items():
        for c in CHANNELS:
            lines.append(f"| {ref} | {c} | " + " | ".join(f"{res['rp2040_us'][str(c)][k]} us" for k in CONTROLLERS)
                         + " |")
    return lines


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--ticks", type=int, default=2500, help="ticks of the long callgrind run (default 2500)")
    ap.add_argument("--reference", choices=REFERENCES, default="steps",
                    help="what the channels follow (default steps; tools/board_tick.py)")
    args = ap.parse_args(argv)
    if args.ticks < 50:
        ap.error("--ticks must be at least 50")
    res = measure(args.ticks, wall_ticks=max(args.ticks, 500), reference=args.reference)
    if args.json:
        print(json.dumps(res))
    else:
        print("\n".join(table(res)))
        print(f"\nRP2040 estimate: {res['estimate']} (tools/board_cost.py says where the factor comes from).")
    return 0


if __name__ == "__main__":
    sys.exit(main())

# Replays a pneu-trace/1 file through shared/ on the interpreter that runs this file (CPython,
# the MicroPython unix port or the WebAssembly port) and compares the outputs tick by tick.
#     micropython tools/replay_target.py TRACE      (MICROPYPATH=<repo>:.frozen)
# Prints "compared N ticks, M mismatches"; exits 0 only when N > 0 and M == 0.

import json
import sys
from binascii import unhexlify

from shared.controllers import make
from shared.lut import Lut


def replay(path):
    f = open(path)
    header = json.loads(f.readline())
    # a bytearray, as on a board: inverse-plus adapts its table in place
    lut = Lut(bytearray(unhexlify(header["lut_hex"]))) if header["lut_hex"] else None
    ctl = make(header["controller"], header["config"], lut)
    n = bad = 0
    first = None
    for line in f:
        parts = line.split()
        if len(parts) not in (4, 5):
            continue
        now, p, ref, want = int(parts[0]), int(parts[1]), int(parts[2]), int(parts[3])
        if len(parts) == 5:
            ctl.supply_pa = int(parts[4])
        got = ctl.update(now, p, ref)
        n += 1
        if got != want:
            bad += 1
            if first is None:
                first = "tick %d (now_us=%d p_pa=%d ref_pa=%d): recorded %d, got %d" % (n, now, p, ref, want, got)
    f.close()
    print("%s: compared %d ticks, %d mismatches" % (sys.implementation.name, n, bad))
    if first:
        print("first mismatch at " + first)
    return 0 if n > 0 and bad == 0 else 1


if __name__ == "__main__":
    if len(sys.argv) != 2:
        print("usage: replay_target.py TRACE")
        sys.exit(2)
    sys.exit(replay(sys.argv[1]))

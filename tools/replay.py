"""Feed a recorded closed-loop trace through shared/ on another interpreter, tick by tick.

    python tools/replay.py TRACE --interp micropython        # the MicroPython unix port
    python tools/replay.py TRACE --interp micropython-wasm   # the 32-bit WebAssembly port
    python tools/replay.py TRACE --interp cpython

Traces come from ``python -m sim.evaluate ... --trace FILE``.  Exits 0 only when every tick
matches, and prints how many it compared.
"""

import argparse
import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from host.toolchain import find  # noqa: E402

TARGET = ROOT / "tools/replay_target.py"


def command(interp, trace):
    if interp == "cpython":
        return [sys.executable, str(TARGET), str(trace)], dict(os.environ, PYTHONPATH=str(ROOT))
    if interp == "micropython":
        exe = find("micropython")
        if not exe:
            raise SystemExit("error: no micropython on this machine (make venv installs the unix port)")
        return [exe, str(TARGET), str(trace)], dict(os.environ, MICROPYPATH=f"{ROOT}:.frozen")
    node = shutil.which("node")
    if not node or not (ROOT / "node_modules/@micropython/micropython-webassembly-pyscript").is_dir():
        raise SystemExit("error: the WebAssembly port needs node and `make venv` (npm ci)")
    return [node, str(ROOT / "tests/wasm/run.mjs"), "--file", f"{trace}:/trace.txt", str(TARGET),
            "/trace.txt"], None


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("trace", type=Path)
    ap.add_argument("--interp", choices=("micropython", "micropython-wasm", "cpython"), default="micropython")
    args = ap.parse_args(argv)
    if not args.trace.is_file():
        print(f"error: no trace file {args.trace}", file=sys.stderr)
        return 2
    cmd, env = command(args.interp, args.trace.resolve())
    return subprocess.run(cmd, cwd=ROOT, env=env).returncode


if __name__ == "__main__":
    sys.exit(main())

"""Where the board interpreters are: the MicroPython unix port, the WebAssembly port, mpy-cross.

Tests use these to run code on the real interpreters and skip, visibly, only where an
interpreter cannot exist on this platform (the unix-port wheel is Linux x86_64 / macOS arm64).
"""

import os
import shutil
import subprocess
from pathlib import Path

import pytest

from host.toolchain import find

ROOT = Path(__file__).resolve().parent.parent
MICROPYTHON = find("micropython")
MPY_CROSS = find("mpy-cross")
NODE = shutil.which("node")
WASM_READY = (ROOT / "node_modules/@micropython/micropython-webassembly-pyscript").is_dir()

needs_micropython = pytest.mark.skipif(MICROPYTHON is None, reason="no MicroPython unix port for this platform")
needs_wasm = pytest.mark.skipif(NODE is None or not WASM_READY, reason="node or the WebAssembly port missing (make venv)")
needs_mpy_cross = pytest.mark.skipif(MPY_CROSS is None, reason="mpy-cross missing (make venv)")


def run_micropython(script, *args, timeout=600, cwd=ROOT, first=None):
    # first: a directory ahead of the repository on the path (a board's build, host/flash.build)
    env = dict(os.environ, MICROPYPATH=(f"{first}:" if first else "") + f"{ROOT}:.frozen")
    return subprocess.run([MICROPYTHON, str(script), *map(str, args)], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=timeout)


def run_wasm(script, *args, files=(), timeout=600):
    cmd = [NODE, str(ROOT / "tests/wasm/run.mjs")]
    for host, port in files:
        cmd += ["--file", f"{host}:{port}"]
    return subprocess.run(cmd + [str(script), *map(str, args)], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout)

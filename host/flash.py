"""`make flash`: compile the board code with mpy-cross and copy it to a board with mpremote.

    python host/flash.py --port /dev/ttyACM0 [--board pico] [--lut lut.bin ...] [--config FILE]

Bytecode (.mpy) is used when the board's MicroPython reads the mpy-cross output version, and
plain .py otherwise.  The control tick's modules (VIPER) are compiled as viper code for the
board's own architecture, which its MicroPython reports (sys.implementation._mpy), where it runs
native code: the rp2 port on a Pico (armv6m), the ESP32 port (xtensawin); as .py, their
functions are marked @micropython.viper for the board's compiler.  main.py stays .py
(MicroPython runs it by that name).  The config and LUT blobs go alongside; then the board is
reset, so it boots into the new firmware.
"""

import argparse
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from host.toolchain import find as tool  # noqa: E402
BUILD = ROOT / "build" / "board"
BOARD_PACKAGES = ("shared", "firmware")
CONFIGS = {"pico": ROOT / "firmware/config.json", "esp32": ROOT / "firmware/config-esp32.json"}
TIMEOUT_S = 60
# Written in the viper subset of Python (their headers say how), so they run as they are on
# CPython and as bytecode too: firmware/tick.py is the channel's tick, shared/window.py the
# controllers' quiet window, both in every tick of every channel.
VIPER = (Path("firmware/tick.py"), Path("shared/window.py"))
# sys.implementation._mpy >> 10 (py/persistentcode.h MP_NATIVE_ARCH_*) to mpy-cross -march
ARCHS = (None, "x86", "x64", "armv6", "armv6m", "armv7m", "armv7em", "armv7emsp", "armv7emdp", "xtensa",
         "xtensawin", "rv32imc", "rv64imc")


class FlashError(Exception):
    pass


def board_sources():
    for pkg in BOARD_PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            rel = path.relative_to(ROOT)
            if rel == Path("firmware/main.py"):
                continue
            yield path, rel


def mpy_cross_version():
    """(major, minor) of the .mpy that mpy-cross writes, or None without mpy-cross."""
    exe = tool("mpy-cross")
    if not exe:
        return None
    out = subprocess.run([exe, "--version"], capture_output=True, text=True).stdout
    m = re.search(r"mpy v(\d+)\.(\d+)", out)
    return (int(m.group(1)), int(m.group(2))) if m else None


def arch_name(n):
    """The mpy-cross -march name of native architecture number n (sys.implementation._mpy >> 10),
    or None (0: no native code, or one mpy-cross cannot write)."""
    return ARCHS[n] if 0 <= n < len(ARCHS) else None


def local_arch():
    """The mpy-cross -march name for the native code of this machine's MicroPython unix port (the
    virtual board's), or None (no unix port, or one that runs no native code)."""
    exe = tool("micropython")
    if not exe:
        return None
    r = subprocess.run([exe, "-c", "import sys; print(sys.implementation._mpy >> 10)"], capture_output=True, text=True)
    return arch_name(int(r.stdout) if r.returncode == 0 and r.stdout.strip().isdigit() else 0)


def viper_source(text):
    """A VIPER module's source for a board that compiles .py itself (its MicroPython cannot read
    this mpy-cross's output): every function marked @micropython.viper, which the board's own
    compiler then emits as native code, as mpy-cross -X emit=viper would."""
    return re.sub(r"^def ", "@micropython.viper\ndef ", text, flags=re.M)


def build(dest=BUILD, bytecode=True, board="pico", arch=None):
    """Lay out the board's file system in dest: .mpy (or .py), main.py and config.json.  With
    arch (an mpy-cross -march name: the board runs native code), the VIPER modules are viper
    code for it, compiled here or, as .py, by the board."""
    if dest.exists():
        shutil.rmtree(dest)
    exe = tool("mpy-cross") if bytecode else None
    for src, rel in board_sources():
        out = dest / rel
        out.parent.mkdir(parents=True, exist_ok=True)
        if exe:
            native = ["-march=" + arch, "-X", "emit=viper"] if arch and rel in VIPER else []
            r = subprocess.run([exe, *native, "-o", str(out.with_suffix(".mpy")), "-s", str(rel), str(src)],
                               capture_output=True, text=True)
            if r.returncode != 0:
                raise FlashError(f"mpy-cross rejects {rel}: {r.stderr.strip()}")
        elif arch and rel in VIPER:
            out.write_text(viper_source(src.read_text()))
        else:
            shutil.copy(src, out)
    shutil.copy(ROOT / "firmware/main.py", dest / "main.py")
    shutil.copy(CONFIGS[board], dest / "config.json")
    return dest


def mpremote(port, *args, check=True):
    exe = tool("mpremote")
    if not exe:
        raise FlashError("mpremote is not installed (make venv)")
    try:
        r = subprocess.run([exe, "connect", port, *args], capture_output=True, text=True, timeout=TIMEOUT_S)
    except subprocess.TimeoutExpired:
        raise FlashError(f"the board on {port} did not answer mpremote within {TIMEOUT_S} s") from None
    if check and r.returncode != 0:
        msg = (r.stderr.strip() or r.stdout.strip()).splitlines()
        raise FlashError(f"mpremote {' '.join(args[:2])} failed on {port}: {msg[-1] if msg else 'no output'}")
    return r.stdout


WIPE = """
import os
def rm(p):
    try:
        st = os.stat(p)
    except OSError:
        return
    if st[0] & 0x4000:
        for n in os.listdir(p):
            rm(p + '/' + n)
        os.rmdir(p)
    else:
        os.remove(p)
for p in ('shared', 'firmware'):
    rm(p)
print(sys.implementation._mpy & 0xff, (sys.implementation._mpy >> 8) & 3, sys.implementation._mpy >> 10)
"""


def flash(port, board="pico", luts=(), config=None, log=print):
    if not os.path.exists(port) and not port.startswith(("socket://", "rfc2217://")):
        raise FlashError(f"no board at {port}: plug one in, or pass PORT=/dev/ttyACMx (or a virtual board's pty)")
    out = mpremote(port, "exec", "import sys\n" + WIPE)
    words = out.split()
    ok = len(words) >= 3 and all(w.isdigit() for w in words[-3:])
    board_mpy = (int(words[-3]), int(words[-2])) if ok else None
    arch = arch_name(int(words[-1]) if ok else 0)
    cross = mpy_cross_version()
    bytecode = cross is not None and board_mpy is not None and board_mpy[0] == cross[0] and board_mpy[1] <= cross[1]
    dest = build(bytecode=bytecode, board=board, arch=arch)
    if config:
        shutil.copy(config, dest / "config.json")
    for k, lut in enumerate(luts):
        shutil.copy(lut, dest / f"lut{k}.bin")
    kind = "bytecode (mpy v%d.%d)" % cross if bytecode else "source .py"
    kind += f", the tick in viper for {arch}" if arch else ", no native code"
    log(f"flashing {port}: {kind}, {sum(1 for _ in dest.rglob('*') if _.is_file())} files")
    cwd = os.getcwd()
    try:
        os.chdir(dest)
        names = sorted(p.name for p in dest.iterdir())
        mpremote(port, "fs", "cp", "-r", *names, ":./")
    finally:
        os.chdir(cwd)
    mpremote(port, "reset", check=False)
    from host.link import Link, LinkError

    try:
        link = Link(port, timeout_s=10)
        log(f"flashed {port}; after the reset it answers: firmware {link.hello.get('fw')}, "
            f"board {link.hello.get('board')}, {link.hello.get('channels')} channel(s)")
        link.close()
    except LinkError as e:
        log(f"flashed {port}, but after the reset: {e}")


def main(argv=None):
    ap = argparse.ArgumentParser(prog="host/flash.py", description=__doc__.split("\n\n")[0])
    ap.add_argument("--port", required=True)
    ap.add_argument("--board", choices=sorted(CONFIGS), default="pico")
    ap.add_argument("--lut", action="append", default=[], help="LUT blob for channel 0, 1, ... (repeat)")
    ap.add_argument("--config", help="config.json to install instead of the board's default")
    args = ap.parse_args(argv)
    for f in args.lut + ([args.config] if args.config else []):
        if not os.path.isfile(f):
            print(f"error: no such file {f}", file=sys.stderr)
            return 2
    try:
        flash(args.port, args.board, args.lut, args.config)
    except FlashError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

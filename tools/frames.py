"""How many words of frame each function of the board code takes, and which come from the heap.

    python tools/frames.py [FILE.py ...]          every function of the given files
    python tools/frames.py --check                 the control tick's functions, exit 1 if one is over

MicroPython (every port without a Python stack, the rp2 and ESP32 ports among them) gives a call
its locals, value stack and exception handlers on the C stack when they fit in 11 words
(VM_MAX_STATE_ON_STACK in py/objfun.c) and takes them from the heap, and frees them, on every
call otherwise.  On an RP2040 that costs about as much as a second call (tools/board_cost.py), and
heap_lock() cannot show it: a locked heap makes the VM fall back to the C stack.  The sizes come
from the function prelude of what mpy-cross compiles: n_state words plus 3 per exception
handler (mp_exc_stack_t), mapped onto names by the order of scopes in the source.
"""

import ast
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from host.toolchain import find  # noqa: E402

MAX_WORDS = 11
_EXC_WORDS = 3  # py/bc.h mp_exc_stack_t: handler, val_sp, prev_exc (a try costs 3 words)
# What the control loop runs every tick, or every decision period (file: qualified names).
# firmware/tick.py and shared/window.py are not among them: a board runs them as viper code, whose
# frame is on the C stack whatever its size (host/flash.py).
TICK = {
    "firmware/app.py": ("Board.step", "Board._serve", "Board._supply", "Board._pump_check", "Stdio.any"),
    "firmware/channel.py": ("Channel.drive", "Channel._drive_timed", "Channel.special", "Channel.halt",
                            "Channel._timed_pulse"),
    "firmware/hal.py": ("Valve.set", "Valve.end", "AnalogSSC.read", "I2cSSC.read", "SerialReference.read",
                        "AnalogReference.read", "Buttons.read"),
    "firmware/sequence.py": ("Sequence.read",),
    "firmware/server.py": ("Server.poll",),
    "shared/windowed.py": ("Windowed.update",),
    "shared/controllers.py": ("Off.full", "Off._hold"),
    "shared/hysteresis.py": ("Hysteresis.full", "Hysteresis._limit", "Hysteresis._hold"),
    "shared/inverse.py": ("Inverse.full", "Inverse._plan", "Inverse._update"),
    "shared/inverse_plus.py": ("InversePlus.full", "InversePlus._take_books", "_since",
                               "InversePlus._idle_until", "InversePlus._open", "InversePlus._rest_idle",
                               "InversePlus._band",
                               "InversePlus._plan", "InversePlus._plan_pulse", "InversePlus._update",
                               "InversePlus._books", "InversePlus._is_step", "InversePlus._slope",
                               "InversePlus._track", "InversePlus._track_close", "InversePlus._look",
                               "InversePlus._ready", "InversePlus._block", "InversePlus._rate",
                               "InversePlus._closed", "InversePlus._close_now", "InversePlus._at_close",
                               "InversePlus._conclude", "InversePlus._far", "InversePlus._base",
                               "InversePlus._learn_back", "InversePlus._learn", "InversePlus._past_cut",
                               "InversePlus._rows_window", "InversePlus._keep_rows", "InversePlus._keep_held",
                               "InversePlus._keep_mean", "InversePlus._keep_reading", "InversePlus._row_books",
                               "InversePlus._plan_rows",
                               "InversePlus._take_rows"),
    "shared/pulse.py": ("PulseTimer.update", "PulseTimer.start"),
    "shared/safety.py": ("Safety.limit", "Safety.quiet_until"),
    "shared/lut.py": ("Lut.on_time_us", "Lut.resolution_pa", "Lut.zone_floor", "Lut._zone_min"),
}
_SCOPES = (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef, ast.Lambda, ast.ListComp, ast.SetComp,
           ast.DictComp, ast.GeneratorExp)


class _Reader:
    def __init__(self, data):
        self.data = data
        self.i = 0

    def byte(self):
        self.i += 1
        return self.data[self.i - 1]

    def uint(self):
        v = 0
        while True:
            b = self.byte()
            v = (v << 7) | (b & 0x7F)
            if not b & 0x80:
                return v

    def skip(self, n):
        self.i += n


def _skip_obj(r):
    kind = r.byte()
    if kind <= 4:  # function table, None, False, True, Ellipsis
        return
    if kind == 10:  # tuple
        for _ in range(r.uint()):
            _skip_obj(r)
        return
    r.skip(r.uint() + (1 if kind in (5, 6) else 0))  # str and bytes end in a NUL


def _signature(code):
    # py/bc.h MP_BC_PRELUDE_SIG_DECODE: n_state (S) and n_exc_stack (E)
    z = code[0]
    s, e, i, n = (z >> 3) & 0xF, (z >> 2) & 1, 1, 0
    while z & 0x80:
        z = code[i]
        i += 1
        s |= (z & 0x30) << (2 * n)
        e |= (z & 0x02) << n
        n += 1
    return s + 1, e


def _raw_code(r):
    kind_len = r.uint()
    code = r.data[r.i:r.i + (kind_len >> 3)]
    r.skip(kind_len >> 3)
    node = {"sig": _signature(code) if kind_len & 3 == 0 else None, "children": []}
    if kind_len & 4:
        node["children"] = [_raw_code(r) for _ in range(r.uint())]
    return node


def _parse_mpy(data):
    r = _Reader(data)
    if r.byte() != ord("M"):
        raise ValueError("not an .mpy file")
    r.skip(3)
    n_qstr, n_obj = r.uint(), r.uint()
    for _ in range(n_qstr):
        n = r.uint()
        if not n & 1:  # a static qstr is only its index
            r.skip((n >> 1) + 1)
    for _ in range(n_obj):
        _skip_obj(r)
    return _raw_code(r)


def _child_scopes(node):
    out = []

    def visit(n):
        for c in ast.iter_child_nodes(n):
            if isinstance(c, _SCOPES):
                out.append(c)
            else:
                visit(c)

    if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
        for c in node.body:  # decorators and defaults belong to the enclosing scope
            if isinstance(c, _SCOPES):
                out.append(c)
            else:
                visit(c)
    else:
        visit(node)
    return out


def _walk(py, raw, prefix, out, path):
    kids = _child_scopes(py)
    if len(kids) != len(raw["children"]):
        raise SystemExit(f"error: {path}: {prefix or 'module'} has {len(kids)} scopes in the source and "
                         f"{len(raw['children'])} in the .mpy")
    for k, c in zip(kids, raw["children"]):
        name = prefix + "." + k.name if prefix and hasattr(k, "name") else getattr(k, "name", type(k).__name__)
        if c["sig"] and isinstance(k, (ast.FunctionDef, ast.AsyncFunctionDef)):
            s, e = c["sig"]
            out[name] = s + _EXC_WORDS * e
        _walk(k, c, name, out, path)


def frames(path):
    """{qualified name: frame words} for every function in one source file."""
    mpy_cross = find("mpy-cross")
    if not mpy_cross:
        raise SystemExit("error: no mpy-cross (make venv installs it)")
    with tempfile.TemporaryDirectory(prefix="pneu-frames-") as d:
        out = os.path.join(d, "m.mpy")
        r = subprocess.run([mpy_cross, "-o", out, str(path)], capture_output=True, text=True)
        if r.returncode != 0:
            raise SystemExit(f"error: mpy-cross {path}: {r.stderr.strip()}")
        raw = _parse_mpy(Path(out).read_bytes())
    words = {}
    _walk(ast.parse(Path(path).read_text()), raw, "", words, path)
    return words


def check():
    """The control tick's functions over MAX_WORDS, as (file, name, words); missing names raise."""
    over = []
    for rel, names in TICK.items():
        words = frames(ROOT / rel)
        for n in names:
            if n not in words:
                raise SystemExit(f"error: {rel} has no function {n} (tools/frames.py TICK is stale)")
            if words[n] > MAX_WORDS:
                over.append((rel, n, words[n]))
    return over


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if argv == ["--check"]:
        over = check()
        for rel, n, w in over:
            print(f"{rel}: {n} takes {w} words, over {MAX_WORDS}: its frame comes from the heap on every call")
        print(f"{sum(len(v) for v in TICK.values())} tick functions, {len(over)} over {MAX_WORDS} words")
        return 1 if over else 0
    for p in argv or sorted(TICK):
        for name, w in frames(ROOT / p if not os.path.exists(p) else p).items():
            print(f"{p}:{name} {w}{'  heap' if w > MAX_WORDS else ''}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""tools/frames.py: which functions take their frame from the heap, and that the tick has none."""

import os
import subprocess
import sys

from host.toolchain import find
from tests.targets import needs_micropython

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tools"))
import frames  # noqa: E402

SAMPLE = '''
import gc

def probe():
    return gc.mem_alloc()

def f11(a, b, c):
    d = e = f = g = h = i = 0
    return probe()

def f12(a, b, c):
    d = e = f = g = h = i = j = 0
    return probe()

def handler(a):
    try:
        b = 0
    except OSError:
        b = 1
    return probe()

class K:
    def m(self, x):
        return [y for y in x]

def main():
    gc.collect()
    gc.disable()
    base = probe()
    in11 = f11(1, 2, 3) - base
    in12 = f12(1, 2, 3) - base
    print(in11, in12)

main()
'''


def test_the_control_tick_takes_no_frame_from_the_heap():
    assert frames.check() == []


def test_frame_sizes_and_the_heap_rule_on_micropython(tmp_path):
    src = tmp_path / "sample.py"
    src.write_text(SAMPLE)
    words = frames.frames(src)
    assert words["f11"] == 11 and words["f12"] == 12
    assert words["handler"] > words["probe"] and "K.m" in words  # a handler adds words; methods named


@needs_micropython
def test_the_unix_port_puts_a_12_word_frame_on_the_heap(tmp_path):
    # gc off: a frame taken from the heap shows in gc.mem_alloc() inside the call
    src = tmp_path / "sample.py"
    src.write_text(SAMPLE)
    r = subprocess.run([find("micropython"), str(src)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    in11, in12 = map(int, r.stdout.split())
    assert in11 == 0 and in12 >= 12 * 8


def test_check_names_a_function_over_the_limit(tmp_path, monkeypatch):
    (tmp_path / "big.py").write_text(SAMPLE)
    monkeypatch.setattr(frames, "ROOT", tmp_path)
    monkeypatch.setattr(frames, "TICK", {"big.py": ("f11", "f12")})
    assert frames.check() == [("big.py", "f12", 12)]
    assert frames.main(["--check"]) == 1

"""Reliability at scale: 100 000 malformed lines to the firmware under real MicroPython, and
garbage over the virtual board's pty."""

import random
import time

from host.link import Link
from tests.targets import ROOT, needs_micropython, run_micropython
from tests.vboard import VBoard


@needs_micropython
def test_100k_malformed_lines_on_the_unix_port():
    r = run_micropython(ROOT / "tests/fuzz_firmware.py", 100000, timeout=900)
    assert r.returncode == 0, r.stderr
    assert "lines 100000 not_err 0 valve_openings 0 hello ok" in r.stdout, r.stdout


@needs_micropython
def test_binary_garbage_over_the_pty():
    import serial

    rng = random.Random(3)
    with VBoard("--orifice", "0.6") as board:
        link = Link(board.port, timeout_s=10)
        link.request("CTRL 0 off")
        before = link.request("READ 0")
        s = link.ser
        for _ in range(300):
            junk = bytes(b for b in rng.randbytes(rng.randint(1, 60)) if b not in (3, 10)) + b"\n"
            s.write(junk)
            deadline = time.monotonic() + 5
            line = b""
            while not line.endswith(b"\n") and time.monotonic() < deadline:
                line += s.read(1)
            assert line.startswith(b"ERR "), (junk, line)
        after = link.request("READ 0")
        assert before["valves"] == after["valves"] == "0"
        assert link.request("HELLO")["proto"] == "1"
        link.close()
    assert serial  # pyserial drove the pty


def test_power_loss_at_every_byte_offset(tmp_path):
    """The write of a new table cut at every byte offset: the old one or the new one loads."""
    from firmware.store import Store
    from shared.lut import Lut
    from tests.core.fixtures import synthetic_blob

    old, new = synthetic_blob(settle_ms=100), synthetic_blob(settle_ms=200)
    loaded = {"old": 0, "new": 0}
    for cut in range(len(new) + 1):
        d = tmp_path / str(cut)
        d.mkdir()
        (d / "lut0.bin").write_bytes(old)
        (d / "lut0.bin.new").write_bytes(new[:cut])
        data, _, why = Store(str(d)).load("lut0.bin", Lut)
        assert why is None and data in (old, new)
        loaded["new" if data == new else "old"] += 1
    assert loaded == {"old": len(new), "new": 1}

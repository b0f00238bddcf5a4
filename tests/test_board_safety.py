"""Safety and robustness through the virtual board and the serial link."""

import os
import pty
import signal
import subprocess
import sys
import threading
import time
import tty

import pytest

from host.link import Link, LinkError
from host.samples import read
from tests.targets import ROOT, needs_micropython
from tests.vboard import VBoard, run, wait_for


class LeakIn:
    """A plug-in actuator that fills by itself at 6 kPa/s (a charge valve stuck open, say)."""

    def __init__(self):
        self.p = 0.0

    def reset(self, p0_kpa):
        self.p = p0_kpa

    def step(self, dt_s, charge, discharge):
        self.p += dt_s * 6.0
        if charge:
            self.p += dt_s * 200.0 * (100.0 - self.p) / 100.0
        if discharge:
            self.p -= dt_s * 100.0 * self.p / 50.0
        self.p = max(0.0, self.p)
        return self.p


@needs_micropython
def test_board_vents_a_leak_and_latches_the_fault():
    with VBoard("--plant", "tests/test_board_safety.py:LeakIn") as board:
        link = Link(board.port, timeout_s=10)
        deadline = time.monotonic() + 60
        f = link.request("READ 0")
        while "leak" not in f["fault"] and time.monotonic() < deadline:
            f = link.request("READ 0")  # no pause: the virtual board runs 25x real time
        assert "leak" in f["fault"]
        assert f["valves"] == "2"  # venting (until the noise-free plug-in plant's reading freezes)
        st = link.request("STATUS")
        assert "leak" in st["ch0"]
        with pytest.raises(LinkError, match="FAULT"):
            link.request("SET 0 20000")
        time.sleep(0.5)
        assert "leak" in link.request("READ 0")["fault"]  # latched while it lasts
        link.close()


@needs_micropython
def test_calibration_survives_a_board_that_stops(tmp_path):
    raw = tmp_path / "lut.csv"
    args = [sys.executable, "host/calibrate.py", "--out", str(tmp_path / "lut.bin"), "--raw", str(raw), "--t-max",
            "0.4", "--budget", "40", "--holdout", "0", "--quiet", "--timeout", "5"]
    with VBoard("--orifice", "0.9") as board:
        proc = subprocess.Popen(args + ["--port", board.port], cwd=ROOT, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        assert wait_for(lambda: raw.exists() and raw.read_text().count("\n") >= 20, timeout=300)
        board.proc.send_signal(signal.SIGKILL)  # the board dies mid-sweep
        _, err = proc.communicate(timeout=120)
    assert proc.returncode == 1 and "saved in" in err and "--resume" in err and err.strip().count("\n") == 0, err
    before = read(raw)[1]
    kept = len(before)
    assert kept >= 8
    with VBoard("--orifice", "0.9") as board:
        r = run(args + ["--port", board.port, "--resume", "--json"], timeout=600)
    assert r.returncode == 0, r.stderr
    assert len(read(raw)[1]) == 40 and read(raw)[1][:kept] == before


def fake_board(reply):
    """A pty whose far end answers every line with `reply` (a board from another era)."""
    master, slave = pty.openpty()
    tty.setraw(slave)

    def serve():
        buf = b""
        while True:
            try:
                data = os.read(master, 1024)
            except OSError:
                return
            buf += data
            while b"\n" in buf:
                _, buf = buf.split(b"\n", 1)
                os.write(master, reply.encode() + b"\n")

    threading.Thread(target=serve, daemon=True).start()
    return os.ttyname(slave), slave


def test_unknown_protocol_is_refused(tmp_path):
    port, keep = fake_board("OK hello proto=9 fw=9.0.0 board=future channels=1")
    r = run([sys.executable, "host/calibrate.py", "--port", port, "--out", str(tmp_path / "x.bin")], timeout=60)
    assert r.returncode == 2 and "protocol 9" in r.stderr and "knows 1" in r.stderr
    assert r.stderr.strip().count("\n") == 0
    os.close(keep)

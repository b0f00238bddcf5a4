"""End to end on the virtual board: the firmware runs in the real MicroPython unix port, on a pty,
and the real tools (make flash with mpremote, host/calibrate.py with pyserial) talk to it."""

import json
import os
import sys

import pytest

from host.flash import local_arch
from host.link import Link
from tests.targets import needs_micropython
from tests.vboard import VBoard, run

pytestmark = needs_micropython
MPREMOTE = os.path.join(os.path.dirname(sys.executable), "mpremote")


@pytest.fixture(scope="module")
def flashed(tmp_path_factory):
    d = tmp_path_factory.mktemp("e2e")
    with VBoard("--orifice", "0.9", "--blank") as board:
        r = run(["timeout", "120", "make", "-s", "flash", f"PORT={board.port}", "LUT="], timeout=150)
        assert r.returncode == 0, r.stdout + r.stderr
        assert "flashed" in r.stdout
        # the board said what it runs native code for, and got the tick as viper code for it
        arch = local_arch()
        assert (f"the tick in viper for {arch}" if arch else "no native code") in r.stdout, r.stdout
        yield board, d


def test_flash_installed_the_firmware(flashed):
    board, _ = flashed
    r = run(["timeout", "30", MPREMOTE, "connect", board.port, "fs", "ls", ":firmware"], timeout=40)
    assert r.returncode == 0 and "app.mpy" in r.stdout, r.stdout + r.stderr
    r = run(["timeout", "30", MPREMOTE, "connect", board.port, "exec", "import sys; print(sys.implementation.name)"],
            timeout=40)
    assert r.returncode == 0 and "micropython" in r.stdout
    r = run(["timeout", "30", MPREMOTE, "connect", board.port, "soft-reset", "fs", "ls"], timeout=40)
    assert r.returncode == 0 and "main.py" in r.stdout, r.stdout + r.stderr
    r = run(["timeout", "30", MPREMOTE, "connect", board.port, "reset"], timeout=40)
    link = Link(board.port, timeout_s=10)
    assert link.hello["board"] == "pico" and link.hello["proto"] == "1"
    link.close()


def test_calibrate_install_and_step(flashed):
    board, d = flashed
    r = run([sys.executable, "host/calibrate.py", "--port", board.port, "--t-max", "0.4", "--budget", "90",
             "--holdout", "0", "--install", "--quiet", "--json", "--out", str(d / "lut.bin")], timeout=600)
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    assert summary["experiments"] == 90 and "installed" in summary
    link = Link(board.port)
    st = link.request("STATUS")
    assert "ctrl:inverse" in st["ch0"] and "lut:ok" in st["ch0"]
    link.request("STREAM 50")
    link.request("SET 0 5000")  # from a known start: the sweep may have ended anywhere
    settle_rows = []
    while not settle_rows or settle_rows[-1] - settle_rows[0] < 8000:
        f = link.telemetry(10)
        assert f is not None, "telemetry stopped"
        settle_rows.append(int(f["t_ms"]))
    link.request("SET 0 30000")
    rows = []
    while not rows or rows[-1][0] - rows[0][0] < 8000:
        f = link.telemetry(10)
        assert f is not None, "telemetry stopped"
        rows.append((int(f["t_ms"]), int(f["p0"]), int(f["v0"])))
    link.request("STREAM 0")
    link.close()
    openings = (rows[0][2] != 0) + sum(1 for a, b in zip(rows, rows[1:]) if b[2] and not a[2])
    assert 1 <= openings <= 2, openings
    assert abs(rows[-1][1] - 30000) <= 2000, rows[-1]


def test_calibrate_errors_on_bad_ports(tmp_path):
    r = run([sys.executable, "host/calibrate.py", "--port", "/dev/no-such-tty", "--out", str(tmp_path / "x.bin")])
    assert r.returncode == 2 and r.stderr.strip().count("\n") == 0
    assert "no such port" in r.stderr


def test_calibrate_on_a_board_without_firmware(tmp_path):
    with VBoard("--blank") as board:
        r = run([sys.executable, "host/calibrate.py", "--port", board.port, "--out", str(tmp_path / "x.bin")],
                timeout=60)
    assert r.returncode == 2 and "no answer from a board" in r.stderr and "make flash" in r.stderr
    assert r.stderr.strip().count("\n") == 0


def test_calibrate_on_a_busy_port(tmp_path):
    import serial

    with VBoard() as board:
        holder = serial.Serial(board.port, exclusive=True)
        try:
            r = run([sys.executable, "host/calibrate.py", "--port", board.port, "--out", str(tmp_path / "x.bin")],
                    timeout=60)
        finally:
            holder.close()
    assert r.returncode == 2 and "busy" in r.stderr, r.stderr


def test_flash_without_a_board():
    r = run(["make", "-s", "flash", "PORT=/dev/no-such-tty", "LUT="], timeout=60)
    assert r.returncode != 0
    assert "no board at /dev/no-such-tty" in r.stderr


def test_monitor_records_telemetry(flashed, tmp_path):
    board, _ = flashed
    r = run([sys.executable, "tools/monitor.py", "--port", board.port, "--seconds", "2", "--csv", str(tmp_path / "t.csv"),
             "--plot", str(tmp_path / "t.png")], timeout=120)
    assert r.returncode == 0, r.stderr
    lines = (tmp_path / "t.csv").read_text().splitlines()
    assert lines[0].startswith("t_ms,p0,r0,v0") and len(lines) > 80
    assert (tmp_path / "t.png").stat().st_size > 5000


def test_lutview(flashed):
    _, d = flashed
    r = run([sys.executable, "tools/lutview.py", str(d / "lut.bin"), "--plot", str(d / "lut.png")])
    assert r.returncode == 0 and "inflation: pressure 0..55 kPa" in r.stdout
    assert (d / "lut.png").stat().st_size > 10000
    bad = d / "bad.bin"
    bad.write_bytes((d / "lut.bin").read_bytes()[:100])
    r = run([sys.executable, "tools/lutview.py", str(bad)])
    assert r.returncode == 2 and "truncated" in r.stderr

"""The host API (host/board.py), the grasp example and the monitor's live view, against the
virtual board; and a slow board whose late replies must not be taken for the next request's."""

import json
import os
import pty
import subprocess
import sys
import threading
import time
import tty

import pytest

from host.board import BadArgument, Board, BoardFault, NoLut, Sample
from host.link import Link
from tests.targets import ROOT, needs_micropython
from tests.vboard import VBoard, run

MAX_KPA = 35.0  # the test board's limit: a long charge pulse crosses it and latches `over`


@pytest.fixture(scope="module")
def lut(tmp_path_factory):
    d = tmp_path_factory.mktemp("api")
    r = run([sys.executable, "host/calibrate.py", "--sim", "--orifice", "0.9", "--budget", "200", "--holdout", "0",
             "--quiet", "--out", str(d / "lut.bin")])
    assert r.returncode == 0, r.stderr
    return d / "lut.bin"


@pytest.fixture(scope="module")
def board(tmp_path_factory):
    cfg = json.loads((ROOT / "firmware/config.json").read_text())
    cfg["limits"]["max_kpa"] = MAX_KPA
    path = tmp_path_factory.mktemp("cfg") / "config.json"
    path.write_text(json.dumps(cfg))
    with VBoard("--orifice", "0.9", "--config", str(path)) as vb:
        yield vb


@needs_micropython
def test_board_in_kpa(board, lut, tmp_path):
    with Board(board.port, timeout_s=10) as b:
        assert b.info["board"] == "pico" and b.info["channels"] == 1 and len(b) == 1
        ch = b[0]
        assert ch.faults == ("nolut",) and ch.controller == "off"
        with pytest.raises(NoLut, match="^ERR NOLUT channel 0 has no valid LUT"):
            ch.controller = "inverse"
        bad = tmp_path / "bad.bin"
        bad.write_bytes(lut.read_bytes()[:100])
        with pytest.raises(ValueError, match="not a valid table"):
            ch.install_lut(bad)
        assert ch.install_lut(lut)["bytes"] == len(lut.read_bytes())
        assert ch.controller == "inverse" and ch.faults == ()  # a table ends the nolut fault
        ch.controller = "inverse-plus"
        assert ch.controller == "inverse-plus"

        ch.set_kpa(20)
        r = b.wait_settled(0, tol_kpa=1.0, timeout_s=10)
        # counted from set_kpa, and an idle virtual board runs ahead of the wall clock while the
        # stream starts (docstring): inexact by design; step() below times a settle exactly
        assert 0 < r.seconds < 10 and abs(r.error_kpa[0]) <= 1.0
        assert abs(ch.kpa - 20) <= 1.0 and ch.ref_kpa == 20.0
        r = b.step({0: 10}, tol_kpa=1.0, timeout_s=10)
        assert r.samples[0].ref_kpa == (10.0,) and 0 < r.seconds < 3

        samples = []
        for s in b.stream(50):
            samples.append(s)
            if len(samples) == 60:
                break
        assert all(isinstance(s, Sample) for s in samples)
        gaps = sorted(b.t_s - a.t_s for a, b in zip(samples, samples[1:]))
        assert abs(gaps[len(gaps) // 2] - 0.02) < 0.002  # 50 Hz of board time
        assert all(abs(s.kpa[0] - 10) < 2 for s in samples)

        with pytest.raises(BadArgument, match="ref_pa must lie in"):
            ch.set_kpa(500)
        with pytest.raises(IndexError, match="1 channel"):
            b[3]

        ch.pulse("charge", 0.4)  # well past the 35 kPa limit
        deadline = time.monotonic() + 20
        while "over" not in ch.faults and time.monotonic() < deadline:
            time.sleep(0.05)
        assert "over" in ch.faults
        with pytest.raises(BoardFault, match="^ERR FAULT channel 0 fault over"):
            ch.set_kpa(20)
        deadline = time.monotonic() + 20
        while ch.kpa > MAX_KPA and time.monotonic() < deadline:
            time.sleep(0.05)  # the board vents to the limit, then holds
        # Off before CLEAR: on the virtual clock many board seconds pass between two requests,
        # and the top-ups of this wall's long creep after the excursion, ten seconds after the
        # last discharge, can look like a hole to the refill watch (docs/firmware.md, `drain`).
        ch.controller = "off"
        assert ch.clear() == ()
        ch.set_kpa(15)  # accepted again

        b.stop()
        assert ch.controller == "off" and ch.read()["valves"] == 0


@needs_micropython
def test_an_exception_in_the_block_closes_the_valves(board, lut):
    with pytest.raises(RuntimeError):
        with Board(board.port, timeout_s=10) as b:
            b[0].install_lut(lut)
            b[0].set_kpa(30)
            raise RuntimeError("the user's program fails")
    with Board(board.port, timeout_s=10) as b:
        assert b[0].controller == "off" and b[0].read()["valves"] == 0


@needs_micropython
def test_grasp_example(board, lut, tmp_path):
    with Board(board.port, timeout_s=10) as b:
        b[0].clear()  # from a clean start: the tests before leave this shared board as they please
    png = tmp_path / "grasp.png"
    r = run([sys.executable, "examples/grasp.py", "--port", board.port, "--lut", str(lut), "--grip-kpa", "30",
             "--tol-kpa", "1.0", "--plot", str(png)], timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    phases = [line.split()[0] for line in r.stdout.splitlines()[2:6]]
    assert phases == ["approach", "close", "hold", "release"], r.stdout
    assert png.stat().st_size > 20000
    r = run([sys.executable, "examples/grasp.py", "--port", board.port, "--channels", "4"])
    assert r.returncode == 2 and r.stderr.strip() == f"error: the board on {board.port} has 1 channel(s); channel 4 does not exist"


@needs_micropython
def test_monitor_live_falls_back_without_a_display(board, tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    r = subprocess.run([sys.executable, "tools/monitor.py", "--port", board.port, "--live", "--seconds", "1",
                        "--plot", str(tmp_path / "m.png")], cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stderr.strip().splitlines()[0] == f"monitor: no display (DISPLAY is not set): no live view; the plot goes to {tmp_path / 'm.png'}"
    assert (tmp_path / "m.png").stat().st_size > 5000


def test_live_view_draws_frames(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from tools.monitor import LiveView

    view = LiveView(plt, 2, window_s=1.0)
    sizes = []
    for frame in range(3):
        for i in range(100):
            t = frame + i / 100
            v = 1 if i % 50 < 5 else 0
            view.add(Sample(t, (10 + t, 20 - t), (11.0, 19.0), (v, 2 * v), ((), ())))
        view.draw()
        view.fig.savefig(tmp_path / f"frame{frame}.png")
        sizes.append((tmp_path / f"frame{frame}.png").stat().st_size)
    assert min(sizes) > 10000
    lines = view.axes[0].get_lines()
    assert 99 <= len(lines[1].get_xdata()) <= 101  # the last second of board time, not all 300 samples
    assert any("charge opens (2)" == t.get_text() for t in view.axes[0].get_legend().get_texts())
    plt.close(view.fig)


class SlowBoard:
    """A board on a pty that queues what it hears and answers only after 2 s, in order."""

    def __init__(self, delay_s=2.0):
        self.master, slave = pty.openpty()
        tty.setraw(slave)
        self.port = os.ttyname(slave)
        self.slave = slave
        self.delay_s = delay_s
        self.heard = []
        threading.Thread(target=self.serve, daemon=True).start()

    def serve(self):
        start, buf = None, b""
        while True:
            try:
                data = os.read(self.master, 1024)
            except OSError:
                return
            start = start or time.monotonic()
            buf += data
            while b"\n" in buf:
                line, buf = buf.split(b"\n", 1)
                self.heard.append(line.decode())
                time.sleep(max(0.0, start + self.delay_s - time.monotonic()))
                cmd = line.split()[0].decode()
                reply = {"HELLO": "OK hello proto=1 fw=slow board=slow channels=1",
                         "STATUS": "OK status channels=1 problems=0 boot=clean"}[cmd]
                os.write(self.master, reply.encode() + b"\n")


def test_a_late_reply_is_not_taken_for_the_next_request():
    board = SlowBoard()
    link = Link(board.port, timeout_s=5)
    assert link.hello["board"] == "slow"
    assert board.heard.count("HELLO") >= 2  # the link asked again while the board was slow ...
    st = link.request("STATUS")
    assert st == {"channels": "1", "problems": "0", "boot": "clean"}  # ... and STATUS got its own reply
    link.close()

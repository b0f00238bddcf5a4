"""Valve pulses on the virtual board end on the valves' one-shot timers: a PULSE's pin is high
for the asked time within 100 us of virtual time, with 4 channels running and serial traffic."""

import json
import threading
import time

from host.link import Link
from tests.targets import ROOT, needs_micropython
from tests.vboard import VBoard


@needs_micropython
def test_pulses_are_held_for_their_time(tmp_path, monkeypatch):
    cfg = json.loads((ROOT / "firmware/config.json").read_text())
    pins = ((2, 3), (6, 7), (8, 9), (10, 11))
    cfg["channels"] = [{"charge_pin": c, "discharge_pin": d, "sensor": {"type": "i2c", "address": 40 + k},
                        "lut": f"lut{k}.bin", "controller": "hysteresis",
                        "reference": {"source": "serial", "initial_kpa": 20}} for k, (c, d) in enumerate(pins)]
    (tmp_path / "config.json").write_text(json.dumps(cfg))
    edges = tmp_path / "edges"
    monkeypatch.setenv("PNEU_VBOARD_EDGES", str(edges))
    with VBoard("--orifice", "0.9", "--channels", "4", "--config", str(tmp_path / "config.json")) as board:
        link = Link(board.port, timeout_s=10)
        for k in (1, 2, 3):
            link.request(f"SET {k} 20000")  # three channels hold 20 kPa by hysteresis meanwhile
        link.request("CTRL 0 off")
        stop = threading.Event()  # serial traffic on the same link (the port opens once)
        lock = threading.Lock()

        def traffic():
            while not stop.is_set():
                with lock:
                    link.request("STATUS")

        held = {}
        t = threading.Thread(target=traffic, daemon=True)
        t.start()
        try:
            for on_us in (20000, 37000, 100000, 250000):
                with lock:
                    edges.write_text("")
                    link.request(f"PULSE 0 charge {on_us}")
                time.sleep(0.5 + on_us / 1e6)
                with lock:
                    link.request("READ 0")
                rows = [tuple(map(int, line.split())) for line in edges.read_text().splitlines()]
                up = next(t for t, p in rows if p >> 2 & 1)
                down = next(t for t, p in rows if t > up and not p >> 2 & 1)
                held[on_us] = down - up
        finally:
            stop.set()
            t.join(10)
        link.close()
    assert all(abs(h - on) <= 100 for on, h in held.items()), held

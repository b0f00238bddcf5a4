"""The virtual board's words ahead change nothing the firmware sees: a run from boot (hysteresis
on a tight band, so the valves switch often) streams the same pressures and valves, millisecond
by millisecond, with them and without them."""

import json
import os

from host.link import Link
from tests.targets import ROOT, needs_micropython
from tests.vboard import VBoard


def stream_from_boot(tmp_path, ahead_ms, until_ms=4000):
    cfg = json.loads((ROOT / "firmware/config.json").read_text())
    cfg["hysteresis_kpa"] = [0.6, 0.6]
    cfg["channels"][0].update(controller="hysteresis", reference={"source": "serial", "initial_kpa": 30})
    path = tmp_path / f"config-{ahead_ms}.json"
    path.write_text(json.dumps(cfg))
    os.environ["PNEU_VBOARD_AHEAD_MS"] = str(ahead_ms)
    try:
        with VBoard("--orifice", "0.9", "--config", str(path)) as board:
            link = Link(board.port, timeout_s=10)
            link.request("STREAM 500")
            rows = {}
            while not rows or max(rows) < until_ms:
                f = link.telemetry(10)
                assert f is not None, "telemetry stopped"
                rows[int(f["t_ms"])] = (f["p0"], f["v0"])
            link.request("STREAM 0")
            link.close()
    finally:
        del os.environ["PNEU_VBOARD_AHEAD_MS"]
    return rows


@needs_micropython
def test_words_ahead_change_nothing(tmp_path):
    without = stream_from_boot(tmp_path, 0)
    with_ahead = stream_from_boot(tmp_path, 64)
    common = sorted(set(without) & set(with_ahead))
    assert len(common) >= 300, len(common)
    switches = sum(1 for a, b in zip(common, common[1:]) if without[a][1] != without[b][1])
    assert switches >= 5, switches  # the valves switched: partly used words ahead were taken up
    assert [without[t] for t in common] == [with_ahead[t] for t in common]

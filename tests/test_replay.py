"""Bit-exact on both interpreters: a closed-loop trace replayed tick by tick (tools/replay.py)."""

import subprocess
import sys

import pytest

from shared.controllers import config, make
from shared.lut import Lut
from sim import loop
from sim.plant import Plant
from tests.core.fixtures import synthetic_blob
from tests.targets import ROOT, needs_micropython, needs_wasm


def steps(t):
    # Steps, then a ramp (inverse-plus tracks it).  (Adaptation on every interpreter is
    # tests/core/test_plus.py's; this synthetic table is too far off the plant to settle on.)
    if t >= 12.0:
        return 20.0 + 8.0 * (t - 12.0)
    return (5.0, 30.0, 22.0, 40.0, 12.0, 20.0)[int(t / 2.0)]


@pytest.fixture(scope="module", params=["inverse", "inverse-plus", "hysteresis"])
def trace_file(request, tmp_path_factory):
    name = request.param
    blob = synthetic_blob(settle_ms=400)
    cfg = config({"band_infl_pa": 14420, "band_defl_pa": 6560})
    path = tmp_path_factory.mktemp("trace") / f"{name}.trace"
    trace = loop.Trace(path, name, cfg, blob)
    ctl = make(name, cfg, Lut(bytearray(blob)))
    res = loop.run(Plant(0.9), ctl, steps, 14.0, 5.0, trace=trace)
    trace.close()
    assert any(res["charge"]) and any(res["discharge"])
    return path


def replay(path, interp):
    return subprocess.run([sys.executable, "tools/replay.py", str(path), "--interp", interp], cwd=ROOT,
                          capture_output=True, text=True, timeout=600)


def test_replay_cpython(trace_file):
    r = replay(trace_file, "cpython")
    assert r.returncode == 0 and "compared 14000 ticks, 0 mismatches" in r.stdout, r.stdout + r.stderr


@needs_micropython
def test_replay_unix_port(trace_file):
    r = replay(trace_file, "micropython")
    assert r.returncode == 0 and "micropython: compared 14000 ticks, 0 mismatches" in r.stdout, r.stdout + r.stderr


@needs_wasm
def test_replay_wasm_port(trace_file):
    r = replay(trace_file, "micropython-wasm")
    assert r.returncode == 0 and "micropython: compared 14000 ticks, 0 mismatches" in r.stdout, r.stdout + r.stderr


def test_replay_catches_a_changed_output(trace_file, tmp_path):
    lines = trace_file.read_text().splitlines()
    k = next(i for i, line in enumerate(lines[1:], 1) if line.split()[3] == "1")
    parts = lines[k].split()
    parts[3] = "0"  # the recorded output (a supply column may follow)
    lines[k] = " ".join(parts)
    bad = tmp_path / "bad.trace"
    bad.write_text("\n".join(lines) + "\n")
    r = replay(bad, "cpython")
    assert r.returncode == 1 and "1 mismatches" in r.stdout and f"tick {k}" in r.stdout


def test_replay_missing_file():
    r = replay(ROOT / "no-such.trace", "cpython")
    assert r.returncode == 2 and "no trace file" in r.stderr

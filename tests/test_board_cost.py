"""tools/board_cost.py: the tick's instruction count and RP2040 estimate, as one JSON object."""

import json
import shutil
import sys

import pytest

from tests.targets import needs_micropython
from tests.vboard import run


@needs_micropython
def test_board_cost_json():
    r = run([sys.executable, "tools/board_cost.py", "--json", "--ticks", "400"], timeout=600)
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout)
    names = ["off", "hysteresis", "inverse", "inverse-plus"]
    for key in ("unix_us", "instructions", "rp2040_us"):
        assert sorted(res[key]) == ["1", "4"] and all(sorted(res[key][c]) == sorted(names) for c in "14")
    if shutil.which("valgrind"):
        n = res["instructions"]
        assert all(n[c][k] > 1000 for c in "14" for k in names)
        # deterministic counts: more channels and more controller cost more instructions
        assert n["4"]["off"] > 2 * n["1"]["off"] and n["1"]["inverse-plus"] > n["1"]["off"]
        assert res["rp2040_us"]["4"]["inverse-plus"] > res["rp2040_us"]["1"]["inverse-plus"]
        assert "ns" in res["estimate"]
        # the board's build ran its tick as viper code: some instructions, a small share
        v = res["native_instructions"]
        assert all(0 < v[c][k] < n[c][k] // 4 for c in "14" for k in names)
    else:
        pytest.skip("no valgrind: instructions are not counted")


def test_board_cost_refuses_a_tiny_run():
    r = run([sys.executable, "tools/board_cost.py", "--ticks", "3"])
    assert r.returncode == 2 and "--ticks must be at least 50" in r.stderr

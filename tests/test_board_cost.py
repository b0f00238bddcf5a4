"""tools/board_cost.py: the tick's instruction count and RP2040 estimate, as one JSON object."""

import json
import shutil
import sys

import pytest

from tests.targets import needs_micropython
from tests.vboard import run


def board_cost(*args):
    r = run([sys.executable, "tools/board_cost.py", "--json", "--ticks", "400", *args], timeout=600)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


@pytest.fixture(scope="module")
def on_steps():
    return board_cost()


@needs_micropython
def test_board_cost_json(on_steps):
    res = on_steps
    assert res["reference"] == "steps"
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


@needs_micropython
def test_a_reference_with_a_new_value_every_tick_costs_inverse_a_full_update_each(on_steps):
    res = board_cost("--reference", "triangle")
    assert res["reference"] == "triangle"
    if not shutil.which("valgrind"):
        pytest.skip("no valgrind: instructions are not counted")
    tri, steps = res["instructions"], on_steps["instructions"]
    for c in "14":
        # inverse runs its full update on every row: several times the instructions; inverse-plus
        # re-aims and fires on some rows, and its window keeps those that fire nothing
        assert tri[c]["inverse"] > 2 * steps[c]["inverse"]
        assert 1.2 * steps[c]["inverse-plus"] < tri[c]["inverse-plus"] < tri[c]["inverse"]
        # off follows no reference: its window holds through every row
        assert tri[c]["off"] < 1.1 * steps[c]["off"]


def test_board_cost_refuses_a_tiny_run():
    r = run([sys.executable, "tools/board_cost.py", "--ticks", "3"])
    assert r.returncode == 2 and "--ticks must be at least 50" in r.stderr


def test_board_cost_refuses_an_unknown_reference():
    r = run([sys.executable, "tools/board_cost.py", "--reference", "sine"])
    assert r.returncode == 2 and "invalid choice: 'sine'" in r.stderr

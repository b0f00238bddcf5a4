"""Plant plug-ins and the one-line errors for bad plant input (files, --plant, --plant-args)."""

import json
import subprocess
import sys

import pytest

from tests.conftest import ROOT


class LinearTank:
    """A plug-in the code has never seen: a rigid tank with linear valve flows."""

    def __init__(self, supply_kpa=100.0, tau_s=0.2):
        self.supply, self.tau = supply_kpa, tau_s
        self.p = 0.0

    def reset(self, p0_kpa):
        self.p = p0_kpa

    def step(self, dt_s, charge, discharge):
        if charge:
            self.p += dt_s / self.tau * (self.supply - self.p)
        if discharge:
            self.p -= dt_s / self.tau * self.p
        return self.p


class NoStep:
    def reset(self, p0_kpa):
        pass


def run(*args):
    return subprocess.run([sys.executable, *args], cwd=ROOT, capture_output=True, text=True, timeout=120)


def test_plugin_through_characterize():
    r = run("-m", "sim.characterize", "--plant", "tests/test_plugin.py:LinearTank",
            "--plant-args", '{"tau_s": 0.1}', "--json")
    assert r.returncode == 0, r.stderr
    rep = json.loads(r.stdout)
    # A first-order tank rises 10-90 % in tau * ln 9.
    assert rep["rise_10_90_s"] == pytest.approx(0.1 * 2.197, rel=0.05)
    assert rep["table_i_kpa"]["inflation"] == pytest.approx(100 * (1 - 2.718281828 ** -0.2), rel=0.05)


def test_plugin_by_module_name():
    r = run("-m", "sim.characterize", "--plant", "sim.plant:Plant", "--plant-args", '{"orifice_mm": 0.6}', "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["table_i_kpa"]["inflation"] > 5


def one_line_error(r, *needles):
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    for n in needles:
        assert n in lines[0], lines[0]


@pytest.mark.parametrize(
    "spec,needle",
    [
        ("no/such/file.py:Plant", "no such file"),
        ("nosuchmodule_xyz:Plant", "cannot import"),
        ("tests/test_plugin.py:Missing", "no attribute 'Missing'"),
        ("tests/test_plugin.py:NoStep", "lacks step()"),
        ("justaname", "unknown plant; built-in names are paper-0.35, paper-0.6, paper-0.9, slow-wall-0.35"),
        ("paper-0.7", "unknown plant; built-in names are"),
        ("zoo:many", "unknown plant"),
    ],
)
def test_bad_plant_spec(spec, needle):
    one_line_error(run("-m", "sim.characterize", "--plant", spec), needle)


@pytest.mark.parametrize(
    "args,needles",
    [
        ('{"supply_kpaa": 70}', ["unknown key 'supply_kpaa'"]),
        ('{"dead_volume_ml": -1}', ["'dead_volume_ml'", "> 0"]),
        ('{"piston_mass_g": 0}', ["'piston_mass_g'"]),
        ('{"orifice_mm": 0}', ["orifice"]),
        ('{"seed": "x"}', ["'seed'", "number"]),
        ('{"supply_kpa": 70', ["unparsable JSON"]),
        ("[1, 2]", ["JSON object"]),
    ],
)
def test_bad_plant_args(args, needles):
    one_line_error(run("-m", "sim.characterize", "--plant-args", args), *needles)


def edited_plant_file(tmp_path, old, new):
    text = (ROOT / "sim/plants/paper-0.9.toml").read_text()
    assert old in text
    path = tmp_path / "rig.toml"
    path.write_text(text.replace(old, new, 1))
    return path


@pytest.mark.parametrize(
    "old,new,needles",
    [
        ("dead_volume_ml = 14.0", "", ["missing key 'dead_volume_ml'"]),
        ("seed = 1", "seed = 1\nwobble = 3", ["unknown key 'wobble'"]),
        ("dead_volume_ml = 14.0", "dead_volume_ml = -14.0", ["'dead_volume_ml'", "> 0"]),
        ("orifice_mm = 0.9", "orifice_mm = 0.0", ["'orifice_mm'"]),
        ("piston_mass_g = 50.0", "piston_mass_g = -5", ["'piston_mass_g'"]),
        ("supply_kpa = 100.0", "supply_kpa = 1OO", ["unparsable TOML"]),
        ("supply_kpa = 100.0", 'supply_kpa = "lots"', ["'supply_kpa'", "number"]),
    ],
)
def test_bad_plant_file(tmp_path, old, new, needles):
    path = edited_plant_file(tmp_path, old, new)
    r = run("-m", "sim.characterize", "--plant-args", json.dumps({"file": str(path)}))
    one_line_error(r, str(path), *needles)


def test_own_plant_file_loads(tmp_path):
    path = edited_plant_file(tmp_path, "orifice_mm = 0.9", "orifice_mm = 0.8")
    r = run("-m", "sim.characterize", "--plant-args", json.dumps({"file": str(path)}), "--json")
    assert r.returncode == 0, r.stderr
    assert 8 < json.loads(r.stdout)["table_i_kpa"]["inflation"] < 14.05


def characterize(*args):
    r = run("-m", "sim.characterize", *args, "--json")
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def test_one_name_for_a_plant_everywhere():
    """``--plant paper-D`` is ``--orifice D``; ``slow-wall-D`` and ``zoo:N`` are plants of their own,
    and ``--plant-args`` overrides keys on any of them."""
    short, named = characterize("--orifice", "0.6"), characterize("--plant", "paper-0.6")
    assert short == named and named["plant"] == "paper-0.6"
    slow = characterize("--plant", "slow-wall-0.6")
    assert slow["plant"] == "slow-wall-0.6" and slow["params"]["damping_ns_per_m"] != named["params"]["damping_ns_per_m"]
    weak = characterize("--plant", "slow-wall-0.6", "--plant-args", '{"supply_kpa": 70}')
    assert weak["params"]["supply_kpa"] == 70 and weak["table_i_kpa"]["inflation"] < slow["table_i_kpa"]["inflation"]


def test_named_plants_through_evaluate_and_calibrate(tmp_path):
    r = run("-m", "sim.evaluate", "--controller", "hysteresis", "--signal", "large-step", "--plant", "slow-wall-0.9",
            "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["switches"] > 0
    r = run("host/calibrate.py", "--sim", "--plant", "zoo:5", "--budget", "40", "--holdout", "0", "--quiet", "--json",
            "--out", str(tmp_path / "lut.bin"))
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["experiments"] == 40
    header = (tmp_path / "lut.csv").read_text().splitlines()[0:12]
    assert any("zoo:5" in line for line in header), header

"""host/calibrate.py against the simulated rig: accuracy, resume, plug-ins, round trip, bad input."""

import json
import signal
import subprocess
import sys
import time

import pytest

from host import holdout
from host.invert import E_AXIS, FINE_STEPS, P_AXIS
from host.plans import PaperPlan, t_max_for
from host.rig import SimRig
from host.samples import read
from shared.blob import parse
from shared.lut import Lut
from shared.valves import CHARGE, DISCHARGE
from tests.targets import ROOT, needs_micropython, needs_wasm, run_micropython, run_wasm

CAL = [sys.executable, "host/calibrate.py"]


def calibrate(*args, timeout=900):
    return subprocess.run(CAL + list(map(str, args)), cwd=ROOT, capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def fast_0_9(tmp_path_factory):
    d = tmp_path_factory.mktemp("cal")
    r = calibrate("--sim", "--orifice", "0.9", "--out", d / "lut.bin", "--json", "--quiet", "--holdout", "200", "--seed", "7",
                  "--plot", d / "plots")
    assert r.returncode == 0, r.stderr
    return d, json.loads(r.stdout)


def test_fast_calibration_meets_accuracy_goals(fast_0_9):
    _, summary = fast_0_9
    h = summary["holdout"]
    assert h["n"] == 200  # BENCHMARKS.md's held-out set (a p95 of fewer pulses is mostly noise)
    assert h["median_kpa"] <= 0.3, h
    assert h["p95_kpa"] <= 1.0, h
    assert summary["experiments"] > 100 and summary["rig_time_s"] > 100


def test_the_fast_table_reaches_across_the_range(fast_0_9):
    # The large-step signal's widest steps, 5 -> 50 kPa and back, in one pulse each.  The vent
    # lies past the paper's valve maximum; a reach that stopped growing too soon once sent it
    # for 800 ms, and it settled at 21 kPa.
    d, _ = fast_0_9
    lut, rig = Lut((d / "lut.bin").read_bytes()), SimRig(0.9)
    for valve, p0, err in ((CHARGE, 5000, 45000), (DISCHARGE, 50000, -45000)):
        s = rig.experiment(valve, lut.on_time_us(p0, err), p0)
        assert abs(s.p_before_pa - p0) <= 500 and abs(s.p_after_pa - (p0 + err)) <= 2000, (valve, s)


def test_long_pulses_are_timed_along_the_valves_trajectory(fast_0_9):
    # At 0.9 mm one trajectory per valve tells where the long pulses settle (host/potential.py),
    # and the widest vent lands within the table's resolution: along lines between the ladder's
    # rungs it came 0.44 kPa short of 5 kPa.
    d, summary = fast_0_9
    assert summary["along_trajectory"] == ["charge", "discharge"]
    lut = Lut((d / "lut.bin").read_bytes())
    s = SimRig(0.9).experiment(DISCHARGE, lut.on_time_us(50000, -45000), 50000)
    assert abs(s.p_after_pa - (s.p_before_pa + holdout.predicted_dp(lut, s.p_before_pa, DISCHARGE, s.on_us))) <= 250, s


def test_the_paper_plans_rig_time_estimated_from_a_fast_sweep_is_within_its_stated_error(fast_0_9):
    # The fast plan stops at a share of this estimate (host/plans.py): the paper's grid at three
    # of its pressures, run on the same rig, takes about what the fast sweep's samples foretell.
    d, _ = fast_0_9
    _, samples = read(d / "lut.csv")
    plan = PaperPlan(t_max_for(0.9))
    plan.requests = [r for r in plan.requests if r.target_pa in (0, 25000, 55000)]
    rig = SimRig(0.9)
    took = sum(rig.experiment(r.valve, r.on_us, r.target_pa).rig_ms for r in plan.requests) / 1000
    assert 0.85 <= plan.rig_time_estimate_s(samples) / took <= 1.15, (plan.rig_time_estimate_s(samples), took)


def test_raw_samples_kept_with_metadata(fast_0_9):
    d, summary = fast_0_9
    meta, samples = read(d / "lut.csv")
    assert len(samples) == summary["experiments"]
    for key in ("date", "rig", "plant", "supply_kpa", "orifice_mm", "firmware", "plan"):
        assert meta.get(key), key
    assert meta["plan"] == "fast" and float(meta["supply_kpa"]) > 90


def test_plots_written(fast_0_9):
    d, summary = fast_0_9
    for p in summary["plots"]:
        assert (ROOT / p).stat().st_size > 10000 if not p.startswith("/") else __import__("os").path.getsize(p) > 10000


def test_blob_round_trip_cpython(fast_0_9):
    d, _ = fast_0_9
    header, infl, defl = parse((d / "lut.bin").read_bytes())
    assert (infl.np, defl.np) == (P_AXIS[2], P_AXIS[2])
    for t in (infl, defl):  # the fast plan's short pulses give the error axis its fine segment
        assert t.fine_n == FINE_STEPS and t.fine_de_pa < E_AXIS[1]
        assert t.e_end_pa >= E_AXIS[1] * (E_AXIS[2] - 1) > t.error_pa(t.ne - 2)
    assert "plan=fast" in header["meta"]


def dump_cpython(path):
    r = subprocess.run([sys.executable, "tests/dump_lut.py", str(path)], cwd=ROOT, capture_output=True, text=True,
                       env={"PYTHONPATH": str(ROOT)})
    assert r.returncode == 0, r.stderr
    return r.stdout


@needs_micropython
def test_blob_round_trip_unix_port(fast_0_9):
    d, _ = fast_0_9
    r = run_micropython(ROOT / "tests/dump_lut.py", d / "lut.bin")
    assert r.returncode == 0, r.stderr
    assert r.stdout == dump_cpython(d / "lut.bin")


@needs_wasm
def test_blob_round_trip_wasm_port(fast_0_9):
    d, _ = fast_0_9
    r = run_wasm(ROOT / "tests/dump_lut.py", "/lut.bin", files=[(d / "lut.bin", "/lut.bin")])
    assert r.returncode == 0, r.stderr
    assert r.stdout == dump_cpython(d / "lut.bin")


def test_resume_after_kill_gives_the_same_table(tmp_path):
    full = calibrate("--sim", "--orifice", "0.6", "--out", tmp_path / "new" / "full.bin", "--holdout", "0", "--quiet")
    assert full.returncode == 0, full.stderr  # its directory is made
    raw = tmp_path / "cut.csv"
    proc = subprocess.Popen(CAL + ["--sim", "--orifice", "0.6", "--out", str(tmp_path / "cut.bin"), "--raw", str(raw),
                                   "--holdout", "0", "--quiet"], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline:
        if raw.exists() and raw.read_text().count("\n") > 120:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done = len(read(raw)[1])
    assert 0 < done < len(read(tmp_path / "new" / "full.csv")[1])
    r = calibrate("--sim", "--orifice", "0.6", "--out", tmp_path / "cut.bin", "--raw", raw, "--resume",
                  "--holdout", "0", "--quiet", "--json")
    assert r.returncode == 0, r.stderr
    _, a_infl, a_defl = parse((tmp_path / "new" / "full.bin").read_bytes())
    _, b_infl, b_defl = parse((tmp_path / "cut.bin").read_bytes())
    for a, b in ((a_infl, b_infl), (a_defl, b_defl)):
        assert [a.cell(i, j) for i in range(a.np) for j in range(a.ne)] == \
               [b.cell(i, j) for i in range(b.np) for j in range(b.ne)]
        assert [a.dead_zone(i) for i in range(a.np)] == [b.dead_zone(i) for i in range(b.np)]
    assert read(raw)[1] == read(tmp_path / "new" / "full.csv")[1]


class TwoChamberPlant:
    """A plug-in the code has never seen: two rigid chambers joined by a restriction, linear
    valve flows and a slow creep, with a 10-bit sensor on the far chamber."""

    def __init__(self, supply_kpa=90.0, gain=8.0, link=20.0):
        self.supply, self.gain, self.link = supply_kpa, gain, link
        self.a = self.b = 0.0

    def reset(self, p0_kpa):
        self.a = self.b = p0_kpa

    def step(self, dt_s, charge, discharge):
        if charge:
            self.a += dt_s * self.gain * (self.supply - self.a) * 4
        if discharge:
            self.a -= dt_s * self.gain * self.a * 4
        flow = self.link * (self.a - self.b) * dt_s
        self.a -= flow * 0.5
        self.b += flow * 0.5
        return round(self.b * 10) / 10

    @property
    def true_kpa(self):
        return self.b


def test_model_free_on_an_unseen_plant(tmp_path):
    r = calibrate("--sim", "--plant", "tests/test_calibrate.py:TwoChamberPlant", "--t-max", "1.0",
                  "--out", tmp_path / "two.bin", "--json", "--quiet", "--holdout", "30")
    assert r.returncode == 0, r.stderr
    h = json.loads(r.stdout)["holdout"]
    assert h["median_kpa"] < 0.5 and h["n"] == 30


def one_line_failure(r, *needles):
    assert r.returncode != 0
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    for n in needles:
        assert n in lines[0], lines[0]


def test_refuses_to_overwrite_raw_without_resume(tmp_path):
    raw = tmp_path / "lut.csv"
    raw.write_text("precious\n")
    r = calibrate("--sim", "--out", tmp_path / "lut.bin", "--quiet")
    one_line_failure(r, "exists", "--resume")
    assert raw.read_text() == "precious\n"


def test_an_out_path_under_a_file_fails_before_the_sweep(tmp_path):
    (tmp_path / "tables").write_text("precious\n")
    r = calibrate("--sim", "--out", tmp_path / "tables" / "lut.bin", "--quiet")
    one_line_failure(r, "tables/lut.bin", "cannot make its directory")
    assert (tmp_path / "tables").read_text() == "precious\n"


@pytest.mark.parametrize("content,needle", [
    ("garbage\n", "corrupt raw file"),
    ("# pneu-samples/1\n# plan=fast\nvalve,on_us,target_pa,p_before_pa,p_after_pa,p_peak_pa,settle_ms,status,rig_ms\n"
     "1,20000,,0,x,0,0,0,0\n", "not an integer row"),
    ("# pneu-samples/1\n1,2,3\n", "data before the column line"),
])
def test_corrupt_raw_file(tmp_path, content, needle):
    raw = tmp_path / "lut.csv"
    raw.write_text(content)
    r = calibrate("--sim", "--out", tmp_path / "lut.bin", "--resume", "--quiet")
    one_line_failure(r, needle)
    assert raw.read_text() == content
    assert not (tmp_path / "lut.bin").exists()


def test_resume_refuses_other_settings(fast_0_9, tmp_path):
    d, _ = fast_0_9
    raw = tmp_path / "lut.csv"
    raw.write_text((d / "lut.csv").read_text())
    r = calibrate("--sim", "--orifice", "0.6", "--out", tmp_path / "lut.bin", "--resume", "--quiet")
    one_line_failure(r, "cannot resume", "plant", "paper-0.6")


def test_supply_out_of_range_writes_no_table(tmp_path):
    r = calibrate("--sim", "--orifice", "0.9", "--plant-args", '{"supply_kpa": 5}', "--out", tmp_path / "lut.bin",
                  "--quiet")
    one_line_failure(r, "supply pressure", "no table written")
    assert not (tmp_path / "lut.bin").exists()
    assert len(read(tmp_path / "lut.csv")[1]) > 0


class LeakyTank:
    """Charging does nothing lasting: the tank leaks back to 0 between pulses."""

    def __init__(self):
        self.p = 0.0

    def reset(self, p0_kpa):
        self.p = p0_kpa

    def step(self, dt_s, charge, discharge):
        if charge:
            self.p += dt_s * 50.0
        if discharge:
            self.p = max(0.0, self.p - dt_s * 50.0)
        self.p -= self.p * dt_s * 20.0
        return self.p


def test_leak_writes_no_table(tmp_path):
    r = calibrate("--sim", "--plant", "tests/test_calibrate.py:LeakyTank", "--t-max", "0.5",
                  "--out", tmp_path / "lut.bin", "--quiet", "--holdout", "0")
    one_line_failure(r, "does not grow", "no table written")
    assert not (tmp_path / "lut.bin").exists()

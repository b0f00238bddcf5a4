"""The reference zoo (sim.signals) and the score across both zoos (sim.zoo)."""

import hashlib
import json
import math
import subprocess
import sys

import pytest

from sim import bounds, cache, evaluate, signals, zoo
from tests.conftest import ROOT


def run(*args, timeout=900):
    return subprocess.run([sys.executable, *args], cwd=ROOT, capture_output=True, text=True, timeout=timeout)


@pytest.mark.parametrize("seed", range(8))
def test_zoo_references_keep_their_ranges(seed):
    steps = signals.get(f"zoo:steps:{seed}")
    assert steps.is_step and steps.duration_s >= 40
    assert all(5 <= ref <= 50 for _, _, ref in steps.steps)
    holds = [b - a for a, b, _ in steps.steps]
    assert min(holds) >= 0.5 - 1e-9 and max(holds) <= 5 + 1e-9

    grasp = signals.get(f"zoo:grasp:{seed}")
    rows = [b - a for a, b, _ in grasp.steps]
    assert min(rows) >= 0.001 - 1e-9  # a ramp's staircase rows are 1-20 ms, a CSV's resolution
    assert sum(1 for r in rows if r <= 0.02 + 1e-9) > 20  # and there are ramps
    assert max(ref for _, _, ref in grasp.steps) >= 15

    creep = signals.get(f"zoo:creep:{seed}")
    moves = [abs(b[2] - a[2]) for a, b in zip(creep.steps, creep.steps[1:])]
    assert max(moves) <= 3 + 1e-9 and all(5 <= ref <= 52 for _, _, ref in creep.steps)

    chirp = signals.get(f"zoo:chirp:{seed}")
    values = [chirp(0.01 * k) for k in range(int(chirp.duration_s * 100))]
    assert not chirp.is_step and 5 <= min(values) < max(values) <= 55


def test_zoo_references_are_seeded():
    a, b = signals.get("zoo:grasp:3"), signals.get("zoo:grasp:3")
    assert a.steps == b.steps and a.steps != signals.get("zoo:grasp:4").steps


def test_a_zoo_reference_as_csv_runs_like_the_named_one(tmp_path):
    path = tmp_path / "g.csv"
    r = run("-m", "sim.signals", "zoo:grasp:3", "--csv", str(path))
    assert r.returncode == 0, r.stderr
    flat = [x for step in signals.get("zoo:grasp:3").steps for x in step]
    assert [x for step in signals.from_csv(path).steps for x in step] == pytest.approx(flat, abs=1e-4)
    named = run("-m", "sim.evaluate", "--controller", "hysteresis", "--signal", "zoo:grasp:3", "--json")
    from_file = run("-m", "sim.evaluate", "--controller", "hysteresis", "--signal", str(path), "--json")
    assert named.returncode == 0 and from_file.returncode == 0, named.stderr + from_file.stderr
    assert json.loads(named.stdout)["rmse_kpa"] == pytest.approx(json.loads(from_file.stdout)["rmse_kpa"], rel=1e-3)


@pytest.mark.parametrize("name", ["zoo:wobble:1", "zoo:steps", "zoo:steps:x"])
def test_a_bad_zoo_reference_is_a_one_line_error(name):
    r = run("-m", "sim.evaluate", "--controller", "hysteresis", "--signal", name)
    assert r.returncode == 2 and "zoo:KIND:SEED" in r.stderr and r.stderr.count("\n") == 1, r.stderr


def test_ratios_by_hand():
    res = {("p", "s", "oracle"): {"rmse_kpa": 1.0, "switches": 10},
           ("p", "s", "inverse"): {"rmse_kpa": 2.0, "switches": 12},
           ("p", "s", "hysteresis"): {"rmse_kpa": 4.0, "switches": 30},
           ("p", "c", "inverse"): {"rmse_kpa": 3.0, "switches": 100},
           ("p", "c", "hysteresis"): {"rmse_kpa": 1.5, "switches": 50}}
    s = zoo.summarise(res, ["hysteresis"])["hysteresis"]
    assert s["rmse/oracle"] == {"median": 4.0, "p90": 4.0, "worst": 4.0, "n": 1}
    assert s["openings/oracle"]["median"] == 3.0
    assert s["rmse/inverse"]["n"] == 2 and s["rmse/inverse"]["worst"] == 2.0
    assert s["rmse/best(inverse,hysteresis)"]["median"] == pytest.approx((2.0 + 1.0) / 2)


def test_the_oracle_is_defined_where_every_step_can_settle():
    assert zoo.oracle_defined("zoo:steps:1") and zoo.oracle_defined("small-step")
    assert not zoo.oracle_defined("zoo:grasp:1") and not zoo.oracle_defined("zoo:chirp:1")


def test_zoo_command_scores_a_small_zoo(tmp_path):
    png = tmp_path / "zoo.png"
    r = run("-m", "sim.zoo", "--plants", "1", "--builtin", "", "--signals", "1", "--controllers",
            "hysteresis,inverse,oracle", "--json", "--plot", str(png))
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    runs = {(x["plant"], x["signal"], x["controller"]) for x in out["runs"]}
    assert ("zoo:0", "zoo:chirp:1", "inverse") in runs and ("zoo:0", "zoo:steps:1", "oracle") in runs
    assert ("zoo:0", "zoo:chirp:1", "oracle") not in runs
    assert out["summary"]["inverse"]["rmse/oracle"]["n"] == 3  # large-step, small-step, zoo:steps:1
    assert out["summary"]["inverse"]["rmse/inverse"]["median"] == 1.0
    assert png.stat().st_size > 10000
    n = len(out["runs"])
    assert "[calibrate 1/1] zoo:0" in r.stderr and f"[run {n}/{n}]" in r.stderr  # progress beside the JSON


def test_held_out_members_and_references():
    assert zoo.plant_list(2, (), 20) == ["zoo:20", "zoo:21"]
    assert zoo.signal_list(1, 3, paper=False) == ["zoo:steps:3", "zoo:grasp:3", "zoo:creep:3", "zoo:chirp:3"]
    r = run("-m", "sim.zoo", "--plants", "1", "--builtin", "", "--signals", "1", "--first-signal", "3",
            "--no-paper-signals", "--controllers", "hysteresis", "--json")
    assert r.returncode == 0, r.stderr
    runs = {(x["plant"], x["signal"]) for x in json.loads(r.stdout)["runs"]}
    assert runs == {("zoo:0", f"zoo:{kind}:3") for kind in zoo.KINDS}


def test_a_pair_on_several_noise_seeds_is_judged_by_its_medians():
    assert zoo.noise_args(0) is None and zoo.noise_args(2) == {"seed": zoo.NOISE_SEED0 + 2}
    runs = [{"rmse_kpa": r, "ss_rmse_kpa": ss, "switches": n} for r, ss, n in ((1.0, 0.2, 9), (4.0, 0.1, 3), (2.0, 0.3, 5))]
    assert zoo._median(runs) == {"rmse_kpa": 2.0, "ss_rmse_kpa": 0.2, "switches": 5.0, "rmse_by_noise_kpa": [1.0, 4.0, 2.0]}
    assert zoo._median(runs[:1]) == {"rmse_kpa": 1.0, "ss_rmse_kpa": 0.2, "switches": 9.0}
    r = run("-m", "sim.zoo", "--plants", "1", "--builtin", "", "--signals", "1", "--no-paper-signals",
            "--controllers", "hysteresis", "--noise-seeds", "2", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)["runs"]
    assert len(out) == 4  # one per reference: the two seeds' runs folded into one
    for x in out:
        a, b = x["rmse_by_noise_kpa"]
        assert x["rmse_kpa"] == pytest.approx((a + b) / 2)
    assert any(x["rmse_by_noise_kpa"][0] != x["rmse_by_noise_kpa"][1] for x in out)  # the noise moves a run


def test_zoo_command_rejects_bad_input():
    r = run("-m", "sim.zoo", "--controllers", "hysteresis,magic")
    assert r.returncode == 2 and "magic" in r.stderr and r.stderr.count("\n") == 1
    r = run("-m", "sim.zoo", "--first-plant", "-1")
    assert r.returncode == 2 and "--first-plant" in r.stderr and r.stderr.count("\n") == 1
    r = run("-m", "sim.zoo", "--noise-seeds", "0")
    assert r.returncode == 2 and "--noise-seeds" in r.stderr and r.stderr.count("\n") == 1
    r = run("-m", "sim.zoo", "--builtin", "paper-0.7")
    assert r.returncode == 2 and "built-in names" in r.stderr and r.stderr.count("\n") == 1


def test_the_budget_bound_of_a_moving_reference():
    sine = signals.Signal("sine", 10.0, 30.0, ss_from_s=5.0, fn=lambda t: 30.0 + 5.0 * math.sin(2 * math.pi * t))
    assert bounds.budget_rmse(sine, 0) == pytest.approx(5.0 / 2 ** 0.5, rel=1e-3)  # held where it starts
    # n instant jumps along a sine: (integral of |s|^(2/3))^(3/2) / (n sqrt(12 T)), here in closed form
    mean_cos = math.gamma(5 / 6) / (math.sqrt(math.pi) * math.gamma(4 / 3))  # the mean of |cos|^(2/3)
    want = (10.0 * mean_cos * (2 * math.pi * 5.0) ** (2 / 3)) ** 1.5 / (200 * math.sqrt(120))
    assert bounds.budget_rmse(sine, 200) == pytest.approx(want, rel=1e-3)
    ps = [2.5 * k for k in range(25)]
    fast, slow = (ps, [1e4] * 25, [1e4] * 25), (ps, [10.0] * 25, [10.0] * 25)
    assert bounds.budget_rmse(sine, 200, fast) == pytest.approx(want, rel=0.02)  # a valve far faster: jumps
    assert bounds.budget_rmse(sine, 200, fast) < bounds.budget_rmse(sine, 200)
    assert bounds.budget_rmse(sine, 200, slow) < 0.3 * want  # slower than the sine's 31 kPa/s at most times
    assert bounds.budget_rmse(sine, 400) == pytest.approx(want / 2, rel=1e-3)


def test_the_zoo_report_says_which_chirps_no_controller_reaches_within_the_openings():
    res = {}
    for p in ("zoo:0",):
        for s, hyst_n in (("zoo:chirp:1", 0), ("dynamic", 140)):
            res[(p, s, "hysteresis")] = {"rmse_kpa": 30.0, "switches": hyst_n}
            res[(p, s, "inverse")] = {"rmse_kpa": 20.0, "switches": 900}
            res[(p, s, "inverse-plus")] = {"rmse_kpa": 19.0, "switches": 1000}
    rows = {g.split(";")[0]: (fig, ok, fails) for g, fig, ok, fails in zoo.goals(res)}
    chirps = rows["chirps: inverse-plus RMSE <= min(inverse, hysteresis) with openings <= 2x hysteresis'"]
    assert chirps == ("0 of 2", False, ["zoo:0 dynamic", "zoo:0 zoo:chirp:1"])
    # no openings leave zoo:chirp:1 where it starts (a few kPa, under 20); 280 follow dynamic within 20 kPa
    reach = rows["chirps: within reach of any controller at 2x hysteresis' openings (sim/bounds.py)"]
    assert reach == ("2 of 2", None, ["zoo:0 dynamic", "zoo:0 zoo:chirp:1"])
    res[("zoo:0", "dynamic", "inverse")]["rmse_kpa"] = 0.01
    res[("zoo:0", "zoo:chirp:1", "inverse")]["rmse_kpa"] = 0.01
    reach = {g.split(";")[0]: fig for g, fig, _, _ in zoo.goals(res)}
    assert reach["chirps: within reach of any controller at 2x hysteresis' openings (sim/bounds.py)"] == "0 of 2"
    text = "\n".join(zoo.report(res, ["hysteresis", "inverse", "inverse-plus"]))
    assert "| 0 of 2 | - |" in text


def test_the_zoo_report_sorts_the_pairs_inverse_plus_loses():
    # Below inverse with hysteresis lower (its sag's head start), a hair above inverse (both at the
    # one-pulse limit), and further above it, named with the ratio.
    res = {}
    for p, plus, inv, hyst in (("zoo:0", 9.8, 9.9, 9.6), ("zoo:1", 4.002, 4.0, 5.0), ("zoo:2", 0.55, 0.5, 1.6),
                               ("zoo:3", 1.0, 1.1, 1.2)):
        for c, r in (("inverse-plus", plus), ("inverse", inv), ("hysteresis", hyst)):
            res[(p, "large-step", c)] = {"rmse_kpa": r, "ss_rmse_kpa": 0.1, "switches": 10}
    rows = {g[0]: g[1:] for g in zoo.goals(res)}
    assert rows["inverse-plus RMSE <= min(inverse, hysteresis) on >= 90 % of pairs"][0] == "25 %"
    assert rows["where inverse-plus is above min(inverse, hysteresis): at or below inverse (hysteresis lower) / "
                "within 1 % above inverse / further above it"] == ("1 / 1 / 1", None, ["zoo:2 large-step 1.10x"])


def test_the_zoo_report_names_the_small_steps_where_the_oracle_lands_below_a_tables_smallest_move():
    # The oracle knows a deterministic plant and lands within pascals; the report lists the plants
    # where the goal fails with the oracle's figure, and judges the rest apart.
    res = {}
    for p, oracle_ss, plus_ss in (("zoo:0", 0.0001, 0.03), ("zoo:1", 0.05, 0.06), ("zoo:2", 0.1, 0.25)):
        res[(p, "small-step", "oracle")] = {"rmse_kpa": 1.0, "ss_rmse_kpa": oracle_ss, "switches": 19}
        res[(p, "small-step", "inverse-plus")] = {"rmse_kpa": 1.0, "ss_rmse_kpa": plus_ss, "switches": 19}
    rows = zoo.goals(res)
    (goal,) = [r[1:] for r in rows if r[0].startswith("small steps: inverse-plus SS RMSE <= 2x")]
    assert goal == ("2.50", False, ["zoo:0 (oracle 0.0001 kPa)", "zoo:2 (oracle 0.1000 kPa)"])
    (apart,) = [r[1:3] for r in rows if r[0].startswith("small steps where the oracle's SS RMSE is at least 0.029 kPa")]
    assert apart == ("1.85 on 2 of 3", None)  # zoo:1 1.2x, zoo:2 2.5x


def _executed(fn):
    # The repository files whose code runs while fn() does (tests left out).
    files = set()

    def tracer(frame, event, arg):
        files.add(frame.f_code.co_filename)

    sys.setprofile(tracer)
    try:
        fn()
    finally:
        sys.setprofile(None)
    root = str(ROOT) + "/"
    return {f[len(root):] for f in files if f.startswith(root) and f[len(root):].split("/")[0] in ("shared", "sim", "host")}


@pytest.mark.parametrize("controller", ["hysteresis", "inverse", "inverse-plus", "oracle"])
def test_a_runs_cache_key_covers_every_file_the_run_executes(controller):
    # A zoo run is cached under the files zoo.code names; any other file it runs could change its
    # result without a new run.  Steps and, but for the oracle (a search a row), a ramp of 1 ms
    # rows, on a table of the test fixtures (the calibration's own files are named by import:
    # sim.evaluate.calibrated_lut).
    from sim.evaluate import evaluate
    from tests.core.fixtures import synthetic_blob

    ramp = [] if controller == "oracle" else [(1.6 + k / 1000, 20.0 + k / 50) for k in range(300)]
    sig = signals._staircase([(0.0, 10.0), (0.6, 30.0), (1.4, 20.0)] + ramp + [(2.6, 26.0)], "steps-and-ramp")
    blob = synthetic_blob() if controller in ("inverse", "inverse-plus") else None
    ran = _executed(lambda: evaluate(controller, sig, None, "paper-0.9", None, lut_blob=blob))
    assert {"sim/evaluate.py", "sim/plant.py", "sim/oracle.py" if controller == "oracle" else "sim/loop.py"} <= ran
    assert ran <= set(zoo.code(controller)), sorted(ran - set(zoo.code(controller)))


def test_a_controllers_own_modules_are_imported_only_by_the_dispatchers():
    # zoo.code keys a run without the modules only other controllers run, so no module a run
    # reaches may import one of them, but the two that pick a controller by its name.
    dispatchers = {"shared/controllers.py", "sim/evaluate.py"}
    for controller, own in zoo.RUNS_ONLY.items():
        key = set(zoo.code(controller))
        for other in set(zoo.RUNS_ONLY) - {controller}:
            assert not key & set(zoo.RUNS_ONLY[other]), (controller, other)
        for f in key - dispatchers:
            assert not cache.imports(f) & {g for c, fs in zoo.RUNS_ONLY.items() if c != controller for g in fs}, f
    assert "shared/hysteresis.py" in cache.imports("sim/evaluate.py")  # the scan finds imports at all
    assert {"shared/adapt.py", "shared/supply.py"} <= set(zoo.code("inverse-plus")) - set(zoo.code("inverse"))


def test_a_run_on_a_table_is_keyed_by_the_table_not_by_the_sweeps_code(monkeypatch):
    # A change to the calibration that leaves a plant's table as it was re-runs none of its
    # pairs; one that changes the table re-runs those on it.
    for c in zoo.CONTROLLERS:
        assert not set(zoo.code(c)) & {"host/plans.py", "host/invert.py", "host/rig.py", "shared/experiment.py"}, c
    assert {"host/plans.py", "host/invert.py", "shared/experiment.py", "shared/blob.py"} <= set(evaluate.calibration_code())
    tables = {"zoo:0": b"one table", "zoo:1": b"another"}
    monkeypatch.setattr(evaluate, "calibrated_lut", lambda orifice, plant, args: tables[plant])
    a, b = (zoo.run_key(p, "zoo:steps:1", "inverse-plus", None) for p in tables)
    assert a == ["zoo:0", "zoo:steps:1", "inverse-plus", hashlib.sha1(b"one table").hexdigest()] and a[-1] != b[-1]
    assert zoo.run_key("zoo:0", "zoo:steps:1", "hysteresis", {"seed": 1001}) == ["zoo:0", "zoo:steps:1", "hysteresis",
                                                                                  {"seed": 1001}]

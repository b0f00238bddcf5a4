"""inverse-plus on the simulated rig: supply compensation, the evaluate options it brings."""

import subprocess
import sys

import pytest

from host.invert import build_blob
from host.plans import make_plan, t_max_for
from host.rig import SimRig
from shared.controllers import config, make
from shared.inverse_plus import SUPPLY
from shared.lut import Lut
from sim import metrics, signals
from sim.plant import Plant
from sim.plugin import make_plant
from tests.targets import ROOT


@pytest.fixture(scope="module")
def nominal_blob():
    # A quick fast-plan calibration of the nominal 0.9 mm plant (a small budget: seconds).
    rig, t_max = SimRig(0.9), t_max_for(0.9)
    plan, samples = make_plan("fast", t_max, budget=150), []
    while (req := plan.next_request(samples)) is not None:
        samples.append(rig.experiment(req.valve, req.on_us, req.target_pa))
    blob, _ = build_blob(samples, t_max, {"plant": "paper-0.9", "supply_kpa": rig.info()["supply_kpa"]})
    return blob


def landing_error_kpa(blob, opts, p0, err):
    # One pulse from a settled p0 on a plant whose supply fell to 70 kPa; |settled - target|, taken
    # before anything fires again (a table that resolves small errors tops up what is left).
    plant = Plant(0.9, supply_kpa=70)
    plant.reset(p0)
    ctl = make("inverse-plus", config({"plus_opts": opts, "max_pa": 110000}), Lut(bytearray(blob)))
    sensed, now = p0, 0
    for k in range(4000):
        ctl.supply_pa = int(plant.sensed_supply_kpa * 1000)
        bits = ctl.update(now, int(sensed * 1000), int((p0 + err) * 1000))
        if ctl.pulses > 1:
            break
        landed = plant.true_kpa
        sensed = plant.step(1e-3, bits == 1, bits == 2)
        now += 1000
        if k == 300:
            assert ctl.pulses == 1
    return abs(landed - (p0 + err))


def test_supply_compensation_lands_charges_closer_on_a_weak_supply(nominal_blob):
    cases = ((30, 6), (40, 6), (45, 8))
    without = [landing_error_kpa(nominal_blob, 0, p0, e) for p0, e in cases]
    with_comp = [landing_error_kpa(nominal_blob, SUPPLY, p0, e) for p0, e in cases]
    assert sum(with_comp) < 0.6 * sum(without), (with_comp, without)


def test_ss_after_pulses_and_repeat_by_hand():
    sig = signals.repeat(signals.Signal("s", 2.0, 0.0, [(0.0, 2.0, 10.0)], fn=None), 2)
    assert sig.duration_s == 4.0 and [s[:2] for s in sig.steps] == [(0.0, 2.0), (2.0, 4.0)]
    t = [0.5, 1.5, 2.5, 3.5]
    run = {"t": t, "ref": [10] * 4, "p": [0, 8, 8, 9], "charge": [1, 0, 1, 0], "discharge": [0, 0, 0, 0]}
    # SS halves are t in [1, 2) and [3, 4): errors 2 and 1; after the 2nd opening (t = 2.5): only 1.
    assert metrics.summary(run, sig)["ss_rmse_kpa"] == pytest.approx((2.5) ** 0.5)
    assert metrics.summary(run, sig, ss_after_pulses=2)["ss_rmse_kpa"] == pytest.approx(1.0)


def test_bad_seeds_for_the_plus_report():
    r = subprocess.run([sys.executable, "-m", "sim.plus_report", "--seeds", "2,x"], cwd=ROOT, capture_output=True,
                       text=True)
    assert r.returncode == 2 and "--seeds '2,x'" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_bad_plus_opts_on_the_command_line():
    r = subprocess.run([sys.executable, "-m", "sim.evaluate", "--controller", "inverse-plus", "--signal",
                        "small-step", "--plus-opts", "turbo"], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 2 and "--plus-opts 'turbo'" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def fake_results(seeds=()):
    # Every job's result as run_all returns it, inverse-plus twice as good as the rest, and a
    # run record (a ramp) wherever run_all keeps one.
    from sim import plus_report

    def fake(job):
        kind, o, sig, ctl = job[:4]
        plus = ctl == "inverse-plus"
        if kind == "plans":  # no other plan changes anything here
            return {"steps": [[(0.0, 0.0, 0)] * 14 + [(0.0, 0.0, 1)] * 25] * 10}
        if kind == "any":  # below hysteresis' 2.00 from 3 added openings on
            return {"least": [2.5, 2.2, 2.1, 1.9, 1.7, 1.5, 1.3]}
        res = {"rmse_kpa": 1.0 if plus else 2.0, "ss_rmse_kpa": 0.5 if plus else 1.0, "switches": 10}
        if kind == "main" and job[5] is None:
            t = [0.005 * k for k in range(int(signals.get(sig).duration_s / 0.005))]
            res["run"] = {"t": t, "ref": [10 + x for x in t], "p": [9 + x for x in t]}
        return res

    return {plus_report.key(j): fake(j) for j in plus_report.all_jobs(seeds)}


def test_plus_report_checks_every_goal_and_reports_a_miss_as_a_miss():
    from sim import plus_report

    out = fake_results(seeds=(2,))
    assert "other plant noise seeds" not in "\n".join(plus_report.report(out))
    text = "\n".join(plus_report.report(out, seeds=(2,)))
    assert "| 0.6 mm dynamic: switches <= 2x hysteresis | holds: 10.00 / 20.00 | holds: 10.00 / 20.00 |" in text
    goals = [line for line in text.splitlines() if line.endswith(("| yes |", "| no |"))]
    assert len(goals) == 26 and all(line.endswith("| yes |") for line in goals)
    out[plus_report.key(("main", 0.9, "dynamic", "hysteresis", plus_report.ALL, None))]["switches"] = 4
    text = "\n".join(plus_report.report(out))
    assert "| 0.9 mm dynamic: switches <= 2x hysteresis | 10.00 | 8.00 | no |" in text
    assert "without ECONOMY 1.00 / 1.00 kPa with 10 /" in text  # the ablation's figures reach the findings
    assert "kPa,\n    against hysteresis' 2.00 (10 openings), so the goals need not conflict" in text
    assert "1.00 kPa (SS 0.50), below hysteresis' error" in text
    assert "| oracle's + 2 | 12: 2.10 | 12: 2.10 |" in text
    assert "12 openings reach 2.10 kPa; hysteresis' RMSE takes 13 (1.3x the oracle's)." in text
    out[plus_report.key(("any", 0.6, "large-step", "oracle", 0, None))]["least"] = [2.5] * 7
    assert "even 16 openings leave 2.50 kPa, above hysteresis'." in "\n".join(plus_report.report(out))
    out[plus_report.key(("any", 0.6, "large-step", "oracle", 0, None))]["least"] = [1.5] * 7
    assert "one opening a step, made shorter, already reaches hysteresis' RMSE" in "\n".join(plus_report.report(out))
    # SS RMSE 0.5 against a bound of 1 over the 25 s window: (1 - 0.25) 25 kPa^2 s over 2 x 2.5 s
    assert "leaves 18.75 kPa^2 s of the SS bound's squared error: a second pulse that lands 1.94 kPa off" in text
    # An SS bound below inverse-plus's own SS error and every plan's: no figure, and no plan.
    for c in ("inverse", "hysteresis"):
        out[plus_report.key(("main", 0.9, "large-step", c, plus_report.ALL, None))]["ss_rmse_kpa"] = 0.1
    text = "\n".join(plus_report.report(out))
    assert ("the least RMSE is out of reach (no plan searched keeps it), against\n    hysteresis' 2.00 (10 openings), "
            "so the goals conflict. With") in text


def test_plus_report_writes_its_plots_beside_it(tmp_path):
    from sim import plus_report

    lines = plus_report.write(fake_results(), tmp_path / "PLUS.md")
    text = (tmp_path / "PLUS.md").read_text()
    for o in plus_report.ORIFICES:
        png = tmp_path / f"plus-{o:g}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20000
        assert f"![inverse-plus at {o} mm](plus-{o:g}.png)" in text
    assert "![" not in "\n".join(lines)  # the lines for BENCHMARKS.md, whose folder has no plots
    assert text.replace("\n".join(f"![inverse-plus at {o} mm](plus-{o:g}.png)" for o in plus_report.ORIFICES) + "\n\n", "") \
        == "\n".join(lines)


def test_best_plans_picks_the_largest_gain_the_openings_and_the_ss_bound_allow():
    from types import SimpleNamespace

    from sim.step_search import SINGLE_SCALES, best_plans, describe_plans, least_ss
    sig = SimpleNamespace(duration_s=3.0, steps=[(0.0, 1.0, 10.0), (1.0, 2.0, 5.0), (2.0, 3.0, 8.0)], p0_kpa=5.0)
    # (change in SE, in SS SE, openings added) of each step's plans
    steps = [[(-4.0, 0.5, 1), (-2.0, 0.0, 1)], [(-1.0, -0.5, 1), (1.0, 0.0, 1)], [(-1.5, 0.25, 0), (-0.4, -0.25, 0)]]
    rmse, ss = 5 ** 0.5, 1.0  # squared error 15 over 3 s; SS squared error 1.5 over its 1.5 s
    def check(extra, bound, se_ss, chosen):
        r = best_plans(steps, rmse, ss, sig, extra, bound)
        assert r[:2] == pytest.approx(((se_ss[0] / 3) ** 0.5, (se_ss[1] / 1.5) ** 0.5)) and r[2] == chosen

    check(1, 1.0, (12.5, 1.25), [(1, 0), (2, 0)])  # step 1's second pulse gains SS for step 2's short one
    check(2, 1.0, (9.6, 1.25), [(0, 0), (1, 0), (2, 1)])  # ... and with two, for step 0's split too
    check(1, None, (9.5, 2.25), [(0, 0), (2, 0)])
    check(0, 1.0, (14.6, 1.25), [(2, 1)])  # no second pulse: only a single pulse that keeps the bound
    check(0, 1.1, (13.5, 1.75), [(2, 0)])
    # the least SS error of the choices within an RMSE: squared error <= 12.5 takes C+E at best
    assert least_ss(steps, rmse, ss, sig, 1, (12.5 / 3) ** 0.5) == pytest.approx((1.25 / 1.5) ** 0.5)
    assert least_ss(steps, rmse, ss, sig, 1, (5 / 3) ** 0.5) is None
    # The plans' changes were measured on the oracle's run: a run with less SS error than that
    # would go below 0 (a complex root, which crashed the plus report); it stops at 0.
    one = SimpleNamespace(duration_s=1.0, steps=[(0.0, 1.0, 10.0)], p0_kpa=5.0)
    assert best_plans([[(-0.5, -1.0, 0)]], 1.0, 0.5, one, 0)[:2] == (0.5 ** 0.5, 0.0)
    assert least_ss([[(-0.5, -1.0, 0)]], 1.0, 0.5, one, 0, 1.0) == 0.0
    m = len(SINGLE_SCALES)
    assert describe_plans([(0, m + 1), (1, m + 5), (2, 9)], sig) == \
        "5->10 kPa in two, at 0.2 / 0.25 s; 10->5 kPa in two, at 0.35 / 0.1 s; 5->8 kPa at 0.98x"


def slow_wall():
    # the plans for large steps were searched for the slow wall, where one pulse overshoots
    return make_plant(None, "slow-wall-0.9")


def test_a_two_pulse_plan_of_a_large_step_settles_on_the_target():
    from sim import oracle, step_search
    plant = slow_wall()
    plant.reset(5.0)
    single, shorter, split = step_search.step_plans(plant, 41.0, 5.0, 5.0, (0.9,), (0.35,), (0.75,))
    assert single[1:3] == (0, 0) and split[0] == int(single[0] * 0.35) and split[1] == 750 and split[3]
    assert shorter[:3] == (round(single[0] * 0.9), 0, 0) and shorter[4] < single[4]  # less overshoot ...
    assert shorter[5] > 10 * single[5]  # ... and it settles short of the target
    sim = slow_wall()
    sim.reset(5.0)
    for k in range(split[0] + split[1] + split[2]):
        sim.step(1e-3, k < split[0] or k >= split[0] + split[1], False)
    for _ in range(int(oracle.SETTLE_S * 1000)):
        sim.step(1e-3, False, False)
    assert sim.true_kpa == pytest.approx(41.0, abs=0.1)
    assert split[4] < 0.6 * single[4]  # the split halves the step's squared error ...
    assert split[5] > single[5]  # ... and the second pulse, still relaxing, costs SS error


def test_descend_finds_the_integer_minimum_and_least_keeps_the_best_within_each_opening_count():
    from sim.step_search import _least, descend
    assert descend(lambda x: (x[0] - 37) ** 2 + (x[1] + 5) ** 2, [200, 100]) == (0, [37, -5])
    # per step, (openings added, squared error) options; the first is the single pulse
    steps = [[(0, 10.0), (1, 4.0), (2, 3.0)], [(0, 8.0), (1, 5.0), (2, 1.0)], [(0, 2.0)]]
    best = _least(steps, 3)
    assert [b[0] for b in best] == [20.0, 14.0, 11.0, 7.0]
    assert best[1][1] == [1, 0, 0] and best[2][1] == [1, 1, 0] and best[3][1] == [1, 2, 0]


def test_a_free_plan_beats_one_pulse_and_none_beats_the_floor():
    from sim import step_search
    plant = slow_wall()
    plant.reset(5.0)
    charge, ticks = step_search.best_ticks(plant, 23.0, 5.0)
    one, x1 = step_search.free_plan(plant, 23.0, 2.0, charge, ticks, 1)
    two, x2 = step_search.free_plan(plant, 23.0, 2.0, charge, ticks, 2)
    floor = step_search.floor_error(plant, 23.0, 2.0, charge)
    assert len(x1) == 1 and x1[0] < ticks  # cut short: less overshoot, whatever the settled error
    assert len(x2) == 3 and floor < two < 0.7 * one
    assert one == pytest.approx(step_search.step_errors(plant, 23.0, [(0, x1[0], True)], 2.0)[0])
    assert step_search.train(x2, True) == [(0, x2[0], True), (x2[0] + x2[1], x2[2], True)]


def test_step_search_cli_rejects_an_orifice_without_a_plant_file():
    out = subprocess.run([sys.executable, "-m", "sim.step_search", "--orifice", "0.7"], cwd=ROOT,
                         capture_output=True, text=True)
    assert out.returncode == 2 and out.stderr.strip().splitlines() == [
        "error: orifice_mm=0.7 has no paper plant file; choose one of 0.35, 0.6, 0.9"]


@pytest.mark.parametrize("row_pa, row_ms", [(27, 250), (10, 20)])
def test_on_a_slow_creep_up_no_discharge_undoes_the_last_charge(nominal_blob, row_pa, row_ms):
    # A reference creeping up in small rows (zoo:creep's drifts: 0.1 kPa/s in rows of 27 Pa, and
    # 0.5 kPa/s in rows of 10 Pa).  A charge lands ahead of the rows by up to its dead zone, and
    # the rows close that error themselves; a discharge against them was undone by the next
    # charge (before: 10 charges and 10 discharges in 20 s, and 107 and 100).
    plant = Plant(0.9)
    plant.reset(30.0)
    ctl = make("inverse-plus", config({}), Lut(bytearray(nominal_blob)))
    sensed, now, last, opened, se = 30.0, 0, 0, {1: 0, 2: 0}, 0
    for k in range(20000):
        ref = 30000 + row_pa * (k // row_ms)
        bits = ctl.update(now, int(sensed * 1000), ref)
        if bits and bits != last:
            opened[bits] += 1
        last = bits
        sensed = plant.step(1e-3, bits == 1, bits == 2)
        now += 1000
        se += (plant.true_kpa * 1000 - ref) ** 2
    zone = ctl.lut.resolution_pa(ref, 1)
    assert opened[2] == 0 and 1 <= opened[1] <= 8, opened
    assert (se / 20000) ** 0.5 < 1.5 * zone  # within the table's smallest charge, as it can be

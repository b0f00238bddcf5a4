"""The held-out set: random pulses fired on a rig, judged against the table's prediction."""

from host import holdout
from host.rig import Sample
from shared.blob import build
from shared.lut import Lut
from shared.valves import CHARGE, DISCHARGE

UNIT_US = 100


def short_table():
    # 12 pressures, 51 errors of 1 kPa from 0.5 kPa; the shortest pulse is 3.2 ms, as a valve that
    # opens partly below the paper's 20 ms gives it, and 1 kPa more takes 0.7 ms more.
    cells = [32 + 7 * j for _ in range(12) for j in range(51)]
    dz = [500] * 12
    tables = [(valve, 0, 5000, 500, 1000, 1000, cells, dz) for valve in (CHARGE, DISCHARGE)]
    return Lut(build(tables, UNIT_US, 500))


class RecordingRig:
    """Lands every pulse where the table says, and keeps the on-times it was asked for."""

    def __init__(self, lut):
        self.lut, self.on_us = lut, []

    def experiment(self, valve, on_us, target_pa=None):
        self.on_us.append(on_us)
        dp = holdout.predicted_dp(self.lut, target_pa, valve, on_us) or 0
        return Sample(valve, on_us, target_pa, target_pa, target_pa + dp, target_pa + max(dp, 0), 500, 0, 600)


def test_the_held_out_short_pulses_are_timed_to_the_microsecond_from_the_shortest_the_table_knows():
    lut = short_table()
    rig = RecordingRig(lut)
    results = holdout.run(rig, lut, 200, seed=3, short_share=1.0)
    assert len(results) == 200
    assert all(3200 <= t < holdout.SHORT_US for t in rig.on_us), (min(rig.on_us), max(rig.on_us))
    assert sum(t % 1000 != 0 for t in rig.on_us) > 150  # not whole ms: between the table's on-times
    assert max(abs(e) for _, _, e in results) == 0  # a rig that lands where the table says scores 0

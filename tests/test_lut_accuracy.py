"""The integer lookup against a float reference (numpy bilinear on the same grid)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shared.blob import build
from shared.lut import Lut
from shared.pulse import PULSE, PulseTimer
from shared.valves import CHARGE, DISCHARGE

QUERIES = 100_000


def random_blob(rng, n_p, n_e, dp, de, e0, unit, fine=(0, 0)):
    tables = []
    for valve in (CHARGE, DISCHARGE):
        steps = rng.integers(0, 2500, size=(n_p, n_e))
        cells = np.minimum(np.cumsum(steps, axis=1) + rng.integers(1, 400, size=(n_p, 1)), 65535)
        dz = rng.integers(0, 3 * de, size=n_p)
        t_max = int(cells.max() - rng.integers(0, 2000))
        tables.append((valve, int(rng.integers(-5000, 5000)), dp, e0, de, t_max,
                       [int(c) for c in cells.ravel()], [int(z) for z in dz], *fine))
    return build(tables, unit, 1000, "test=accuracy"), tables


def reference(table, p, e):
    """Float bilinear of cells and dead zone, saturated at the edges and at t_max."""
    _, p0, dp, e0, de, t_max, cells, dz, fine_de, fine_n = table
    n_p = len(dz)
    c = np.asarray(cells, float).reshape(n_p, -1)
    n_e = c.shape[1]
    k = np.arange(n_e)
    errors = e0 + np.where(k <= fine_n, fine_de * k, fine_de * fine_n + de * (k - fine_n))
    ip = np.clip((p - p0) / dp, 0, n_p - 1)
    i = np.minimum(np.floor(ip).astype(int), n_p - 2)
    fp = ip - i
    ie = np.interp(e, errors, k)  # the fractional column, saturated at both ends
    j = np.minimum(np.floor(ie).astype(int), n_e - 2)
    fe = ie - j
    lo = c[i, j] * (1 - fp) + c[i + 1, j] * fp
    hi = c[i, j + 1] * (1 - fp) + c[i + 1, j + 1] * fp
    val = np.minimum(lo * (1 - fe) + hi * fe, t_max)
    zone = np.asarray(dz, float)[i] * (1 - fp) + np.asarray(dz, float)[i + 1] * fp
    return val, zone


@pytest.mark.parametrize("grid", [(13, 51, 4583, 1000, 300, 100, 0, 0), (5, 9, 16383, 16383, 0, 8191, 0, 0),
                                  (23, 41, 2500, 750, 1000, 50, 0, 0), (2, 2, 1, 1, 0, 1, 0, 0),
                                  (45, 58, 1250, 1375, 0, 10, 97, 20), (5, 9, 16383, 16383, 0, 8191, 16383, 7)])
def test_integer_lookup_within_one_unit(grid):
    n_p, n_e, dp, de, e0, unit, fine_de, fine_n = grid
    rng = np.random.default_rng(sum(grid))
    blob, tables = random_blob(rng, n_p, n_e, dp, de, e0, unit, (fine_de, fine_n))
    lut = Lut(blob)
    span_p, span_e = dp * (n_p - 1), lut.infl.e_end_pa
    # A quarter of the queries beyond the grid, the rest inside; all inputs integers in Pa.
    p = rng.integers(-span_p // 4 - 100, span_p + span_p // 4 + 100, size=QUERIES)
    e = rng.integers(1, span_e + span_e // 4 + 100, size=QUERIES)
    # Dead-zone boundary queries: the error right at the interpolated curve.
    for k, table in enumerate(tables):
        sign = 1 if k == 0 else -1
        val, zone = reference(table, p, e)
        got = np.array([lut.on_time_us(int(a), sign * int(b)) for a, b in zip(p, e)]) // unit
        inside = e >= np.ceil(zone) + 1
        outside = e <= np.floor(zone) - 1
        assert np.all(got[outside] == 0)
        assert np.max(np.abs(got[inside] - val[inside])) <= 1.0
        edge_e = np.round(zone).astype(int)
        for a, z, ref_z in zip(p[:2000], edge_e[:2000], zone[:2000]):
            res = lut.resolution_pa(int(a), sign)
            assert abs(res - ref_z) <= 0.5 + 1e-9
            assert lut.on_time_us(int(a), sign * (res - 1)) == 0 or res == 0
            assert lut.on_time_us(int(a), sign * max(res, 1)) > 0 or val.max() == 0


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 4), st.integers(-2000, 400000), st.integers(0, 50000),
                          st.integers(1, 5000)), min_size=1, max_size=60))
def test_pulse_timer_interlock_and_cap(commands):
    timer = PulseTimer(150000)
    now = 0
    on_since = None
    for kind, on_us, settle_us, dt in commands:
        if kind in (CHARGE, DISCHARGE):
            timer.start(now, kind, on_us, settle_us)
            on_since = now
        elif kind == 3:
            timer.abort()
        out = timer.update(now)
        assert out in (0, CHARGE, DISCHARGE)
        if out:
            assert timer.state == PULSE and now - on_since < 150000
        now += dt

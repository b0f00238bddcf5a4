# Blob parsing and the integer lookup.  Same cases on CPython, the unix port and WebAssembly.

from shared.blob import BlobError, build, meta_dict, parse
from shared.lut import Lut
from shared.valves import CHARGE, DISCHARGE
from tests.core.fixtures import (DE, DP, E0, FINE_DE, FINE_N, INFL_DESC, NE, NE_FINE, NP, P0, SETTLE_MS, UNIT_US,
                                 fine_blob, patched, raises, synthetic_blob, synthetic_cells)


def test_header_round_trip():
    header, infl, defl = parse(synthetic_blob())
    assert header["version"] == (2, 0)
    assert header["time_unit_us"] == UNIT_US and header["settle_ms"] == 1500
    assert meta_dict(header["meta"]) == {"plant": "synthetic", "orifice_mm": "0.9", "supply_kpa": "100.0"}
    assert (infl.p0_pa, infl.dp_pa, infl.np, infl.e0_pa, infl.de_pa, infl.ne) == (P0, DP, NP, E0, DE, NE)
    assert infl.valve == 1 and defl.valve == 2 and infl.fine_n == 0
    cells = synthetic_cells(NP, NE, 3)
    assert infl.cell(3, 7) == cells[3 * NE + 7]


def test_grid_nodes_are_exact():
    lut = Lut(synthetic_blob())
    for i in range(NP):
        for j in range(0, NE, 5):
            p, e = P0 + i * DP, E0 + j * DE
            if e >= lut.resolution_pa(p, e):
                assert lut.on_time_us(p, e) == lut.infl.cell(i, j) * UNIT_US
                assert lut.on_time_us(p, -e) == lut.defl.cell(i, j) * UNIT_US


def test_two_segment_error_axis():
    lut = Lut(fine_blob())
    t = lut.infl
    assert (t.fine_de_pa, t.fine_n, t.ne) == (FINE_DE, FINE_N, NE_FINE)
    knee = E0 + FINE_N * FINE_DE
    assert [t.error_pa(j) for j in (0, 1, FINE_N, FINE_N + 1, NE_FINE - 1)] == \
        [E0, E0 + FINE_DE, knee, knee + DE, knee + (NE_FINE - 1 - FINE_N) * DE]
    assert t.e_end_pa == t.error_pa(NE_FINE - 1)
    for i in (0, 5, NP - 1):
        p = P0 + i * DP
        for j in range(NE_FINE):
            e = t.error_pa(j)
            if e >= lut.resolution_pa(p, e):
                assert lut.on_time_us(p, e) == t.cell(i, j) * UNIT_US
                assert lut.on_time_us(p, -e) == lut.defl.cell(i, j) * UNIT_US
    # Between nodes each segment interpolates over its own step, rounding half up.
    for j, step in ((3, FINE_DE), (FINE_N - 1, FINE_DE), (FINE_N, DE), (20, DE)):
        c0, c1 = t.cell(2, j), t.cell(2, j + 1)
        for f in (1, step // 3, step // 2, step - 1):
            want = c0 + ((c1 - c0) * f + step // 2) // step
            assert lut.on_time_us(2 * DP, t.error_pa(j) + f) == want * UNIT_US, (j, f)
    assert lut.on_time_us(2 * DP, 10 ** 6) == t.cell(2, NE_FINE - 1) * UNIT_US


def test_reads_version_1_as_a_uniform_axis():
    # Version 1 wrote the fine segment's bytes as reserved zeros: a uniform error axis.
    lut = Lut(patched(synthetic_blob(), 4, "<B", 1))
    assert lut.header["version"] == (1, 0) and lut.infl.fine_n == 0
    assert lut.on_time_us(2 * DP, E0 + 10 * DE) == lut.infl.cell(2, 10) * UNIT_US


def test_rejects_a_fine_segment_without_a_coarse_step():
    blob = fine_blob()
    for off, fmt, v in ((28, "<H", NE_FINE - 1), (26, "<H", 0), (26, "<H", 20000)):
        assert "fine segment" in str(raises(BlobError, parse, patched(blob, INFL_DESC + off, fmt, v)))


def test_midpoints_round_half_up():
    lut = Lut(synthetic_blob())
    # Between two error nodes whose cells differ by an odd count, the half rounds up.
    c0, c1 = lut.infl.cell(2, 10), lut.infl.cell(2, 11)
    assert (c1 - c0) % 2 == 1
    assert lut.on_time_us(2 * DP, E0 + 10 * DE + DE // 2) == (c0 + (c1 - c0 + 1) // 2) * UNIT_US


def test_dead_zone_gives_zero():
    lut = Lut(synthetic_blob())
    for p in (0, 12345, 30000, 55000):
        zone = lut.resolution_pa(p, 1)
        assert lut.on_time_us(p, zone - 1) == 0
        assert lut.on_time_us(p, zone) > 0
        zone_d = lut.resolution_pa(p, -1)
        assert lut.on_time_us(p, -(zone_d - 1)) == 0
        assert lut.on_time_us(p, -zone_d) > 0
    assert lut.on_time_us(20000, 0) == 0


def test_an_error_below_a_valves_least_dead_zone_is_inside_it_at_every_pressure():
    # on_time_us answers such an error without interpolating (every row of a chirp asks one), and
    # inverse-plus's _far likewise: the answer must be the interpolation's own, 0, everywhere
    # (the least entry bounds every interpolated zone), and the bound must be the least entry.
    dz_in = [900, 760, 610, 455, 520, 700, 820, 905, 1000, 1100, 1200, 1300]  # least mid-table
    dz_out = [300, 310, 280, 350, 400, 452, 500, 560, 640, 700, 760, 277]  # least at the top
    lut = Lut(build([(CHARGE, P0, DP, E0, DE, 5000, synthetic_cells(NP, NE, 3), dz_in),
                     (DISCHARGE, P0, DP, E0, DE, 5000, synthetic_cells(NP, NE, 1), dz_out)], UNIT_US, SETTLE_MS, ""))
    assert (lut.zmin_in, lut.zmin_out) == (455, 277)
    for p in range(P0 - 4000, P0 + NP * DP + 4000, 173):
        for e in (1, 200, 454):
            assert lut.on_time_us(p, e) == 0 and lut.resolution_pa(p, e) > e, (p, e)
        for e in (1, 276):
            assert lut.on_time_us(p, -e) == 0 and lut.resolution_pa(p, -e) > e, (p, e)
    assert lut.on_time_us(P0 + 3 * DP, 455) > 0 and lut.on_time_us(P0 + (NP - 1) * DP, -277) > 0


def test_zone_floor_is_the_least_resolution_over_a_stretch():
    # inverse-plus narrows its quiet window at rest by it, so it must never exceed the
    # resolution anywhere in the stretch (and it is attained: a row's entry).
    lut = Lut(synthetic_blob())
    for sign in (1, -1):
        for lo, hi in ((-3000, -100), (0, 0), (1234, 7777), (9000, 31000), (52000, 90000)):
            z = lut.zone_floor(sign, lo, hi)
            least = min(lut.resolution_pa(p, sign) for p in range(lo, hi + 1, 37))
            assert z <= least and z <= lut.resolution_pa(hi, sign), (sign, lo, hi, z, least)
            row = lut.infl if sign > 0 else lut.defl
            assert z in [lut.resolution_pa(row.p0_pa + i * row.dp_pa, sign) for i in range(row.np)]


def test_saturates_outside_the_grid():
    lut = Lut(synthetic_blob())
    top = P0 + (NP - 1) * DP
    assert lut.on_time_us(top + 40000, 9000) == lut.on_time_us(top, 9000)
    assert lut.on_time_us(-30000, 9000) == lut.on_time_us(P0, 9000)
    # Beyond the error axis: the last column, never above t_max.
    big = lut.on_time_us(20000, 10 ** 6)
    assert big == lut.on_time_us(20000, E0 + (NE - 1) * DE)
    assert big <= lut.infl.t_max * UNIT_US
    assert lut.max_on_us == 5000 * UNIT_US


def test_valve_tables_are_separate():
    lut = Lut(synthetic_blob())
    assert lut.on_time_us(40000, 8000) > lut.on_time_us(40000, -8000)


def test_monotone_in_error():
    for lut in (Lut(synthetic_blob()), Lut(fine_blob())):
        for p in (0, 7777, 25000, 54999):
            last = 0
            for e in range(0, 52000, 125):
                t = lut.on_time_us(p, e)
                assert t >= last
                last = t


def test_rejects_wrong_magic():
    blob = bytearray(synthetic_blob())
    blob[0:4] = b"XLUT"
    assert "magic" in str(raises(BlobError, parse, bytes(blob)))


def test_rejects_unknown_major_version():
    for major in (0, 3):
        assert "major version %d" % major in str(raises(BlobError, parse, patched(synthetic_blob(), 4, "<B", major)))


def test_accepts_newer_minor_version():
    assert parse(patched(synthetic_blob(), 5, "<B", 7))[0]["version"] == (2, 7)


def test_rejects_bad_crc():
    blob = bytearray(synthetic_blob())
    blob[100] ^= 0x40
    assert "CRC" in str(raises(BlobError, parse, bytes(blob)))


def test_rejects_every_truncation():
    blob = synthetic_blob()
    for n in range(len(blob)):
        e = raises(BlobError, parse, blob[:n])
        assert "truncated" in str(e), (n, str(e))


def test_rejects_trailing_bytes():
    assert "size mismatch" in str(raises(BlobError, parse, synthetic_blob() + b"\x00"))


def test_rejects_empty_axes():
    blob = synthetic_blob()
    for off, n in ((6, 0), (6, 1), (12, 0), (12, 1)):
        e = raises(BlobError, parse, patched(blob, INFL_DESC + off, "<H", n))
        assert "at least 2 points" in str(e)


def test_rejects_zero_steps():
    blob = synthetic_blob()
    for off in (4, 10):
        assert "steps" in str(raises(BlobError, parse, patched(blob, INFL_DESC + off, "<H", 0)))


def test_rejects_axes_beyond_the_data():
    blob = synthetic_blob()
    e = raises(BlobError, parse, patched(blob, INFL_DESC + 12, "<H", 200))
    assert "past the end" in str(e)
    e = raises(BlobError, parse, patched(blob, INFL_DESC + 16, "<I", 10 ** 6))
    assert "past the end" in str(e)

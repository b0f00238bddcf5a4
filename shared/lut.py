# Integer lookup of the inverted tables: on-time from (pressure, pressure error).
#
# Bilinear interpolation over the (pressure, |error|) grid, in two stages (along pressure, then
# along error); the pressure axis is uniform, the error axis uniform in each of its two segments
# (shared/blob.py).  Rounding rule: every stage rounds half up,
#     lerp(a, b, f, d) = a + ((b - a) * f + d // 2) // d
# so the result is within 1 table unit of exact bilinear interpolation.  The header limits
# (|b - a| <= 65535, 0 <= f <= d <= 16383) keep each product below 2**30, the small-int range
# of a 32-bit board.  Inputs are Pa and must lie within +-2**29.
# Errors below the dead-zone curve give 0 (no pulse can make that change); outside the grid the
# inputs saturate at its edges and the result never exceeds the table's t_max.

from shared.blob import parse


class Lut:
    def __init__(self, data):
        # data: bytes, or a bytearray for a table that inverse-plus may adapt in place
        self.data = data
        self.header, self.infl, self.defl = parse(data)
        self.unit_us = self.header["time_unit_us"]
        self.settle_us = self.header["settle_ms"] * 1000
        self.max_on_us = max(self.infl.t_max, self.defl.t_max) * self.unit_us
        self._i = 0  # last _locate: pressure row and remainder in Pa (scratch, overwritten)
        self._fp = 0
        self._j = 0  # last _locate_e: error column and remainder in Pa (scratch)
        self._fe = 0
        self._de = 1
        # Each valve's least dead zone: an error below it is inside the zone at every pressure,
        # so the hot path answers it without interpolating (the zones never adapt).
        self.zmin_in = self._zone_min(self.infl.buf, self.infl.dz_off, self.infl.dz_off + 2 * (self.infl.np - 1))
        self.zmin_out = self._zone_min(self.defl.buf, self.defl.dz_off, self.defl.dz_off + 2 * (self.defl.np - 1))

    def _locate(self, t, p_pa):
        dp = t.dp_pa
        u = p_pa - t.p0_pa
        if u <= 0:
            self._i = 0
            self._fp = 0
            return
        i = u // dp
        if i >= t.np - 1:
            self._i = t.np - 2
            self._fp = dp
        else:
            self._i = i
            self._fp = u - i * dp

    def _zone(self, t):
        buf = t.buf
        o = t.dz_off + 2 * self._i
        z0 = buf[o] | (buf[o + 1] << 8)
        z1 = buf[o + 2] | (buf[o + 3] << 8)
        dp = t.dp_pa
        return z0 + ((z1 - z0) * self._fp + (dp >> 1)) // dp

    def resolution_pa(self, p_pa, err_pa):
        # Smallest change a pulse of the valve that err_pa calls for can make at p_pa.
        t = self.infl if err_pa >= 0 else self.defl
        self._locate(t, p_pa)
        return self._zone(t)

    def zone_floor(self, err_pa, lo_pa, hi_pa):
        # The least resolution of the table err_pa calls for over readings lo_pa..hi_pa: every
        # interpolated one there lies between its rows' entries, so none is smaller.
        t = self.infl if err_pa >= 0 else self.defl
        self._locate(t, hi_pa)
        hi_pa = t.dz_off + 2 * (self._i + 1)  # the last row entry that counts, its offset
        self._locate(t, lo_pa)
        return self._zone_min(t.buf, t.dz_off + 2 * self._i, hi_pa)

    def _zone_min(self, buf, o, end):
        # The least of the 16-bit dead-zone entries at offsets o..end of buf.
        z = 65535
        while o <= end:
            v = buf[o] | (buf[o + 1] << 8)
            if v < z:
                z = v
            o += 2
        return z

    def _locate_e(self, t, e):
        # _locate's clamping along the error axis and its two segments (kept apart: the hot path
        # returns no tuple); _de is the step of the segment found.
        v = e - t.e0_pa
        if v <= 0:
            self._j = 0
            self._fe = 0
            self._de = t.fine_de_pa if t.fine_n else t.de_pa
            return
        if v < t.knee_pa:
            de = t.fine_de_pa
            j = v // de
            self._j = j
            self._fe = v - j * de
            self._de = de
            return
        de = t.de_pa
        self._de = de
        v -= t.knee_pa
        j = v // de + t.fine_n
        if j >= t.ne - 1:
            self._j = t.ne - 2
            self._fe = de
        else:
            self._j = j
            self._fe = v - (j - t.fine_n) * de

    def _units(self, t):
        # Bilinear on-time (table units, unclamped) at the last _locate and _locate_e.
        buf = t.buf
        dp = t.dp_pa
        de = self._de
        fp = self._fp
        fe = self._fe
        o = t.table_off + 2 * (self._i * t.ne + self._j)
        c00 = buf[o] | (buf[o + 1] << 8)
        c01 = buf[o + 2] | (buf[o + 3] << 8)
        o += 2 * t.ne
        c10 = buf[o] | (buf[o + 1] << 8)
        c11 = buf[o + 2] | (buf[o + 3] << 8)
        a = c00 + ((c10 - c00) * fp + (dp >> 1)) // dp
        b = c01 + ((c11 - c01) * fp + (dp >> 1)) // dp
        return a + ((b - a) * fe + (de >> 1)) // de

    def on_time_us(self, p_pa, err_pa):
        if err_pa > 0:
            if err_pa < self.zmin_in:
                return 0
            t = self.infl
            e = err_pa
        elif err_pa < 0:
            if -err_pa < self.zmin_out:
                return 0
            t = self.defl
            e = -err_pa
        else:
            return 0
        self._locate(t, p_pa)
        if e < self._zone(t):
            return 0
        self._locate_e(t, e)
        c = self._units(t)
        if c > t.t_max:
            c = t.t_max
        return c * self.unit_us

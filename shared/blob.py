# LUT blob layout, version 2: the one definition that host (writer) and board (parser) share.
# Documented in docs/lut-format.md.  Little-endian throughout; a CRC32 closes the blob.
#
# header (32 bytes at offset 0)
#   0  4s  magic b"PLUT"          12 u16 time_unit_us (on-time unit)   20 u32 meta_offset
#   4  u8  version major           14 u16 settle_ms                     24 u32 reserved (0)
#   5  u8  version minor           16 u16 n_tables (2)                  28 u32 reserved (0)
#   6  u16 header_size (table descriptors start here)
#   8  u32 total_size (bytes, CRC included)    18 u16 meta_len
# table descriptor (32 bytes each, inflation first, then deflation)
#   0  i32 p0_pa     pressure axis start      12 u16 ne             error axis points
#   4  u16 dp_pa     pressure axis step       14 u16 t_max          largest on-time, units
#   6  u16 np        pressure axis points     16 u32 table_offset   np*ne u16, row per pressure
#   8  u16 e0_pa     first |error|            20 u32 dz_offset      np u16: dead zone, Pa
#   10 u16 de_pa     error axis step          24 u8 valve (1 charge, 2 discharge), 1 reserved
#                                             26 u16 fine_de_pa, 28 u16 fine_n, 2 reserved
# The error axis has two segments: fine_n steps of fine_de_pa from e0_pa (where a valve that opens
# partly makes its change bend), then steps of de_pa.  fine_n = 0 is a uniform axis: version 1,
# whose reserved bytes are 0, reads as that.
# metadata: UTF-8 "key=value" lines; last 4 bytes: CRC32 of everything before them.

import struct
from binascii import crc32

from shared.compat import const
from shared.valves import CHARGE, DISCHARGE

MAGIC = b"PLUT"
VERSION_MAJOR = const(2)
VERSION_MINOR = const(0)
HEADER_FMT = "<4sBBHIHHHHIII"
TABLE_FMT = "<iHHHHHHIIBxHH2x"
HEADER_SIZE = const(32)
TABLE_SIZE = const(32)
CRC_SIZE = const(4)

# Limits that keep every product in the integer lookup below 2**30 (see shared/lut.py), and
# the longest on-time (65535 units) below 2**29 us, the largest interval ticks_add accepts.
MAX_STEP_PA = const(16383)
MAX_UNIT_US = const(8191)
MAX_SPAN_PA = const(1 << 20)


class BlobError(ValueError):
    pass


def _u16(buf, off):
    return buf[off] | (buf[off + 1] << 8)


def build(tables, time_unit_us, settle_ms, meta=""):
    """Pack a blob.  tables: [(valve, p0_pa, dp_pa, e0_pa, de_pa, t_max, cells, dz[, fine_de_pa,
    fine_n])] with cells a row-major list of np*ne on-times in units, dz a list of np dead-zone
    changes in Pa and the error axis's fine segment, if any, last."""
    meta_b = meta.encode()
    descs = []
    body = b""
    off = HEADER_SIZE + TABLE_SIZE * len(tables)
    for valve, p0, dp, e0, de, t_max, cells, dz, *fine in tables:
        fine_de, fine_n = fine or (0, 0)
        n_p = len(dz)
        n_e = len(cells) // n_p
        data = struct.pack("<%dH" % len(cells), *cells) + struct.pack("<%dH" % n_p, *dz)
        descs.append(struct.pack(TABLE_FMT, p0, dp, n_p, e0, de, n_e, t_max, off, off + 2 * len(cells), valve,
                                 fine_de, fine_n))
        body += data
        off += len(data)
    total = off + len(meta_b) + CRC_SIZE
    head = struct.pack(HEADER_FMT, MAGIC, VERSION_MAJOR, VERSION_MINOR, HEADER_SIZE, total,
                       time_unit_us, settle_ms, len(tables), len(meta_b), off, 0, 0)
    blob = head + b"".join(descs) + body + meta_b
    return blob + struct.pack("<I", crc32(blob) & 0xFFFFFFFF)


class Table:
    # One valve's inverted table, read in place from the blob buffer (no copy).
    def __init__(self, buf, base, size):
        (self.p0_pa, self.dp_pa, self.np, self.e0_pa, self.de_pa, self.ne, self.t_max,
         self.table_off, self.dz_off, self.valve, self.fine_de_pa, self.fine_n) = struct.unpack_from(TABLE_FMT, buf, base)
        if self.valve != CHARGE and self.valve != DISCHARGE:
            raise BlobError("table valve must be 1 (charge) or 2 (discharge), got %d" % self.valve)
        if self.np < 2 or self.ne < 2:
            raise BlobError("table axes need at least 2 points, got %dx%d" % (self.np, self.ne))
        if not (1 <= self.dp_pa <= MAX_STEP_PA and 1 <= self.de_pa <= MAX_STEP_PA):
            raise BlobError("axis steps must lie in 1..%d Pa, got %d and %d" % (MAX_STEP_PA, self.dp_pa, self.de_pa))
        if abs(self.p0_pa) > MAX_SPAN_PA or self.dp_pa * (self.np - 1) > MAX_SPAN_PA:
            raise BlobError("pressure axis beyond +-%d Pa" % MAX_SPAN_PA)
        if self.fine_n and not (self.fine_n < self.ne - 1 and 1 <= self.fine_de_pa <= MAX_STEP_PA):
            raise BlobError("error axis fine segment needs fewer than %d steps of 1..%d Pa, got %d of %d"
                            % (self.ne - 1, MAX_STEP_PA, self.fine_n, self.fine_de_pa))
        self.knee_pa = self.fine_de_pa * self.fine_n  # where the fine segment ends, above e0_pa
        self.e_end_pa = self.e0_pa + self.knee_pa + self.de_pa * (self.ne - 1 - self.fine_n)
        if self.e_end_pa > MAX_SPAN_PA:
            raise BlobError("error axis beyond %d Pa" % MAX_SPAN_PA)
        end = size - CRC_SIZE
        if self.table_off + 2 * self.np * self.ne > end or self.dz_off + 2 * self.np > end:
            raise BlobError("table data runs past the end of the blob")
        if self.table_off < HEADER_SIZE or self.dz_off < HEADER_SIZE:
            raise BlobError("table data overlaps the header")
        self.buf = buf

    def cell(self, i_p, i_e):
        return _u16(self.buf, self.table_off + 2 * (i_p * self.ne + i_e))

    def error_pa(self, i_e):
        # The error of column i_e (host tools; the lookup locates errors in shared/lut.py)
        if i_e <= self.fine_n:
            return self.e0_pa + self.fine_de_pa * i_e
        return self.e0_pa + self.knee_pa + self.de_pa * (i_e - self.fine_n)

    def dead_zone(self, i_p):
        return _u16(self.buf, self.dz_off + 2 * i_p)


def parse(data):
    """Check a blob and return (header dict, inflation Table, deflation Table).

    Raises BlobError naming the problem; never reads outside the buffer."""
    buf = memoryview(data)
    size = len(buf)
    if size < HEADER_SIZE + CRC_SIZE:
        raise BlobError("truncated: %d bytes is shorter than the header" % size)
    (magic, major, minor, header_size, total, unit_us, settle_ms, n_tables, meta_len, meta_off,
     _, _) = struct.unpack_from(HEADER_FMT, buf, 0)
    if magic != MAGIC:
        raise BlobError("wrong magic %r, expected %r" % (bytes(magic), MAGIC))
    if not 1 <= major <= VERSION_MAJOR:
        raise BlobError("unknown major version %d (this firmware reads 1..%d)" % (major, VERSION_MAJOR))
    if total != size:
        raise BlobError("truncated: header says %d bytes, got %d" % (total, size) if size < total
                        else "size mismatch: header says %d bytes, got %d" % (total, size))
    stored = struct.unpack_from("<I", buf, size - CRC_SIZE)[0]
    if crc32(buf[: size - CRC_SIZE]) & 0xFFFFFFFF != stored:
        raise BlobError("bad CRC")
    if n_tables != 2:
        raise BlobError("expected 2 tables (inflation, deflation), got %d" % n_tables)
    if header_size < HEADER_SIZE or header_size + TABLE_SIZE * n_tables > size - CRC_SIZE:
        raise BlobError("bad header size %d" % header_size)
    if not 1 <= unit_us <= MAX_UNIT_US:
        raise BlobError("time unit must lie in 1..%d us, got %d" % (MAX_UNIT_US, unit_us))
    if meta_off + meta_len > size - CRC_SIZE:
        raise BlobError("metadata runs past the end of the blob")
    infl = Table(buf, header_size, size)
    defl = Table(buf, header_size + TABLE_SIZE, size)
    if infl.valve != CHARGE or defl.valve != DISCHARGE:
        raise BlobError("tables must be inflation (charge) then deflation (discharge)")
    header = {"version": (major, minor), "time_unit_us": unit_us, "settle_ms": settle_ms,
              "meta": bytes(buf[meta_off: meta_off + meta_len]).decode()}
    return header, infl, defl


def meta_dict(text):
    """The metadata lines as a dict of strings."""
    out = {}
    for line in text.split("\n"):
        if "=" in line:
            k, v = line.split("=", 1)
            out[k] = v
    return out


def reseal(buf):
    """Rewrite the CRC of a blob held in a bytearray whose tables were changed in place."""
    n = len(buf) - CRC_SIZE
    c = crc32(memoryview(buf)[:n]) & 0xFFFFFFFF
    for k in range(CRC_SIZE):
        buf[n + k] = (c >> (8 * k)) & 0xFF

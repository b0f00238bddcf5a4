# Prints everything the board would read from a LUT blob, identically on any interpreter:
#     micropython tests/dump_lut.py lut.bin      python tests/dump_lut.py lut.bin
import sys

from shared.lut import Lut


def dump(path):
    f = open(path, "rb")
    lut = Lut(f.read())
    f.close()
    h = lut.header
    print("version %d.%d unit_us %d settle_ms %d" % (h["version"][0], h["version"][1], h["time_unit_us"], h["settle_ms"]))
    print("meta %s" % h["meta"].replace("\n", ";"))
    for t in (lut.infl, lut.defl):
        print("table valve=%d p0=%d dp=%d np=%d e0=%d de=%d ne=%d t_max=%d fine_de=%d fine_n=%d" % (
            t.valve, t.p0_pa, t.dp_pa, t.np, t.e0_pa, t.de_pa, t.ne, t.t_max, t.fine_de_pa, t.fine_n))
        print("dz " + " ".join(str(t.dead_zone(i)) for i in range(t.np)))
        for i in range(t.np):
            print("row %d %s" % (i, " ".join(str(t.cell(i, j)) for j in range(t.ne))))
    # A grid of lookups through the same integer path the controller uses.
    for p in range(-5000, 65001, 3333):
        print("p %d %s" % (p, " ".join(str(lut.on_time_us(p, e)) for e in range(-60000, 60001, 2777))))
        print("p %d small %s" % (p, " ".join(str(lut.on_time_us(p, e)) for e in range(-6000, 6001, 97))))


dump(sys.argv[1])

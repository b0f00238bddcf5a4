"""Inspect a LUT blob: print its header and tables' axes, and draw it like the paper's Fig. 5.

    python tools/lutview.py lut.bin [--plot lut.png]
"""

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from shared.blob import meta_dict  # noqa: E402
from shared.lut import Lut  # noqa: E402


def describe(lut, size):
    h = lut.header
    lines = [f"LUT v{h['version'][0]}.{h['version'][1]}, {size} bytes, on-time unit {h['time_unit_us']} us, "
             f"settle {h['settle_ms']} ms"]
    for k, v in meta_dict(h["meta"]).items():
        lines.append(f"  {k}: {v}")
    for name, t in (("inflation", lut.infl), ("deflation", lut.defl)):
        zone = [t.dead_zone(i) for i in range(t.np)]
        reach = [z for z in zone if z < 65535]
        fine = f", {t.fine_de_pa} Pa apart up to {t.error_pa(t.fine_n) / 1000:g} kPa" if t.fine_n else ""
        lines.append(f"  {name}: pressure {t.p0_pa / 1000:g}..{(t.p0_pa + t.dp_pa * (t.np - 1)) / 1000:g} kPa "
                     f"({t.np} points), |error| {t.e0_pa / 1000:g}..{t.e_end_pa / 1000:g} kPa "
                     f"({t.ne} points{fine}), on-time up to {t.t_max * lut.unit_us / 1000:g} ms, dead zone "
                     + (f"{min(reach) / 1000:.2f}..{max(reach) / 1000:.2f} kPa" if reach else "everywhere"))
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("lut", type=Path)
    ap.add_argument("--plot", metavar="FILE.png", help="heat maps of both tables (default: next to the blob)")
    args = ap.parse_args(argv)
    try:
        data = args.lut.read_bytes()
        lut = Lut(data)
    except OSError as e:
        print(f"error: {args.lut}: cannot read ({e.strerror})", file=sys.stderr)
        return 2
    except ValueError as e:
        print(f"error: {args.lut}: {e}", file=sys.stderr)
        return 2
    print(describe(lut, len(data)))
    from host.plots import plot_lut

    out = args.plot or str(args.lut.with_suffix(".png"))
    plot_lut(lut, out, args.lut.name)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

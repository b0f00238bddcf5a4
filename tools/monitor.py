"""Live telemetry from a board (real or virtual): print it, save it as CSV, plot it.

    python tools/monitor.py --port /dev/ttyACM0 [--hz 50] [--seconds 10] [--csv run.csv] [--plot run.png]
                            [--set KPA] [--channel N]

The board streams `T` lines (docs/protocol.md); times are the board's own, so a virtual board's
run is in simulated seconds.
"""

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from host.link import Link, LinkError  # noqa: E402
from shared.protocol import request  # noqa: E402


def collect(link, seconds, show=True):
    rows = []
    while not rows or (rows[-1]["t_ms"] - rows[0]["t_ms"]) < seconds * 1000:
        f = link.telemetry(5.0)
        if f is None:
            raise LinkError("telemetry stopped")
        row = {k: int(v) for k, v in f.items()}
        rows.append(row)
        if show:
            chans = sorted(k[1:] for k in row if k.startswith("p"))
            text = "  ".join(f"ch{c} {row['p' + c] / 1000:7.2f} kPa (ref {row['r' + c] / 1000:6.2f}, valves "
                             f"{row['v' + c]})" for c in chans)
            print(f"\r{(row['t_ms'] - rows[0]['t_ms']) / 1000:7.2f} s  {text}", end="", file=sys.stderr, flush=True)
    if show:
        print(file=sys.stderr)
    return rows


def write_csv(rows, path):
    keys = list(rows[0])
    with open(path, "w") as f:
        f.write(",".join(keys) + "\n")
        for r in rows:
            f.write(",".join(str(r.get(k, "")) for k in keys) + "\n")


def plot(rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = [(r["t_ms"] - rows[0]["t_ms"]) / 1000 for r in rows]
    fig, ax = plt.subplots(figsize=(9, 3.5))
    for c in sorted(k[1:] for k in rows[0] if k.startswith("p")):
        ax.plot(t, [r["p" + c] / 1000 for r in rows], label=f"ch{c} pressure")
        ax.plot(t, [r["r" + c] / 1000 for r in rows], "--", label=f"ch{c} reference")
    ax.set_xlabel("board time (s)")
    ax.set_ylabel("kPa")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--port", required=True)
    ap.add_argument("--hz", type=int, default=50)
    ap.add_argument("--seconds", type=float, default=10.0, help="board time to record")
    ap.add_argument("--set", type=float, metavar="KPA", help="set this reference first")
    ap.add_argument("--channel", type=int, default=0)
    ap.add_argument("--csv", help="save the telemetry here")
    ap.add_argument("--plot", help="plot it here (PNG)")
    args = ap.parse_args(argv)
    try:
        link = Link(args.port)
        if args.set is not None:
            link.request(request("SET", args.channel, int(args.set * 1000)))
        link.request(request("STREAM", args.hz))
        try:
            rows = collect(link, args.seconds)
        finally:
            link.request(request("STREAM", 0))
            link.close()
    except LinkError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if args.csv:
        write_csv(rows, args.csv)
    if args.plot:
        plot(rows, args.plot)
    print(f"recorded {len(rows)} samples over {(rows[-1]['t_ms'] - rows[0]['t_ms']) / 1000:.1f} s of board time"
          + (f"; wrote {args.csv}" if args.csv else "") + (f"; wrote {args.plot}" if args.plot else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())

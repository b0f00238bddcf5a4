"""A grasp cycle through the host API: approach, close to a grip pressure, hold, release.

    python examples/grasp.py --port /dev/ttyACM0 [--channels 0,1] [--grip-kpa 40] [--hold-s 2]
                             [--controller inverse-plus] [--lut lut0.bin] [--plot grasp.png]

Works the same on a real board and on a virtual one (python -m sim.board --pty prints its
port).  Prints each phase's settle time and error, and saves a plot of the whole cycle.  The
channels need a table for inverse and inverse-plus: run host/calibrate.py --install first, or
pass --lut.
"""

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from host.board import Board, LinkError, NotSettled  # noqa: E402


RELEASE_TOL_KPA = 2.0  # open is open: near atmosphere the exhaust has little pressure left to push with


def grasp(b, channels, approach_kpa, grip_kpa, hold_s, tol_kpa, timeout_s):
    """Run the cycle; returns (report rows, samples, phases) for printing and the plot."""
    rows, phases = [], []
    with b.recording(hz=100) as samples:  # one stream for the whole cycle: the plot has no gaps
        for name, kpa, tol in (("approach", approach_kpa, tol_kpa), ("close", grip_kpa, tol_kpa),
                               ("hold", grip_kpa, None), ("release", 0.0, max(tol_kpa, RELEASE_TOL_KPA))):
            if tol is None:
                seen = b.watch(hold_s)
                rows.append((name, kpa, hold_s, max(abs(s.kpa[k] - s.ref_kpa[k]) for s in seen for k in channels)))
            else:
                try:
                    r = b.step({k: kpa for k in channels}, tol_kpa=tol, timeout_s=timeout_s)
                except NotSettled as e:
                    raise NotSettled(f"{name} to {kpa:g} kPa: {e}", e.samples) from None
                seen = r.samples
                rows.append((name, kpa, r.seconds, max(abs(e) for e in r.error_kpa)))
            phases.append((name, seen[0].t_s, seen[-1].t_s))
    return rows, samples, phases


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--port", required=True, help="the board's serial port (or a virtual board's pty)")
    ap.add_argument("--channels", default="0", help="channel indices, comma-separated (default 0)")
    ap.add_argument("--controller", default="inverse-plus", choices=("inverse-plus", "inverse", "hysteresis"))
    ap.add_argument("--lut", help="install this table on each channel first (host/calibrate.py's lut.bin)")
    ap.add_argument("--approach-kpa", type=float, default=8.0, help="pre-shape pressure (default 8)")
    ap.add_argument("--grip-kpa", type=float, default=40.0, help="grip pressure (default 40)")
    ap.add_argument("--hold-s", type=float, default=2.0, help="board time to hold the grip (default 2)")
    ap.add_argument("--tol-kpa", type=float, default=0.5, help="settled within this (default 0.5)")
    ap.add_argument("--timeout-s", type=float, default=10.0, help="board time a phase may take (default 10)")
    ap.add_argument("--plot", default="grasp.png", help="where to save the plot (default grasp.png)")
    args = ap.parse_args(argv)
    try:
        channels = [int(c) for c in args.channels.split(",")]
    except ValueError:
        ap.error(f"--channels takes indices like 0,1, not {args.channels!r}")
    try:
        with Board(args.port) as b:
            for k in channels:
                if not 0 <= k < len(b):
                    raise LinkError(f"the board on {args.port} has {len(b)} channel(s); channel {k} does not exist")
                if args.lut:
                    b[k].install_lut(args.lut)
                b[k].set_kpa(0)  # released first: the controller starts from no stale reference
                b[k].controller = args.controller
            print(f"{b.info['board']} (firmware {b.info['firmware']}) on {args.port}: channels "
                  f"{args.channels}, {args.controller}")
            rows, samples, phases = grasp(b, channels, args.approach_kpa, args.grip_kpa, args.hold_s, args.tol_kpa,
                                          args.timeout_s)
    except NotSettled as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    except (LinkError, OSError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"{'phase':<9} {'kPa':>6} {'time (s)':>9} {'error (kPa)':>12}")
    for name, kpa, t, err in rows:
        what = "held" if name == "hold" else "settled"
        print(f"{name:<9} {kpa:6.1f} {t:9.3f} {err:12.3f}   ({what}; error {'max over the hold' if name == 'hold' else 'at settling'})")
    from host.plots import plot_samples

    plot_samples(samples, args.plot, f"grasp cycle, {args.controller}", phases)
    print(f"wrote {args.plot}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

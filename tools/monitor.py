"""Live telemetry from a board (real or virtual): watch it, save it as CSV, plot it.

    python tools/monitor.py --port /dev/ttyACM0 [--hz 50] [--seconds 10] [--live] [--csv run.csv]
                            [--plot run.png] [--set KPA] [--channel N]

--live draws pressure and reference per channel as they stream, with the valve openings
marked; without a display it says so and saves the plot instead.  Times are the board's own,
so a virtual board's run is in simulated seconds.
"""

import argparse
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from host.board import Board, LinkError  # noqa: E402

REDRAW_S = 0.1  # wall time between live frames
FALLBACK_PLOT = "monitor.png"


def no_display():
    """Why a live window cannot open here (a one-line reason), or None when it can."""
    try:
        import matplotlib  # noqa: F401  (is it installed?)
    except ImportError:
        return "matplotlib is not installed (pip install -r requirements-plots.txt)"
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return "no display (DISPLAY is not set)"
    import matplotlib.pyplot as plt

    backend = plt.get_backend().lower()
    if backend in ("agg", "pdf", "ps", "svg", "cairo", "template") or "inline" in backend:
        return f"matplotlib's backend {backend} cannot open a window"
    return None


class LiveView:
    """A figure that follows the stream: the last window_s of board time, one panel per channel."""

    def __init__(self, plt, channels, window_s=10.0):
        from host.plots import draw_samples

        self.plt, self.draw_samples, self.window_s = plt, draw_samples, window_s
        self.fig, axes = plt.subplots(channels, 1, figsize=(9, 2.2 + 1.8 * channels), sharex=True, squeeze=False)
        self.axes = list(axes[:, 0])
        self.samples = []

    def add(self, sample):
        self.samples.append(sample)

    def draw(self):
        if not self.samples:
            return
        t_end = self.samples[-1].t_s
        shown = [s for s in self.samples[-20000:] if t_end - s.t_s <= self.window_s]
        self.draw_samples(self.axes, shown)
        self.fig.canvas.draw_idle()

    def is_open(self):
        return self.plt.fignum_exists(self.fig.number)


def collect(board, hz, seconds, view=None, show=None):
    show = sys.stderr.isatty() if show is None else show  # a running line is for people, not logs
    samples, last_draw = [], 0.0
    for s in board.stream(hz):
        samples.append(s)
        if view is not None:
            view.add(s)
            if time.monotonic() - last_draw >= REDRAW_S:
                last_draw = time.monotonic()
                view.draw()
                view.plt.pause(0.001)
                if not view.is_open():
                    break  # the user closed the window
        if show:
            text = "  ".join(f"ch{k} {p:7.2f} kPa (ref {r:6.2f}, valves {v})"
                             for k, (p, r, v) in enumerate(zip(s.kpa, s.ref_kpa, s.valves)))
            print(f"\r{s.t_s - samples[0].t_s:7.2f} s  {text}", end="", file=sys.stderr, flush=True)
        if s.t_s - samples[0].t_s >= seconds:
            break
    if show:
        print(file=sys.stderr)
    return samples


def write_csv(samples, path):
    n = len(samples[0].kpa)
    with open(path, "w") as f:
        f.write(",".join(["t_ms"] + [f"{c}{k}" for k in range(n) for c in "prvf"]) + "\n")
        for s in samples:
            cells = [str(round(s.t_s * 1000))]
            for k in range(n):
                cells += [str(round(s.kpa[k] * 1000)), str(round(s.ref_kpa[k] * 1000)), str(s.valves[k]),
                          "+".join(s.faults[k]) or "none"]
            f.write(",".join(cells) + "\n")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--port", required=True)
    ap.add_argument("--hz", type=int, default=50)
    ap.add_argument("--seconds", type=float, default=10.0, help="board time to record")
    ap.add_argument("--live", action="store_true", help="draw the stream as it comes")
    ap.add_argument("--set", type=float, metavar="KPA", help="set this reference first")
    ap.add_argument("--channel", type=int, default=0)
    ap.add_argument("--csv", help="save the telemetry here")
    ap.add_argument("--plot", help="plot it here (PNG)")
    args = ap.parse_args(argv)
    if not 1 <= args.hz <= 500:
        ap.error("--hz must lie in 1..500")
    view, why = None, None
    if args.live:
        why = no_display()
        if why:
            args.plot = args.plot or FALLBACK_PLOT
            print(f"monitor: {why}: no live view; the plot goes to {args.plot}", file=sys.stderr)
    try:
        with Board(args.port) as b:
            if args.live and not why:
                import matplotlib.pyplot as plt

                plt.ion()
                view = LiveView(plt, len(b))
            if args.set is not None:
                if not 0 <= args.channel < len(b):
                    raise LinkError(f"the board on {args.port} has {len(b)} channel(s); --channel {args.channel} "
                                    "does not exist")
                b[args.channel].set_kpa(args.set)
            samples = collect(b, args.hz, args.seconds, view)
    except LinkError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if not samples:
        print("error: the board sent no telemetry", file=sys.stderr)
        return 2
    if args.csv:
        write_csv(samples, args.csv)
    if args.plot:
        from host.plots import plot_samples

        plot_samples(samples, args.plot, f"{args.port}, {args.hz} Hz")
    print(f"recorded {len(samples)} samples over {samples[-1].t_s - samples[0].t_s:.1f} s of board time"
          + (f"; wrote {args.csv}" if args.csv else "") + (f"; wrote {args.plot}" if args.plot else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())

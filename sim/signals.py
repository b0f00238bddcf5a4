"""The paper's test signals (Sec. VI, reconstructed in DESIGN), the reference zoo, and CSV references.

A signal is a reference function of time, a duration, the settled starting pressure, and the
constant-reference segments that the steady-state metric looks at.

The reference zoo, ``zoo:KIND:SEED``: seeded generators of what a gripper is asked to do, the same
signal for the same seed on every machine.
  steps  random levels in 5-50 kPa held 0.5-5 s
  grasp  approach, ramps of any slope written as staircases of 1-20 ms rows (as a CSV would give
         them), holds with small adjustments, release; two to four grasps
  creep  slow drifts (0.1-2 kPa/s, as 0.25 s rows) and small steps (0.3-3 kPa) about a level
  chirp  a sine or a chirp of random band (0.05-1.5 Hz) and amplitude about a random level
``python -m sim.signals NAME --csv FILE`` writes any signal as a ``t_s,ref_kpa`` CSV.
"""

import argparse
import bisect
import csv
import math
import random
import re
from dataclasses import dataclass, field


@dataclass
class Signal:
    name: str
    duration_s: float
    p0_kpa: float
    steps: list = field(default_factory=list)  # [(t_start, t_end, ref_kpa)] for step signals
    ss_from_s: float | None = None  # continuous signals: SS RMSE after this time
    fn: object = None

    def __call__(self, t):
        return self.fn(t)

    @property
    def is_step(self):
        return bool(self.steps)


def _held(steps):
    starts = [s[0] for s in steps]

    def ref(t):
        return steps[max(0, bisect.bisect_right(starts, t) - 1)][2]

    return ref


def large_step():
    steps = []
    for k, a in enumerate((45, 36, 27, 18, 9)):
        steps.append((10.0 * k, 10.0 * k + 5.0, 5.0 + a))
        steps.append((10.0 * k + 5.0, 10.0 * k + 10.0, 5.0))
    return Signal("large-step", 50.0, 5.0, steps, fn=_held(steps))


def small_step():
    steps, t = [], 0.0
    for b in (10, 20, 30, 40, 50):
        for ref in (b, b + 2, b, b + 5):
            steps.append((t, t + 2.0, float(ref)))
            t += 2.0
    return Signal("small-step", 40.0, 10.0, steps, fn=_held(steps))


def dynamic():
    def ref(t):
        return 27.5 + 22.5 * math.sin(2 * math.pi * (0.1 * t + 0.0045 * t * t))

    return Signal("dynamic", 100.0, 27.5, ss_from_s=5.0, fn=ref)


class SignalError(ValueError):
    pass


def from_csv(path):
    """A reference held between rows of a ``t_s,ref_kpa`` CSV; ends at the last row's time."""
    try:
        with open(path, newline="") as f:
            rows = list(csv.reader(f))
    except OSError as e:
        raise SignalError(f"{path}: cannot read ({e.strerror})") from None
    if not rows or [c.strip() for c in rows[0]] != ["t_s", "ref_kpa"]:
        raise SignalError(f"{path}: the first line must be the header t_s,ref_kpa")
    points = []
    for n, row in enumerate(rows[1:], 2):
        if not row or not "".join(row).strip():
            continue
        try:
            t, p = float(row[0]), float(row[1])
        except (ValueError, IndexError):
            raise SignalError(f"{path}:{n}: expected two numbers, got {','.join(row)[:40]!r}") from None
        if not (math.isfinite(t) and math.isfinite(p)):
            raise SignalError(f"{path}:{n}: values must be finite")
        if points and t <= points[-1][0]:
            raise SignalError(f"{path}:{n}: times must increase")
        points.append((t, p))
    if len(points) < 2:
        raise SignalError(f"{path}: needs at least two rows")
    if points[0][0] != 0.0:
        raise SignalError(f"{path}: the first row must be at t_s = 0")
    steps = [(points[i][0], points[i + 1][0], points[i][1]) for i in range(len(points) - 1)]
    return Signal(str(path), points[-1][0], points[0][1], steps, fn=_held(steps))


def repeat(signal, n):
    """A step signal played n times over, back to back (the drift studies' longer runs)."""
    if n < 1:
        raise SignalError(f"--repeat {n}: must be at least 1")
    if not signal.is_step:
        raise SignalError("--repeat applies to step signals")
    d = signal.duration_s
    steps = [(a + k * d, b + k * d, ref) for k in range(n) for a, b, ref in signal.steps]
    return Signal(f"{signal.name}x{n}", d * n, signal.p0_kpa, steps, fn=_held(steps))


def _staircase(points, name):
    """A step signal from (t, ref) rows, each held until the next; the last row's time ends it."""
    steps = [(points[i][0], points[i + 1][0], points[i][1]) for i in range(len(points) - 1)]
    return Signal(name, points[-1][0], points[0][1], steps, fn=_held(steps))


def _ramp(points, t, p_from, p_to, slope_kpa_s, row_s):
    """Append a ramp from p_from to p_to as rows row_s apart; returns the time it ends."""
    n = max(1, int(round(abs(p_to - p_from) / slope_kpa_s / row_s)))
    for k in range(1, n + 1):
        points.append((round(t + k * row_s, 6), round(p_from + (p_to - p_from) * k / n, 4)))
    return t + n * row_s


def zoo_steps(rng, name):
    t, points = 0.0, []
    while t < 40.0:
        points.append((round(t, 6), round(rng.uniform(5.0, 50.0), 3)))
        t += rng.uniform(0.5, 5.0)
    points.append((round(t, 6), points[-1][1]))
    return _staircase(points, name)


def zoo_grasp(rng, name):
    rest = rng.uniform(0.0, 8.0)
    points, t = [(0.0, round(rest, 3))], 0.0
    for _ in range(rng.randint(2, 4)):
        row = rng.choice((0.001, 0.002, 0.005, 0.01, 0.02))  # a CSV's row period
        t += rng.uniform(0.5, 2.0)  # approach
        points.append((round(t, 6), round(rest, 3)))
        grip = rng.uniform(15.0, 50.0)
        t = _ramp(points, t, rest, grip, rng.uniform(5.0, 150.0), row)  # close
        for _ in range(rng.randint(0, 2)):  # hold, adjusting the grip a little
            t += rng.uniform(0.5, 2.5)
            grip = min(55.0, max(10.0, grip + rng.uniform(-5.0, 5.0)))
            points.append((round(t, 6), round(grip, 3)))
        t += rng.uniform(1.0, 4.0)
        points.append((round(t, 6), round(grip, 3)))
        t = _ramp(points, t, grip, rest, rng.uniform(10.0, 300.0), row)  # release
    points.append((round(t + rng.uniform(1.0, 2.0), 6), round(rest, 3)))
    return _staircase(points, name)


def zoo_creep(rng, name):
    base = p = rng.uniform(15.0, 40.0)
    points, t = [(0.0, round(p, 3))], 0.0
    while t < 40.0:
        if rng.random() < 0.5:  # a small step, held
            p = min(52.0, max(5.0, p + rng.choice((-1, 1)) * rng.uniform(0.3, 3.0)))
            t += rng.uniform(1.0, 4.0)
            points.append((round(t, 6), round(p, 3)))
        else:  # a slow drift
            goal = min(52.0, max(5.0, base + rng.uniform(-8.0, 8.0)))
            t = _ramp(points, t, p, goal, rng.uniform(0.1, 2.0), 0.25)
            p = goal
    points.append((round(t + 2.0, 6), round(p, 3)))
    return _staircase(points, name)


def zoo_chirp(rng, name):
    level = rng.uniform(15.0, 35.0)
    amp = rng.uniform(2.0, min(level - 5.0, 55.0 - level))
    f0 = math.exp(rng.uniform(math.log(0.05), math.log(1.0)))
    f1 = f0 if rng.random() < 0.3 else math.exp(rng.uniform(math.log(f0), math.log(1.5)))  # a sine or a chirp
    dur = 40.0
    k = (f1 - f0) / (2.0 * dur)

    def ref(t):
        return level + amp * math.sin(2 * math.pi * (f0 * t + k * t * t))

    return Signal(name, dur, level, ss_from_s=5.0, fn=ref)


ZOO = {"steps": zoo_steps, "grasp": zoo_grasp, "creep": zoo_creep, "chirp": zoo_chirp}
_ZOO_NAME = re.compile(r"^zoo:([a-z]+):(\d+)$")
BUILT_IN = {"large-step": large_step, "small-step": small_step, "dynamic": dynamic}


def get(name):
    """A signal by name: a built-in one, ``zoo:KIND:SEED`` or a CSV file."""
    if name in BUILT_IN:
        return BUILT_IN[name]()
    if name.startswith("zoo:"):
        m = _ZOO_NAME.match(name)
        if not m or m.group(1) not in ZOO:
            raise SignalError(f"--signal {name!r}: expected zoo:KIND:SEED with KIND one of {', '.join(ZOO)}")
        return ZOO[m.group(1)](random.Random(name), name)
    return from_csv(name)


def write_csv(signal, path, row_s=0.01):
    """The signal as a ``t_s,ref_kpa`` CSV: its rows, or a continuous one sampled every row_s."""
    if signal.is_step:
        rows = [(a, ref) for a, _, ref in signal.steps] + [(signal.duration_s, signal.steps[-1][2])]
    else:
        n = int(round(signal.duration_s / row_s))
        rows = [(k * row_s, signal(k * row_s)) for k in range(n + 1)]
    with open(path, "w", newline="") as f:
        f.write("t_s,ref_kpa\n")
        for t, ref in rows:
            f.write(f"{t:.6f},{ref:.4f}\n")


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m sim.signals", description="Write a test signal as a CSV.")
    ap.add_argument("signal", help="large-step | small-step | dynamic | zoo:KIND:SEED (KIND: " + ", ".join(ZOO) + ")")
    ap.add_argument("--csv", metavar="FILE", required=True, help="write t_s,ref_kpa rows here")
    ap.add_argument("--row", type=float, default=0.01, help="row period for a continuous signal, s (default 0.01)")
    a = ap.parse_args(argv)
    try:
        sig = get(a.signal)
        write_csv(sig, a.csv, a.row)
    except (SignalError, OSError) as e:
        print(f"error: {e}", file=__import__("sys").stderr)
        raise SystemExit(2)
    print(f"{a.csv}: {sig.name}, {sig.duration_s:g} s, {len(sig.steps) or int(round(sig.duration_s / a.row)) + 1} rows")


if __name__ == "__main__":
    main()

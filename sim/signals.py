"""The paper's test signals (Sec. VI, reconstructed in DESIGN) and CSV references.

A signal is a reference function of time, a duration, the settled starting pressure, and the
constant-reference segments that the steady-state metric looks at.
"""

import csv
import math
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
        k = 0
        for i, s in enumerate(starts):
            if t >= s:
                k = i
        return steps[k][2]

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


BUILT_IN = {"large-step": large_step, "small-step": small_step, "dynamic": dynamic}


def get(name):
    return BUILT_IN[name]() if name in BUILT_IN else from_csv(name)

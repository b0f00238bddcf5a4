# A stored reference sequence: (time, pressure) steps held until the next one, optionally
# looping (a grasp cycle, say).  File lines: "t_ms pressure_pa"; '#' starts a comment.

import array

from shared.compat import ticks_diff


class SequenceError(ValueError):
    pass


class Sequence:
    def __init__(self, text, loop=False):
        times, refs = [], []
        for n, line in enumerate(text.split("\n"), 1):
            line = line.split("#", 1)[0].strip()
            if not line:
                continue
            parts = line.split()
            if len(parts) != 2:
                raise SequenceError("sequence line %d: expected 't_ms pressure_pa'" % n)
            try:
                t, p = int(parts[0]), int(parts[1])
            except ValueError:
                raise SequenceError("sequence line %d: not integers" % n)
            if times and t <= times[-1]:
                raise SequenceError("sequence line %d: times must increase" % n)
            times.append(t)
            refs.append(p)
        if not times or times[0] != 0:
            raise SequenceError("sequence must start at t_ms 0")
        self.times = array.array("i", times)
        self.refs = array.array("i", refs)
        self.loop = loop
        self.period_ms = times[-1] if loop else 0
        self.k = 0  # index of the step in force (scratch, moves forward)
        self.start(0)

    def start(self, now_us):
        # Time is summed tick by tick, not taken as one difference from the start: a ticks
        # difference is only valid up to 2**29 us (9 minutes), and sequences run for hours.
        self.last = now_us
        self.ms = 0  # into the sequence (into the period when looping)
        self.us = 0  # and the microseconds not yet a whole ms
        self.k = 0

    def read(self, now_us):
        d = ticks_diff(now_us, self.last)
        self.last = now_us
        n = len(self.times)
        if d > 0 and (self.loop or self.k + 1 < n):  # a finished sequence holds its last step
            self.us += d
            self.ms += self.us // 1000
            self.us %= 1000
            if self.loop and self.period_ms > 0 and self.ms >= self.period_ms:
                self.ms %= self.period_ms
                self.k = 0
        while self.k + 1 < n and self.times[self.k + 1] <= self.ms:
            self.k += 1
        return self.refs[self.k]

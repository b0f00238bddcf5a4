"""Valve pulses ended by a one-shot timer, as a board's are (firmware/hal.py, shared/pulse.py).

A board's loop ticks every millisecond, but its timer closes a timed pulse on the microsecond:
a 3.5 ms pulse lets 3.5 ms of gas through, not the four whole ticks the loop sees it open in.
Where a valve starts to open, one millisecond is worth up to a kilopascal (0.6 mm: 3 ms moves
0.16 kPa, 4 ms 0.98), so a simulator that rounded pulses to its tick would miss every short
correction by up to that much, on the rig's calibration as in the loop.  The plant still steps
once a tick, except across a pulse's end, where it steps to the end and then the rest.
"""

from shared.valves import CHARGE, DISCHARGE


class TimedValves:
    """Drives a plant from a tick's valve bits and the timed pulses it is told of (hw())."""

    def __init__(self):
        self.valve = 0  # the valve of the running timed pulse (0: none)
        self.left_us = 0  # ... and how long it stays open
        self.spent = 0  # a valve whose timed pulse has ended: closed until the bits drop it

    def hw(self, valve, on_us):
        # A pulse timer's hook: this pulse starts in the tick about to be stepped.
        self.valve = valve
        self.left_us = on_us
        self.spent = 0

    def step(self, plant, dt_us, bits):
        """Advance the plant one tick; returns what it senses at the tick's end."""
        if self.spent and not bits & self.spent:
            self.spent = 0
        bits &= ~self.spent  # the timer closed it; the loop has not yet noticed
        v = self.valve
        if v and not bits & v:
            self.valve = v = 0  # closed early by the loop (a fault, STOP): the timer is cancelled
        if v and self.left_us < dt_us:
            on_us = self.left_us
            self.valve, self.spent = 0, v
            if on_us > 0:
                plant.step(on_us * 1e-6, bool(bits & CHARGE), bool(bits & DISCHARGE))
            bits &= ~v
            dt_us -= on_us
        elif v:
            self.left_us -= dt_us
        return plant.step(dt_us * 1e-6, bool(bits & CHARGE), bool(bits & DISCHARGE))

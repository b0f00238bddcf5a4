# One actuator channel: two valves, a sensor, a controller, and the modes and faults around it.
#   mode CONTROL     the controller tracks the reference
#   mode PULSE       one raw timed pulse (PULSE command)
#   mode EXPERIMENT  the calibration experiment (EXP command)
# Faults latch until cleared.  Over pressure vents until below the limit, then closes; a stuck
# reading or a leak-in vents (a charge valve stuck open cannot be closed off); a sensor fault, a
# frozen reading, a stall, a leak out or a lost supply close both valves.  tick() allocates nothing.

from firmware.hal import SerialReference
from shared.blob import reseal
from shared.compat import const, ticks_diff
from shared.controllers import NEEDS_LUT, make
from shared.experiment import DONE, Experiment
from shared.pulse import PulseTimer
from shared.valves import CHARGE, CLOSED, DISCHARGE

CONTROL = const(0)
PULSE = const(1)
EXPERIMENT = const(2)

# fault bits
F_OVER = const(1)  # pressure above max_pa
F_SENSOR = const(2)  # sensor out of range, diagnostic status or bus error
F_STUCK = const(4)  # the reading did not move while a valve was open
F_NOLUT = const(8)  # the controller needs a table that is missing or invalid
F_LEAK = const(16)  # the pressure rose with both valves closed (charge valve stuck open?)
F_STALL = const(32)  # the loop stopped ticking (the timer guard saw it)
F_FROZEN = const(64)  # the reading stopped changing at all (a live sensor always shows noise)
F_DRAIN = const(128)  # the pressure fell with both valves closed: a leak to atmosphere
F_SUPPLY = const(256)  # the receiver sensor reads under supply_min (set by the board)
F_NOISY = const(512)  # the reading jumps up and back (or down and back) further than air can move
FAULT_NAMES = (("over", F_OVER), ("sensor", F_SENSOR), ("stuck", F_STUCK), ("nolut", F_NOLUT), ("leak", F_LEAK),
               ("stall", F_STALL), ("frozen", F_FROZEN), ("drain", F_DRAIN), ("supply", F_SUPPLY),
               ("noisy", F_NOISY))
_CLOSE = const(F_SENSOR | F_STALL | F_FROZEN | F_DRAIN | F_SUPPLY | F_NOISY)  # hold: both closed
_VENT = const(F_STUCK | F_LEAK)  # a valve stuck open or a leak-in cannot be closed off

_STUCK_US = const(300000)  # a working valve open this long must move the reading ...
_STUCK_PA = const(150)  # ... by this much
_STUCK_MIN_PA = const(5000)  # a discharge valve only works above this
_LEAK_QUIET_US = const(2000000)  # closed this long, relaxation is over, and then ...
_LEAK_WINDOW_US = const(500000)  # ... a rise of _LEAK_PA within this window is a leak-in
_LEAK_PA = const(2000)
_DRAIN_PA = const(1000)  # ... a fall this large within one window is a leak out (relaxation 2 s
#                          after a pulse moves at most 0.6 kPa per 0.5 s on the paper's rig), and
_DRAIN_MIN_PA = const(300)  # ... so are falls of this much in _DRAIN_RUN windows in a row that do
_DRAIN_RUN = const(3)  # not shrink by a fifth each (a relaxation decays ~3x per window, a hole not)
_REFILL_STEADY_US = const(10000000)  # the reference constant this long, then _REFILL_N charges
_REFILL_N = const(3)  # with no discharge between, all within _REFILL_STEADY_US, mean the air keeps
#                       leaking out between the controller's top-ups (a hole it is compensating)
_SPIKE_PA = const(1500)  # one sample's step beyond any valve's reach in 1 ms (0.9 mm: ~0.7 kPa)
_FROZEN_OPEN = const(12)  # identical readings in a row since a valve began to work (after its ~6 ms
#                           to open, >= 1 count a ms) ...
_FROZEN_RUN = const(40)  # ... or a valve set to work on a reading this long unchanged (beyond what
#                         a live sensor shows in a year at rest: an hour has runs of 22) ...
_FROZEN_CLOSED = const(1500)  # ... or at all, mean the sensor froze

class Channel:
    def __init__(self, index, charge, discharge, sensor, cfg, lut=None, lut_error=None):
        self.index = index
        self.charge = charge  # hal.Valve
        self.discharge = discharge
        self.sensor = sensor  # hal.AnalogSSC or hal.I2cSSC
        self.cfg = cfg  # shared.controllers config dict (limits, bands, period)
        self.max_pa = cfg["max_pa"]
        self.set_reference(SerialReference())
        self.lut = lut
        self.lut_error = lut_error  # why there is no table, for STATUS
        self.timer = PulseTimer(cfg["max_on_us"])
        self.experiment = Experiment(max_pa=cfg["max_pa"], max_wait_us=min(20000000, 4 * cfg["max_on_us"]))
        self.faults = 0
        self.mode = CONTROL
        self.ref_pa = 0
        self.p_pa = 0
        self.out = CLOSED
        self.now = 0  # the tick being run
        self.opened_at = 0  # when the valve now open was opened (the timer guard reads it)
        self.moved_at = 0  # last tick the reading moved by _STUCK_PA while a valve was open
        self.moved_pa = 0
        self.was_open = True  # leak watch: valves closed since closed_since; the rise is
        self.closed_since = 0  # measured over windows starting at window_at from window_pa
        self.rested = False  # closed for _LEAK_QUIET_US
        self.window_at = 0
        self.window_pa = 0
        self.drain_run = 0  # windows in a row whose fall looked like a leak out, and the last fall
        self.last_fall = 0
        self.ref_at = 0  # when the reference last changed, and whether that is 10 s ago
        self.steady = False
        self.refills = 0  # charge openings in a row since the reference has been steady ...
        self.refill_at = 0  # ... and when the first of them opened
        self.step_pa = 0  # the last sample-to-sample change, and a decaying count of spikes
        self.spikes = 0
        self.same = 0  # readings in a row identical to last_p, and how many of them with a valve working
        self.same_working = 0
        self.last_p = -1
        self.exp_done = False  # an experiment finished and its reply is owed
        # Valves with a one-shot timer end each timed pulse on it: the pulse timers tell of a
        # pulse as it starts (shared/pulse.py), and _drive hands its length to the valve.
        self.timed = charge.one_shot is not None
        self.hw_valve = 0  # the valve whose timed pulse started this tick, and its length
        self.hw_us = 0
        self._hw = self._timed_pulse  # bound once: the pulse timers call it in the tick
        if self.timed:
            self.timer.hw = self._hw
            self.experiment.hw = self._hw
        self.set_controller(cfg.get("controller", "off"))

    def set_reference(self, reference):
        # Where tick() takes the reference from: a serial one is set by SET and read as it is,
        # any other (a pot, buttons, a sequence) is read every tick.
        self.reference = reference
        self.ref_polled = not isinstance(reference, SerialReference)

    def set_controller(self, name):
        # Returns an error string, or None.
        if name in NEEDS_LUT and self.lut is None:
            self.faults |= F_NOLUT
            self.controller_name = "off"
            self.ctl = make("off", self.cfg)
            self.feeds_supply = False
            return "channel %d has no valid LUT (%s)" % (self.index, self.lut_error or "none loaded")
        self.faults &= ~F_NOLUT
        self.controller_name = name
        self.ctl = make(name, self.cfg, self.lut)
        self.feeds_supply = name == "inverse-plus"  # its SUPPLY option reads the receiver
        if self.timed and hasattr(self.ctl, "timer"):
            self.ctl.timer.hw = self._hw
        self.mode = CONTROL
        return None

    def set_lut(self, lut):
        self.lut = lut
        self.lut_error = None
        if self.controller_name in NEEDS_LUT:
            self.set_controller(self.controller_name)
        elif self.faults & F_NOLUT:
            self.set_controller("inverse")

    def adapted_blob(self, min_updates):
        # The adapted table, resealed, once inverse-plus has made min_updates changes since the
        # last call; else None.  Called from the loop, never from tick().
        ad = getattr(self.ctl, "adapter", None)
        if ad is None or ad.dirty < min_updates:
            return None
        ad.dirty = 0
        reseal(self.lut.data)
        return bytes(self.lut.data)

    def stop(self):
        self.timer.abort()
        self.experiment.abort()
        self.set_controller("off")
        self._drive(CLOSED)

    def clear(self):
        self.faults &= F_NOLUT if self.lut is None else 0  # no table is no fault one can clear
        self.moved_pa = self.p_pa
        self.same = 0
        self.same_working = 0
        self.spikes = 0

    def fault_text(self):
        names = [n for n, bit in FAULT_NAMES if self.faults & bit]
        return "+".join(names) if names else "none"

    def start_pulse(self, now_us, valve, on_us):
        self.experiment.abort()
        self.mode = PULSE
        on_us = self.timer.start(now_us, valve, on_us, 0)
        if self.hw_valve:
            self.now = now_us
            self._drive_timed(self.hw_valve)  # now, not at the next tick: its end counts from now
        return on_us

    def start_experiment(self, now_us, valve, on_us, target_pa):
        self.timer.abort()
        self.mode = EXPERIMENT
        self.exp_done = False
        self.experiment.start(now_us, valve, min(on_us, self.cfg["max_on_us"]), target_pa)

    def _timed_pulse(self, valve, on_us):
        self.hw_valve = valve
        self.hw_us = on_us

    def _drive(self, bits):
        # The interlock at the pins: never both.  Most ticks change nothing: no pin is touched.
        if self.hw_valve:
            if bits == self.hw_valve:
                self._drive_timed(bits)
                return
            self.hw_valve = 0  # the safety layer overrode the pulse
        if bits == self.out:
            return
        if bits and bits != self.out:
            self.opened_at = self.now
        if bits == CHARGE:
            self.discharge.set(0)
            self.charge.set(1)
        elif bits == DISCHARGE:
            self.charge.set(0)
            self.discharge.set(1)
        else:
            self.charge.set(0)
            self.discharge.set(0)
            bits = CLOSED
        self.out = bits

    def _drive_timed(self, bits):
        # This tick's timed pulse: open now, and the valve's timer closes it hw_us from now.
        self.hw_valve = 0
        if bits != self.out:
            self.opened_at = self.now
        if bits == CHARGE:
            self.discharge.set(0)
            self.charge.pulse(self.hw_us)
        else:
            self.charge.set(0)
            self.discharge.pulse(self.hw_us)
        self.out = bits

    def _watch(self, now_us, p):
        # Sensor faults; a noisy or frozen reading; a reading that does not move while a valve
        # works against a real pressure difference (stuck sensor or valve); a rise or a fall
        # while both valves have been closed for long enough that relaxation is over (a leak-in
        # or a charge valve stuck open; a leak out).  A faulty sensor's reading proves nothing
        # more, so the other checks wait for it to be cleared.
        if self.sensor.fault:
            self.faults |= F_SENSOR
        if self.faults & (F_SENSOR | F_NOISY | F_FROZEN):
            return
        d1 = p - self.last_p
        if (d1 > _SPIKE_PA and self.step_pa < -_SPIKE_PA) or (d1 < -_SPIKE_PA and self.step_pa > _SPIKE_PA):
            self.spikes += 4
            if self.spikes >= 12:
                self.faults |= F_NOISY
        elif self.spikes:
            self.spikes -= 1
        self.step_pa = d1
        closed = self.out == CLOSED
        working = not closed and ((self.out == DISCHARGE and p > _STUCK_MIN_PA)
                                  or (self.out == CHARGE and p < self.max_pa >> 1))
        if p == self.last_p:
            self.same += 1
            # counted apart from the valve's start: a live sensor's quiet run at rest (10 and more
            # repeats are common) must not carry into the valve's first milliseconds
            self.same_working = self.same_working + 1 if working else 0
            if (self.same_working >= _FROZEN_OPEN or self.same >= _FROZEN_CLOSED
                    or (working and self.same >= _FROZEN_RUN)):
                self.faults |= F_FROZEN
        else:
            self.same = 0
            self.same_working = 0
            self.last_p = p
        if closed:
            if self.was_open:
                self.was_open = False
                self.rested = False
                self.closed_since = now_us
                self.window_at = now_us
                self.window_pa = p
            if ticks_diff(now_us, self.window_at) >= _LEAK_WINDOW_US:
                # rested latches: a tick difference is only valid up to 2**29 us (9 min)
                self.rested = self.rested or ticks_diff(self.window_at, self.closed_since) >= _LEAK_QUIET_US
                if not self.rested:
                    self.drain_run = 0  # the window began while the last pulse still relaxed
                    self.last_fall = 0
                elif p - self.window_pa > _LEAK_PA:
                    self.faults |= F_LEAK
                else:
                    self._drain(self.window_pa - p)
                self.window_at = now_us
                self.window_pa = p
            self.moved_at = now_us
            self.moved_pa = p
            return
        self.was_open = True
        d = p - self.moved_pa
        if d > _STUCK_PA or d < -_STUCK_PA or not working:
            self.moved_at = now_us
            self.moved_pa = p
        elif ticks_diff(now_us, self.moved_at) > _STUCK_US:
            self.faults |= F_STUCK

    def _drain(self, fall):
        # One window's fall in pressure with the valves long closed: a leak out?
        if fall >= _DRAIN_MIN_PA and 5 * fall >= 4 * self.last_fall:
            self.drain_run += 1
        else:
            self.drain_run = 0
        self.last_fall = fall
        if fall > _DRAIN_PA or self.drain_run >= _DRAIN_RUN:
            self.faults |= F_DRAIN

    def _refill(self, now_us, bits):
        # The controller opens a valve on a reference that has long been steady.
        if bits != CHARGE or not self.steady:
            self.refills = 0
            return
        d = ticks_diff(now_us, self.refill_at)
        if self.refills == 0 or d > _REFILL_STEADY_US or d < 0:
            self.refills = 0
            self.refill_at = now_us
        self.refills += 1
        if self.refills >= _REFILL_N:
            self.faults |= F_DRAIN

    def tick(self, now_us, supply_pa=0):
        # Read, check, decide, drive.  Returns the valve bits driven.  supply_pa is the
        # receiver's reading (0: none).  Most ticks change no valve and touch no pin.
        self.now = now_us
        ref_pa = self.reference.read(now_us) if self.ref_polled else self.reference.ref_pa
        p = self.sensor.read()
        self.p_pa = p
        if ref_pa != self.ref_pa:
            self.ref_at = now_us
            self.steady = False
            self.refills = 0
            self.ref_pa = ref_pa
        elif not self.steady:
            self.steady = ticks_diff(now_us, self.ref_at) >= _REFILL_STEADY_US  # latched: ticks wrap
        self._watch(now_us, p)
        if p > self.max_pa and not self.faults & F_SENSOR:
            self.faults |= F_OVER
        if self.faults & (F_OVER | _CLOSE | _VENT):
            self._faulted(p)
            return self.out
        if self.mode == CONTROL:
            if self.feeds_supply:
                self.ctl.supply_pa = supply_pa
            bits = self.ctl.update(now_us, p, ref_pa)
            if bits != self.out and bits:
                self._refill(now_us, bits)
        else:
            bits = self._special(now_us, p)
        if bits != self.out or self.hw_valve:
            self._drive(bits)
        return self.out

    def _faulted(self, p):
        # A latched fault overrides whatever runs: close, vent or vent to the limit.
        if self.mode == CONTROL:
            self.ctl.reset()  # a pulse under a fault is no observation to learn from
        self.timer.abort()
        self.experiment.abort()
        if self.faults & _CLOSE:
            bits = CLOSED  # the reading, the loop or the air cannot be trusted: hold what is there
        elif self.faults & _VENT:
            bits = DISCHARGE  # a valve stuck open or a leak-in cannot be closed off: vent
        else:
            bits = DISCHARGE if p > self.max_pa else CLOSED  # over pressure: vent to the limit
        self._drive(bits)

    def _special(self, now_us, p):
        # A raw pulse (PULSE) or a calibration experiment (EXP) instead of the controller.
        if self.mode == PULSE:
            bits = self.timer.update(now_us)
            if self.timer.state == 0:
                self.mode = CONTROL
                self.ctl.reset()
            return bits
        bits = self.experiment.update(now_us, p)
        if self.experiment.phase == DONE:
            self.exp_done = True
            self.mode = CONTROL
            self.ctl.reset()
        return bits

# One actuator channel: two valves, a sensor, a controller, and the modes and faults around it.
#   mode CONTROL     the controller tracks the reference
#   mode PULSE       one raw timed pulse (PULSE command)
#   mode EXPERIMENT  the calibration experiment (EXP command)
# Faults latch until cleared.  Over pressure vents until below the limit, then closes; a stuck
# reading or a leak-in vents (a charge valve stuck open cannot be closed off); a sensor fault, a
# frozen reading, a stall, a leak out or a lost supply close both valves.  The tick itself, and
# the fault watch with its thresholds, are firmware/tick.py's, over the channel's state array;
# the properties below read and write that state for the rest of the firmware.  tick()
# allocates nothing.

from array import array

from firmware import tick as T
from firmware.hal import SerialReference
from shared.blob import reseal
from shared.controllers import NEEDS_LUT, make
from shared.experiment import DONE, Experiment
from shared.pulse import PulseTimer
from shared.valves import CHARGE, CLOSED, DISCHARGE

CONTROL, PULSE, EXPERIMENT = T.MODES
F_OVER, F_SENSOR, F_STUCK, F_NOLUT, F_LEAK, F_STALL, F_FROZEN, F_DRAIN, F_SUPPLY, F_NOISY = T.FAULT_BITS
FAULT_NAMES = (("over", F_OVER), ("sensor", F_SENSOR), ("stuck", F_STUCK), ("nolut", F_NOLUT), ("leak", F_LEAK),
               ("stall", F_STALL), ("frozen", F_FROZEN), ("drain", F_DRAIN), ("supply", F_SUPPLY),
               ("noisy", F_NOISY))
_CLOSE = F_SENSOR | F_STALL | F_FROZEN | F_DRAIN | F_SUPPLY | F_NOISY  # hold: both closed
_VENT = F_STUCK | F_LEAK  # a valve stuck open or a leak-in cannot be closed off
(_NOW, _P, _REF, _REF_AT, _STEADY, _REFILLS, _REFILL_AT, _FAULTS, _MODE, _OUT, _HW, _MAX_PA, _SAME, _SAME_WORKING,
 _LAST_P, _SPIKES, _STEP, _WAS_OPEN, _CLOSED_SINCE, _RESTED, _WINDOW_AT, _WINDOW_PA, _MOVED_AT, _MOVED_PA,
 _DRAIN_RUN, _LAST_FALL, _OPENED_AT, _POLLED, _FEEDS, _SIZE) = T.LAYOUT
_MASK = (1 << 30) - 1  # the state keeps ticks to 30 bits


def _state_field(i):
    # A property over one word of the channel's state.
    def get(self):
        return self.st[i]

    def put(self, v):
        self.st[i] = v

    return property(get, put)


class Channel:
    faults = _state_field(_FAULTS)
    mode = _state_field(_MODE)
    out = _state_field(_OUT)  # the valve bits driven
    p_pa = _state_field(_P)
    ref_pa = _state_field(_REF)
    hw_valve = _state_field(_HW)  # the valve whose timed pulse started this tick (0: none)
    now = _state_field(_NOW)  # the tick being run (30 bits)
    opened_at = _state_field(_OPENED_AT)  # when the valve now open was opened (30 bits)

    def __init__(self, index, charge, discharge, sensor, cfg, lut=None, lut_error=None):
        self.index = index
        self.charge = charge  # hal.Valve
        self.discharge = discharge
        self.sensor = sensor  # hal.AnalogSSC or hal.I2cSSC
        self.cfg = cfg  # shared.controllers config dict (limits, bands, period)
        self.st = array("i", bytes(4 * _SIZE))  # the state firmware/tick.py runs on, all 0
        self.st[_MAX_PA] = cfg["max_pa"]
        self.st[_WAS_OPEN] = 1
        self.st[_LAST_P] = -1
        self.set_reference(SerialReference())
        self.lut = lut
        self.lut_error = lut_error  # why there is no table, for STATUS
        self.timer = PulseTimer(cfg["max_on_us"])
        self.experiment = Experiment(max_pa=cfg["max_pa"], max_wait_us=min(20000000, 4 * cfg["max_on_us"]))
        self.exp_done = False  # an experiment finished and its reply is owed
        # Valves with a one-shot timer end each timed pulse on it: the pulse timers tell of a
        # pulse as it starts (shared/pulse.py), and drive() hands its length to the valve.
        self.timed = charge.one_shot is not None
        self.hw_us = 0  # the length of this tick's timed pulse
        self._hw = self._timed_pulse  # bound once: the pulse timers call it in the tick
        if self.timed:
            self.timer.hw = self._hw
            self.experiment.hw = self._hw
        self.set_controller(cfg.get("controller", "off"))

    def tick(self, now_us, supply_pa=0):
        # Read, check, decide, drive (firmware/tick.py).  Returns the valve bits driven.
        # supply_pa is the receiver's reading (0: none).  Most ticks touch no pin.
        return T.tick(self, now_us, supply_pa)

    def open_us(self, now_us):
        # How long the valve now open has been open (the timer guard's question).
        d = ((now_us & _MASK) - self.st[_OPENED_AT]) & _MASK  # modulo 2**30, as tick.py compares
        return d if d < (1 << 29) else d - _MASK - 1

    def set_reference(self, reference):
        # Where tick() takes the reference from: a serial one is set by SET and read as it is,
        # any other (a pot, buttons, a sequence) is read every tick.
        self.reference = reference
        self.st[_POLLED] = 0 if isinstance(reference, SerialReference) else 1

    def set_controller(self, name):
        # Returns an error string, or None.
        if name in NEEDS_LUT and self.lut is None:
            self.faults |= F_NOLUT
            self.controller_name = "off"
            self.ctl = make("off", self.cfg)
            self.q = self.ctl.q
            self.st[_FEEDS] = 0
            return "channel %d has no valid LUT (%s)" % (self.index, self.lut_error or "none loaded")
        self.faults &= ~F_NOLUT
        self.controller_name = name
        self.ctl = make(name, self.cfg, self.lut)
        self.q = self.ctl.q  # its quiet window, which the tick checks first
        self.st[_FEEDS] = 1 if name == "inverse-plus" else 0  # its SUPPLY option reads the receiver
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
        self.drive(CLOSED)

    def clear(self):
        # The watch starts afresh: no evidence from before CLEAR counts (falls that the leak
        # windows took for a hole's would latch `drain` again on the next window).
        self.faults &= F_NOLUT if self.lut is None else 0  # no table is no fault one can clear
        st = self.st
        st[_MOVED_PA] = st[_P]
        st[_SAME] = 0
        st[_SAME_WORKING] = 0
        st[_SPIKES] = 0
        st[_RESTED] = 0
        st[_CLOSED_SINCE] = st[_NOW]
        st[_WINDOW_AT] = st[_NOW]
        st[_WINDOW_PA] = st[_P]
        st[_DRAIN_RUN] = 0
        st[_LAST_FALL] = 0
        self._steady_again()

    def _steady_again(self):
        # The refill watch (three charges on a reference steady for 10 s: a hole) counts from
        # now: after CLEAR, a raw pulse or an experiment the pressure is far from where the
        # controller holds it, and its top-ups on the way back are no leak.
        st = self.st
        st[_REF_AT] = st[_NOW]
        st[_STEADY] = 0
        st[_REFILLS] = 0

    def fault_text(self):
        names = [n for n, bit in FAULT_NAMES if self.faults & bit]
        return "+".join(names) if names else "none"

    def start_pulse(self, now_us, valve, on_us):
        self.experiment.abort()
        self._steady_again()
        self.mode = PULSE
        on_us = self.timer.start(now_us, valve, on_us, 0)
        if self.hw_valve:
            self.now = now_us & _MASK
            self._drive_timed(self.hw_valve)  # now, not at the next tick: its end counts from now
        return on_us

    def start_experiment(self, now_us, valve, on_us, target_pa):
        self.timer.abort()
        self._steady_again()
        self.mode = EXPERIMENT
        self.exp_done = False
        self.experiment.start(now_us, valve, min(on_us, self.cfg["max_on_us"]), target_pa)

    def _timed_pulse(self, valve, on_us):
        self.hw_valve = valve
        self.hw_us = on_us

    def drive(self, bits):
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

    def halt(self, p):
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
            bits = DISCHARGE if p > self.st[_MAX_PA] else CLOSED  # over pressure: vent to the limit
        self.drive(bits)

    def special(self, now_us, p):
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

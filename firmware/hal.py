# Hardware adapters.  Pins, ADCs, I2C buses and timers are injected; nothing here imports
# machine, so the same code runs against a board's peripherals or the virtual board's shims.

from array import array

from firmware.tick import SENSOR, SSC_I2C, sense
from shared.compat import const

_SSC_I2C_MIN, _SSC_I2C_MAX = SSC_I2C  # I2C counts at 0 and at the range
_Q12 = const(12)
_S_I2C, _S_ADDR, _S_LO, _S_K, _S_FAULT_LO, _S_FAULT_HI, _S_COUNTS, _S_FAULT, _S_LAST, _S_SIZE = SENSOR
_REF_DEADBAND = const(192)  # counts of 65535 (0.3 % of the range) an analog reference must move


class Valve:
    # A MOSFET-driven solenoid: 1 opens.  Starts closed.  With a one-shot timer (the channel's,
    # from the board profile), pulse(on_us) opens it and the timer closes it on_us later.
    def __init__(self, pin, one_shot=None):
        if hasattr(pin, "init"):
            pin.init(pin.OUT)
        self.pin = pin
        self.one_shot = one_shot
        self.state = 0
        self._end = self.end  # bound once: the timer's callback allocates nothing
        pin.value(0)

    def set(self, on):
        v = 1 if on else 0
        if v != self.state:
            if self.one_shot is not None and not v:
                self.one_shot.cancel()  # a timed pulse closed early (by the loop, a fault, STOP)
            self.state = v
            self.pin.value(v)

    def pulse(self, on_us):
        self.state = 1
        self.pin.value(1)
        self.one_shot.start(on_us, self._end)

    def end(self, timer=None):
        # The timer's callback (in its interrupt on a board): close, allocating nothing.
        self.pin.value(0)
        self.state = 0


def _sensor_field(i):
    # A property over one word of a sensor's state (firmware/tick.py SENSOR).
    return property(lambda self: self.s[i])


class AnalogSSC:
    # Honeywell SSC analog (e.g. SSCDANV015PGAA5): Vout = Vs (0.1 + 0.8 P / Pmax), ratiometric.
    # adc.read_u16() gives 0..65535 of the ADC reference; `divider` is the count fraction that
    # Vout = Vs reaches after any divider (1.0 when Vs, divided, equals the reference).
    # read() returns Pa and sets .fault when the output leaves the sensor's 2.5-97.5 % band
    # (an open or shorted wire).  The reading itself is firmware/tick.py's sense().
    counts = _sensor_field(_S_COUNTS)  # the last raw reading (READ reports it)
    fault = _sensor_field(_S_FAULT)

    def __init__(self, adc, range_pa, divider=1.0):
        self.adc = adc
        full = int(65535 * divider)
        self.s = array("i", bytes(4 * _S_SIZE))
        self.s[_S_LO] = full // 10
        span = full * 8 // 10
        self.s[_S_K] = (range_pa << _Q12) // span  # Pa per count, 12 fractional bits
        self.s[_S_FAULT_LO] = full // 40
        self.s[_S_FAULT_HI] = full * 39 // 40

    def read(self):
        return sense(self, self.s)


class I2cSSC:
    # Honeywell SSC/HSC I2C: 2 status bits + 14-bit counts, 1638..14745 over 0..range.
    # Status 0 is normal; 2 (stale) and 3 (diagnostic) or a bus error (NAK) set .fault.
    counts = _sensor_field(_S_COUNTS)
    fault = _sensor_field(_S_FAULT)

    def __init__(self, i2c, address, range_pa):
        self.i2c = i2c
        self.buf = bytearray(2)  # overwritten by every read
        self.s = array("i", bytes(4 * _S_SIZE))
        self.s[_S_I2C] = 1
        self.s[_S_ADDR] = address
        self.s[_S_K] = (range_pa << _Q12) // (_SSC_I2C_MAX - _SSC_I2C_MIN)

    def read(self):
        return sense(self, self.s)


class SerialReference:
    # The reference the host sets with SET.
    def __init__(self, ref_pa=0):
        self.ref_pa = ref_pa

    def read(self, now_us=0):
        return self.ref_pa


class AnalogReference:
    # A potentiometer or control voltage: 0..3.3 V (0..65535) maps onto 0..max_pa.  The median
    # of the last three reads moves the reference only once it leaves a deadband around the last
    # value: ADC noise on a pot that stands still would otherwise make a reference that moves
    # every tick, which inverse-plus tracks within its band instead of holding its table's
    # precision.  A turn of the pot still arrives as one step (one read late), not as a ramp.
    def __init__(self, adc, max_pa):
        self.adc = adc
        self.k_q12 = (max_pa << _Q12) // 65535
        self.a = self.b = self.counts = adc.read_u16()  # the two reads before, and the reference's

    def read(self, now_us=0):
        a, b, c = self.a, self.b, self.adc.read_u16()
        self.a = b
        self.b = c
        if a > b:
            a, b = b, a
        m = a if c < a else c if c < b else b  # the median of the three
        if m - self.counts > _REF_DEADBAND or self.counts - m > _REF_DEADBAND:
            self.counts = m
        return (self.counts * self.k_q12) >> _Q12


class Buttons:
    # Two push buttons to ground (pull-ups): grip and release presets.  The last press wins.
    def __init__(self, grip_pin, release_pin, grip_pa, release_pa):
        for p in (grip_pin, release_pin):
            if hasattr(p, "init"):
                p.init(p.IN, p.PULL_UP)
        self.grip_pin, self.release_pin = grip_pin, release_pin
        self.grip_pa, self.release_pa = grip_pa, release_pa
        self.ref = release_pa

    def read(self, now_us=0):
        if self.grip_pin.value() == 0:
            self.ref = self.grip_pa
        elif self.release_pin.value() == 0:
            self.ref = self.release_pa
        return self.ref

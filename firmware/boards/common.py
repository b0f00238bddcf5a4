# Peripheral constructors shared by the board profiles; a profile overrides what differs.

US = 1000000  # tick_hz for timer periods in microseconds


class OneShot:
    # A channel's pulse timer: a one-shot alarm that ends a valve's timed pulse on time,
    # whatever the loop is doing.  One per channel serves both valves (never both open).  The
    # callback runs in the alarm's interrupt where the port allows (hard=True), else soon after,
    # between two bytecodes of whatever runs.
    def __init__(self, machine):
        self.timer = machine.Timer(-1)
        self.mode = machine.Timer.ONE_SHOT
        self.hard = True

    def start(self, on_us, callback):
        try:
            self.timer.init(mode=self.mode, period=on_us, tick_hz=US, callback=callback, hard=self.hard)
        except TypeError:  # no hard callbacks on this port
            self.hard = False
            self.timer.init(mode=self.mode, period=on_us, tick_hz=US, callback=callback)

    def cancel(self):
        self.timer.deinit()


def make(adc_pins, i2c_buses):
    def pin_out(machine, n):
        return machine.Pin(n, machine.Pin.OUT, value=0)

    def pin_in(machine, n):
        return machine.Pin(n, machine.Pin.IN, machine.Pin.PULL_UP)

    def adc(machine, k):
        return machine.ADC(machine.Pin(adc_pins[k]))

    def i2c(machine, bus):
        sda, scl = i2c_buses[bus]
        return machine.I2C(bus, sda=machine.Pin(sda), scl=machine.Pin(scl), freq=400000)

    def one_shot(machine):
        return OneShot(machine) if hasattr(getattr(machine, "Timer", None), "ONE_SHOT") else None

    return pin_out, pin_in, adc, i2c, one_shot

# A fake machine module, a tank "plant" behind its ADC, a fake serial line and a scratch store
# directory, so the firmware can be exercised on CPython and on both MicroPython ports.

import os

from firmware.app import SERIAL_TICKS, Board
from firmware.store import Store



class World:
    # What the fake pins and ADC see: a rigid tank that the valve pins fill and vent.
    def __init__(self, p_pa=0, charge_pin=2, discharge_pin=3, rate_pa_per_ms=400, noise=True):
        self.pins = {}
        self.p = p_pa
        self.charge_pin = charge_pin
        self.discharge_pin = discharge_pin
        self.rate = rate_pa_per_ms
        self.forced = None  # ADC counts to report instead of the tank's (a sensor fault)
        self.leak = 0  # Pa per ms flowing in regardless of the valves
        self.t = 0
        self.opened = 0  # valve openings seen (0 -> 1 edges)
        self.noise = noise  # +-1 count of dither, as a live sensor shows (a frozen one does not)
        self.supply_pin = None  # the GPIO whose ADC reads the receiver, at supply_pa
        self.supply_pa = 100000

    def counts(self):
        if self.forced is not None:
            return self.forced
        c = 6553 + (self.p * 507) // 1000  # 52428 counts per 103421 Pa, kept a small int
        c += self.dither()
        return max(0, min(65535, c))

    def adc_word(self, pin):
        if pin == self.supply_pin:
            return 6553 + (self.supply_pa * 507) // 1000 + self.dither()
        return self.counts()

    def i2c_word(self, address):
        # Every address answers with the tank's pressure as an SSC I2C reading.
        return 1638 + (self.p * 1267) // 10000 + self.dither()  # 13107 counts per 103421 Pa

    def dither(self):
        return (self.t // 1000) % 3 - 1 if self.noise else 0

    def advance(self, ms):
        # ms at once (long holds): the same tank, stepped in one go.
        if self.pins.get(self.charge_pin):
            self.p += self.rate * ms
        if self.pins.get(self.discharge_pin):
            self.p = max(0, self.p - self.rate * ms)
        self.p += self.leak * ms
        self.t += 1000 * ms

    def advance_ms(self):
        if self.pins.get(self.charge_pin):
            self.p += self.rate
        if self.pins.get(self.discharge_pin):
            self.p -= self.rate if self.p > self.rate else self.p
        self.p += self.leak
        self.t += 1000


def make_machine(world):
    # A machine module around a world with .pins, .opened, .adc_word(pin) and .i2c_word(address).
    class Pin:
        OUT = 1
        IN = 0
        PULL_UP = 1

        def __init__(self, n, mode=0, pull=None, value=None):
            self.n = n
            if value is not None:
                self.value(value)

        def init(self, *args):
            pass

        def value(self, v=None):
            if v is None:
                return world.pins.get(self.n, 1)
            if v and not world.pins.get(self.n):
                world.opened += 1
            world.pins[self.n] = v

    class ADC:
        def __init__(self, pin):
            self.n = pin.n

        def read_u16(self):
            return world.adc_word(self.n)

    class I2C:
        def __init__(self, bus, sda=None, scl=None, freq=400000):
            self.bus = bus

        def readfrom_into(self, address, buf):
            c = world.i2c_word(address)
            buf[0] = (c >> 8) & 0x3F
            buf[1] = c & 0xFF

    class Machine:
        pass

    m = Machine()
    m.Pin = Pin
    m.ADC = ADC
    m.I2C = I2C
    return m


class FakeSerial:
    def __init__(self):
        self.rx = bytearray()
        self.lines = []

    def send(self, text):
        self.rx.extend(text if isinstance(text, (bytes, bytearray)) else text.encode())

    def any(self):
        return len(self.rx) > 0

    def read_byte(self):
        b = self.rx[0]
        self.rx = self.rx[1:]
        return b

    def write(self, line):
        self.lines.append(line)


class FakeClock:
    def __init__(self, world):
        self.world = world

    def ticks_us(self):
        return self.world.t

    def sleep_until(self, t):
        pass


_dirs = [0]
# One scratch root per process (id() differs between runs and interpreters); remove_scratch()
# deletes it, so a test run leaves nothing behind in /tmp.
_ROOT = "/tmp/pneu-fw-%d" % (id(_dirs) % 100000)


def scratch_store():
    _dirs[0] += 1
    for path in (_ROOT, "%s/%d" % (_ROOT, _dirs[0])):
        try:
            os.mkdir(path)
        except OSError:
            pass
    for name in os.listdir(path):
        os.remove(path + "/" + name)
    return Store(path)


def remove_scratch():
    try:
        subdirs = os.listdir(_ROOT)
    except OSError:
        return
    for sub in subdirs:
        for name in os.listdir(_ROOT + "/" + sub):
            os.remove("%s/%s/%s" % (_ROOT, sub, name))
        os.rmdir(_ROOT + "/" + sub)
    os.rmdir(_ROOT)


def write_file(store, name, data):
    f = open(store.path(name), "wb" if isinstance(data, (bytes, bytearray)) else "w")
    f.write(data)
    f.close()


def boot(config_text, lut=None, world=None):
    # A booted board on the fake machine; returns (board, world, serial).
    world = world or World()
    store = scratch_store()
    if config_text is not None:
        write_file(store, "config.json", config_text)
    if lut is not None:
        write_file(store, "lut0.bin", lut)
    serial = FakeSerial()
    board = Board(make_machine(world), store, FakeClock(world), serial)
    return board, world, serial


def run_ms(board, world, ms):
    for _ in range(ms):
        board.step(world.t)
        world.advance_ms()


def ask(board, world, serial, line, ms=2):
    # Send one request, run the loop until the board has read it (it reads the serial line
    # every SERIAL_TICKS ticks) and then ms ticks more, return the lines written since.
    n = len(serial.lines)
    serial.send(line + "\n")
    read_line(board, world, serial)
    run_ms(board, world, ms - 1)
    return serial.lines[n:]


def read_line(board, world, serial):
    # Tick until the board has taken every byte sent (within SERIAL_TICKS ticks).
    for _ in range(SERIAL_TICKS):
        board.step(world.t)
        world.advance_ms()
        if not serial.rx:
            return
    raise AssertionError("the board did not read its serial line in %d ticks" % SERIAL_TICKS)


CONFIG = """{
  "board": "pico",
  "limits": {"max_kpa": 80.0, "min_kpa": -5.0, "max_on_ms": 3000},
  "channels": [{"charge_pin": 2, "discharge_pin": 3,
                "sensor": {"type": "analog", "adc": 0, "range_kpa": 103.421},
                "lut": "lut0.bin", "controller": "inverse",
                "reference": {"source": "serial", "initial_kpa": 0}}]
}"""

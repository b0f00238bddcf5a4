# The virtual board's `machine` module, for the MicroPython unix port (which has none).
# Pin, ADC, I2C, Timer and WDT talk to the simulated plant in the supervising sim.board process
# through two FIFOs; time is virtual and advances only when the firmware sleeps, so a 3 s
# settle costs no 3 s of wall time.  A one-shot Timer fires at the virtual microsecond it was
# set for (the sleep it falls in is split there), as the rp2's alarm does.  Not board code: it
# stands in for the silicon.
#
# Wire protocol (fixed-size little-endian records, one each way per clock advance):
#   shim -> plant  <q t_us> <I pin bits> <q watchdog> <q since>   t_us = -1: reset (then the pin
#                  bits are 0); watchdog: its deadline (virtual us), -1 stopped (mem32), -2 no
#                  news (this interpreter has made no WDT: the silicon's watchdog, which outlives
#                  a soft reset, is the supervisor's, and it runs on in the REPL); since: the
#                  clock before this advance (how far the last reply's words ahead were used)
#   plant -> shim  <H adc0> <H adc1> <H adc2> <H i2c word for address 0x28 + k, k = 0..7>
#                  (an I2C word of 0xFFFF: the device does not acknowledge) <I skip_us>: time the
#                  firmware lost (an injected stall), added to the clock; <H n>: then n more
#                  sets of the 11 words, for each millisecond ahead while the pins stay as they
#                  are.  Advances within them, pins unchanged, need no round trip.

import os
import struct
import sys

_DIR = os.getenv("PNEU_VBOARD_DIR")
_REQ = "<qIqq"
_REP = "<11HIH"
_REP_SIZE = 28
_WORDS = 11
_I2C_BASE = 0x28
_WDT_CTRL = 0x40058000  # the RP2040's WATCHDOG CTRL register and its ENABLE bit
_WDT_ENABLE = 1 << 30

_state = {"t": 0, "pins": 0, "words": (0, 0, 0) + (0xFFFF,) * 8, "timers": [], "one_shots": 0, "wdt": None,
          "out": None,
          "inp": None, "rep": bytearray(_REP_SIZE), "wdt_news": -2,
          "ahead": [], "base_ms": 0, "ahead_pins": -1}


def _link():
    if _state["out"] is None:
        _state["out"] = open(_DIR + "/to_plant", "wb")
        _state["inp"] = open(_DIR + "/from_plant", "rb")
    return _state["out"], _state["inp"]


def _advance(t_us, tell=False):
    # To t_us: from the words ahead while they last and the pins stay, else one round trip.
    # The sensors read _state["words"]: adc0..2, then the I2C words of 0x28..0x2F.
    ahead = _state["ahead"]
    j = t_us // 1000 - _state["base_ms"]
    if 0 < j <= len(ahead) and _state["pins"] == _state["ahead_pins"] and not tell:
        _state["words"] = ahead[j - 1]
        _state["t"] = t_us
        _timers(t_us)
        return
    out, inp = _link()
    w = _state["wdt"]
    news = w.fed + w.timeout_us if w is not None else _state["wdt_news"]
    out.write(struct.pack(_REQ, t_us, _state["pins"], news, _state["t"]))  # unbuffered on the unix port
    rep = _state["rep"]
    if inp.readinto(rep) != _REP_SIZE:
        sys.exit(0)  # the supervisor went away
    head = struct.unpack(_REP, rep)
    _state["words"] = head[:_WORDS]
    n = head[12]
    rows = []
    if n:
        data = inp.read(2 * _WORDS * n)
        if len(data) != 2 * _WORDS * n:
            sys.exit(0)
        flat = struct.unpack("<%dH" % (_WORDS * n), data)
        rows = [flat[k: k + _WORDS] for k in range(0, _WORDS * n, _WORDS)]
    _state["ahead"] = rows
    _state["base_ms"] = t_us // 1000
    _state["ahead_pins"] = _state["pins"]
    t_us += head[11]
    _state["t"] = t_us
    _timers(t_us)


def _timers(t_us):
    # Most advances find no periodic timer due: only then copy the list (a callback may stop one).
    for tm in _state["timers"]:
        if tm.period_us and t_us - tm.last >= tm.period_us:
            break
    else:
        return
    for tm in list(_state["timers"]):
        if tm.period_us and t_us - tm.last >= tm.period_us:
            tm.last = t_us
            tm.callback(tm)


def _reset(why):
    # The supervisor restarts the interpreter, which then runs main.py (a hard reset).
    sys.stdout.write("# reset: %s\n" % why)
    out, inp = _link()
    out.write(struct.pack(_REQ, -1, 0, -2, _state["t"]))
    inp.readinto(_state["rep"])  # never answered: the process is replaced
    sys.exit(0)


class VirtualClock:
    def ticks_us(self):
        return _state["t"]

    def sleep_until(self, t_us):
        # One-shot timers due on the way fire at their own virtual time, as an alarm would.
        while _state["one_shots"]:
            due = None
            for tm in _state["timers"]:
                if tm.due is not None and tm.due <= t_us and (due is None or tm.due < due.due):
                    due = tm
            if due is None:
                break
            if due.due > _state["t"]:
                _advance(due.due)
            due.due = None
            _state["one_shots"] -= 1
            due.callback(due)
        if t_us > _state["t"]:
            _advance(t_us)


def virtual_clock():
    if _state["out"] is None:
        _advance(0)
    return VirtualClock()


class Pin:
    IN = 0
    OUT = 1
    PULL_UP = 1
    PULL_DOWN = 2

    def __init__(self, n, mode=-1, pull=None, value=None):
        self.n = n
        if value is not None:
            self.value(value)

    def init(self, *args, **kwargs):
        pass

    def value(self, v=None):
        bit = 1 << self.n
        if v is None:
            return 1 if _state["pins"] & bit else 0
        if v:
            _state["pins"] |= bit
        else:
            _state["pins"] &= ~bit

    def on(self):
        self.value(1)

    def off(self):
        self.value(0)


_ADC_GPIO = {26: 0, 27: 1, 28: 2}


class ADC:
    def __init__(self, pin):
        n = pin.n if isinstance(pin, Pin) else pin
        self.k = _ADC_GPIO.get(n, n)

    def read_u16(self):
        return _state["words"][self.k]


class I2C:
    def __init__(self, bus, sda=None, scl=None, freq=400000):
        self.bus = bus

    def readfrom_into(self, address, buf):
        k = address - _I2C_BASE
        word = _state["words"][3 + k] if 0 <= k < 8 else 0xFFFF
        if word == 0xFFFF:
            raise OSError(19)  # ENODEV: the device did not acknowledge
        buf[0] = (word >> 8) & 0xFF
        buf[1] = word & 0xFF


class Timer:
    PERIODIC = 1
    ONE_SHOT = 0

    def __init__(self, ident=-1):
        self.period_us = 0
        self.due = None  # a one-shot's virtual firing time
        self.callback = None
        self.last = _state["t"]

    def init(self, period=0, mode=1, callback=None, tick_hz=1000, hard=False):
        us = period * 1000000 // tick_hz
        self.callback = callback
        self.last = _state["t"]
        if self.due is not None:
            _state["one_shots"] -= 1
        if mode == Timer.ONE_SHOT:
            self.period_us = 0
            self.due = _state["t"] + max(1, us)
            _state["one_shots"] += 1
        else:
            self.period_us = us
            self.due = None
        if self not in _state["timers"]:
            _state["timers"].append(self)

    def deinit(self):
        if self.due is not None:
            _state["one_shots"] -= 1
        self.due = None
        if self in _state["timers"]:
            _state["timers"].remove(self)


class WDT:
    def __init__(self, id=0, timeout=5000):
        self.timeout_us = timeout * 1000
        self.fed = _state["t"]
        _state["wdt"] = self
        _advance(_state["t"], tell=True)  # the silicon is armed now, even if no sleep follows (the REPL)

    def feed(self):
        self.fed = _state["t"]


class _Mem32:
    # machine.mem32, for the one register the firmware writes: clearing WATCHDOG CTRL's ENABLE
    # stops the watchdog (firmware/boards/pico.py), and the silicon is told at once.
    def __getitem__(self, addr):
        return _WDT_ENABLE if addr == _WDT_CTRL and _state["wdt"] is not None else 0

    def __setitem__(self, addr, value):
        if addr == _WDT_CTRL and not value & _WDT_ENABLE and _state["wdt"] is not None:
            _state["wdt"] = None
            _state["wdt_news"] = -1
            _advance(_state["t"], tell=True)


mem32 = _Mem32()


def reset():
    _reset("machine.reset()")


def soft_reset():
    _reset("machine.soft_reset()")


def idle():
    pass

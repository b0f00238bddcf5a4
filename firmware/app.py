# The standalone board: boot (config, tables, hardware) and the control loop.
#   sensors sampled and channels ticked every tick_us (1 ms: >= 500 Hz sampling); the
#   controllers decide at their own 10 ms period; timed pulses end on the valves' one-shot
#   timers where the board profile has them (else on the tick); the serial line is served every
#   SERIAL_TICKS ticks.  Hardware comes from the board profile and the injected machine module.

import gc
import sys

from firmware import config as C
from firmware.channel import F_LEAK, F_OVER, F_STALL, F_STUCK, F_SUPPLY, Channel
from firmware.hal import AnalogReference, AnalogSSC, Buttons, I2cSSC, SerialReference, Valve
from firmware.sequence import Sequence
from firmware.server import Server
from firmware.store import Store
from firmware.tick import tick_all
from shared.compat import ticks_add, ticks_diff
from shared.controllers import config as controller_config
from shared.lut import Lut

CONFIG = "config.json"
STALL_US = 100000  # the loop must tick at least this often
RUNNING = "running"  # present while the firmware runs: found at boot, the last run was cut short
PERSIST_UPDATES = 8  # an adapted table is saved after this many updates ...
PERSIST_US = 60000000  # ... and at most once a minute (flash wears)
SERIAL_TICKS = 4  # the serial line is read every this many ticks: one poll of stdin costs an
#                   RP2040 about 59 us (issue #23), and a command waits at most 3 ticks more


def boards():
    from firmware.boards import esp32, pico

    return {"pico": pico, "esp32": esp32}


class Clock:
    # A board's own clock.  The virtual board's machine module brings a virtual one instead.
    def __init__(self):
        import time

        self.time = time

    def ticks_us(self):
        return self.time.ticks_us()

    def sleep_until(self, t_us):
        d = ticks_diff(t_us, self.time.ticks_us())
        if d > 0:
            self.time.sleep_us(d)


class Stdio:
    # USB CDC (or the unix port's stdin/stdout).  Ctrl-C is the REPL's keyboard interrupt on
    # every MicroPython board; the unix port on a raw pty only sees the byte, so raise it here.
    def __init__(self):
        import select

        self.stdin = sys.stdin.buffer if hasattr(sys.stdin, "buffer") else sys.stdin
        self.poller = select.poll()
        self.poller.register(sys.stdin, select.POLLIN)

    def any(self):
        # ipoll, not poll: poll builds a list on every call, garbage on every tick
        for _ in self.poller.ipoll(0):
            return True
        return False

    def read_byte(self):
        b = self.stdin.read(1)
        if not b:
            return -1
        if b[0] == 3:
            raise KeyboardInterrupt
        return b[0]

    def write(self, line):
        sys.stdout.write(line + "\n")
        if hasattr(sys.stdout, "flush"):
            sys.stdout.flush()


class Board:
    def __init__(self, machine, store=None, clock=None, serial=None):
        self.machine = machine
        self.store = store or Store()
        self.clock = clock or (machine.virtual_clock() if hasattr(machine, "virtual_clock") else Clock())
        self.serial = serial or Stdio()
        self.channels = []
        self.problems = []  # what boot found wrong, reported at boot and by STATUS
        self.pump = None
        self.supply = None
        self.wdt = None
        self.last_step = self.clock.ticks_us()  # the timer guard watches it
        self.persisted_at = self.last_step
        self.supply_up = False  # the receiver has reached supply_min since boot
        self.serial_in = 1  # ticks until the serial line is read next
        try:
            self._boot()
        except C.ConfigError as e:
            self.problems.append(str(e))
            self.channels = []  # a bad config runs no channel: every valve stays closed
        name = self.cfg["board"] if self.channels else "unconfigured"
        self.server = Server(self.channels, self.serial.write, name, self.store, self._on_stop)
        self.server.problems = self.problems
        self.server.supply = self.supply
        for p in self.problems:
            self.serial.write("# boot: " + p)
        self.server.boot = self._mark_running()
        self.tick_us = self.cfg["tick_us"] if self.channels else 1000

    def _boot(self):
        data, self.cfg, why = self.store.load(CONFIG, lambda text: C.load(text, boards()))
        if self.cfg is None:
            raise C.ConfigError(why)
        profile = boards()[self.cfg["board"]]
        self.profile = profile
        m = self.machine
        ctl = controller_config({"max_pa": self.cfg["max_pa"], "min_pa": self.cfg["min_pa"],
                                 "max_on_us": self.cfg["max_on_us"], "band_infl_pa": self.cfg["band_infl_pa"],
                                 "band_defl_pa": self.cfg["band_defl_pa"]})
        buses = {}
        for k, c in enumerate(self.cfg["channels"]):
            sensor = self._sensor(profile, c["sensor"], buses)
            lut, lut_error = None, None
            _, lut, lut_error = self.store.load(c["lut"], lambda d: Lut(bytearray(d)))
            if lut_error:
                self.problems.append("channel %d: %s" % (k, lut_error))
            cfg = dict(ctl)
            cfg["controller"] = c["controller"]
            cfg["plus_opts"] = c["plus_opts"]
            timer = profile.one_shot(m)  # ends this channel's pulses on time (None: the loop's tick does)
            ch = Channel(k, Valve(profile.pin_out(m, c["charge_pin"]), timer),
                         Valve(profile.pin_out(m, c["discharge_pin"]), timer), sensor, cfg, lut, lut_error)
            if ch.set_controller(c["controller"]):
                self.problems.append("channel %d: controller %s needs a LUT; valves stay closed" % (k, c["controller"]))
            ch.lut_name = c["lut"]
            ch.ref_source = c["reference"]["source"]
            ch.set_reference(self._reference(profile, c["reference"]))
            self.channels.append(ch)
        if self.cfg["supply_sensor"]:
            self.supply = self._sensor(profile, self.cfg["supply_sensor"], buses)
        if self.cfg["pump_pin"] is not None:
            self.pump = Valve(profile.pin_out(m, self.cfg["pump_pin"]))
            self.pump.set(1)
        if self.cfg["watchdog_ms"] and hasattr(m, "WDT"):
            self.wdt = m.WDT(timeout=self.cfg["watchdog_ms"])
        if hasattr(m, "Timer"):
            # The timer guard: even if the loop stalls, no valve outlives its maximum on-time.
            self.guard = m.Timer(-1)
            self.guard.init(period=10, mode=m.Timer.PERIODIC, callback=self._guard)

    def _mark_running(self):
        # A marker left from the last run means it ended without a clean stop (a power loss,
        # a crash, a watchdog reset): the valves were unpowered, so closed, meanwhile.  Reported
        # at boot and by STATUS until CLEAR; the channels run as usual (a gripper has no PC).
        try:
            unclean = self.store.exists(RUNNING)
            self.store.touch(RUNNING)
        except OSError:
            return "unknown"
        if unclean:
            self.serial.write("# boot: the last run ended without a clean stop (power loss?); valves were closed")
            return "unclean"
        return "clean"

    def _sensor(self, profile, s, buses):
        if s["type"] == "analog":
            return AnalogSSC(profile.adc(self.machine, s["adc"]), s["range_pa"], s["divider"])
        if s["bus"] not in buses:
            buses[s["bus"]] = profile.i2c(self.machine, s["bus"])
        return I2cSSC(buses[s["bus"]], s["address"], s["range_pa"])

    def _reference(self, profile, r):
        src = r["source"]
        if src == "serial":
            return SerialReference(r["initial_pa"])
        if src == "analog":
            return AnalogReference(profile.adc(self.machine, r["adc"]), r["max_pa"])
        if src == "buttons":
            return Buttons(profile.pin_in(self.machine, r["grip_pin"]), profile.pin_in(self.machine, r["release_pin"]),
                           r["grip_pa"], r["release_pa"])
        f = open(self.store.path(r["file"]))
        try:
            seq = Sequence(f.read(), r["loop"])
        finally:
            f.close()
        seq.start(self.clock.ticks_us())
        return seq

    def _guard(self, timer):
        # Runs from the hardware timer even when the loop does not: a loop that has not ticked
        # for STALL_US latches a stall (valves closed); no valve outlives its maximum on-time.
        now = self.clock.ticks_us()
        stalled = ticks_diff(now, self.last_step) > STALL_US
        for ch in self.channels:
            if stalled:
                ch.faults |= F_STALL
            if stalled or (ch.out and ch.open_us(now) > ch.cfg["max_on_us"] + 20000):
                ch.charge.set(0)
                ch.discharge.set(0)

    def _on_stop(self):
        if self.pump is not None:
            self.pump.set(0)

    def step(self, now_us):
        # One loop iteration: tick every channel, then serve the serial line.  Kept to a frame
        # of at most 11 words, as every function the tick calls (tools/frames.py): a larger one
        # comes from the heap on every call.
        self.last_step = now_us
        supply = 0 if self.supply is None else self._supply()
        tick_all(self.channels, now_us, supply)  # every Channel.tick, in one call
        if self.pump is not None:
            self._pump_check()
        if self.server.exp_channel >= 0 or self.server.stream_us:
            self.server.poll(now_us)  # an EXP reply owed, or telemetry
        self.serial_in -= 1
        if self.serial_in <= 0:
            self.serial_in = SERIAL_TICKS
            self._serve(now_us)
            if ticks_diff(now_us, self.persisted_at) >= PERSIST_US:
                self._persist_idle(now_us)
        if self.wdt is not None:
            self.wdt.feed()

    def _supply(self):
        # The receiver's pressure, or 0 (unknown) with every channel's supply fault set.
        supply = self.supply.read()
        low = supply < self.cfg["supply_min_pa"]
        self.supply_up = self.supply_up or not low  # a receiver still filling after boot is no loss
        if self.supply.fault or (low and self.supply_up):
            for ch in self.channels:
                ch.faults |= F_SUPPLY  # no air to charge with, or no trustworthy reading of it
            return 0
        return supply

    def _serve(self, now_us):
        # The bytes that have arrived, to the server (which replies through serial.write).
        self.server.now = now_us  # the tick its replies are stamped with
        while self.serial.any():
            b = self.serial.read_byte()
            if b < 0:
                break
            self.server.feed(b)

    def _hand_over(self):
        # Ctrl-C hands the board to the REPL (a user, mpremote, make flash): the watchdog must
        # not reset it meanwhile.  A crash keeps it armed, so a standalone board recovers.
        if self.wdt is None:
            return
        if self.profile.stop_watchdog(self.machine):
            self.serial.write("# watchdog stopped for the REPL")
        else:
            self.serial.write("# watchdog still armed: this board resets %d ms from now" % self.cfg["watchdog_ms"])

    def _pump_check(self):
        for ch in self.channels:
            if ch.faults & (F_LEAK | F_OVER | F_STUCK):
                self.pump.set(0)  # a leak, a stuck valve or over pressure: stop feeding air

    def _persist_idle(self, now_us):
        # Flash writes stall the loop: only with every valve closed, so no pulse runs long.
        for ch in self.channels:
            if ch.out:
                return
        self.persisted_at = now_us
        self._persist()

    def _persist(self):
        # Adapted tables (inverse-plus) go to flash atomically; a failed write keeps the old file.
        for ch in self.channels:
            data = ch.adapted_blob(PERSIST_UPDATES)
            if data is None:
                continue
            try:
                self.store.write(ch.lut_name, data, Lut)
            except (OSError, ValueError) as e:
                self.serial.write("# channel %d: adapted table not saved (%s)" % (ch.index, e))

    def close_all(self):
        for ch in self.channels:
            ch.stop()
        self.store.remove(RUNNING)
        if self.pump is not None:
            self.pump.set(0)

    def run(self):
        # Boot's garbage (the config's parse, the tables' load) collected once: a frame too big
        # for the C stack comes from the heap on every call, and finding room for it behind
        # uncollected garbage cost a quarter of a 4-channel tick (tools/board_cost.py).
        gc.collect()
        t = self.clock.ticks_us()
        try:
            while True:
                now = self.clock.ticks_us()
                self.step(now)
                t = ticks_add(t, self.tick_us)
                if ticks_diff(t, now) < 0:
                    t = now  # late: no burst of catch-up ticks (time is passed in; none is owed)
                self.clock.sleep_until(t)
        except KeyboardInterrupt:
            self.close_all()
            self._hand_over()
            raise
        finally:
            self.close_all()  # a crash too (its watchdog, still armed, then resets the board)
            self.serial.write("# stopped: all valves closed")


def main():
    import machine

    Board(machine).run()

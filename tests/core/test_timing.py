# Valve pulses timed by the valves' one-shot timers, not by the loop: on a loop that ticks late
# by up to 0.9 ms, with 4 channels and serial traffic, a PULSE's pin stays high for the asked
# time to the microsecond, through the path a board uses (firmware/boards/common.OneShot).
# Without the timers, the same loop ends pulses on its ticks.  Runs on all interpreters.

from firmware.app import Board
from tests.core.fakes import FakeSerial, World, make_machine, scratch_store, write_file
from tests.core.fixtures import Lcg, synthetic_blob

CONFIG4 = """{"board": "pico", "limits": {"max_kpa": 102.0, "max_on_ms": 6000}, "channels": [
 {"charge_pin": 2, "discharge_pin": 3, "sensor": {"type": "i2c", "address": 40}, "lut": "lut0.bin"},
 {"charge_pin": 6, "discharge_pin": 7, "sensor": {"type": "i2c", "address": 41}, "lut": "lut1.bin",
  "controller": "hysteresis"},
 {"charge_pin": 8, "discharge_pin": 9, "sensor": {"type": "i2c", "address": 42}, "lut": "lut2.bin"},
 {"charge_pin": 10, "discharge_pin": 11, "sensor": {"type": "i2c", "address": 43}, "lut": "lut3.bin",
  "controller": "inverse-plus"}]}"""


class Rig:
    # A fake board whose clock the test moves: one-shot alarms fire at their own microsecond
    # (as the rp2's alarm pool does), and every pin edge is stamped with the time it happened.
    def __init__(self, timers):
        self.world = World(p_pa=0)
        self.alarms = []
        self.edges = []
        m = make_machine(self.world)
        rig = self
        pin_class = m.Pin

        class Pin(pin_class):
            def value(self, v=None):
                if v is not None and bool(v) != bool(rig.world.pins.get(self.n, 0)):
                    rig.edges.append((rig.world.t, self.n, 1 if v else 0))
                return pin_class.value(self, v)

        class Timer:
            ONE_SHOT = 0
            PERIODIC = 1

            def __init__(self, ident=-1):
                self.due = None

            def init(self, mode=1, period=0, tick_hz=1000, callback=None, hard=False):
                if mode == Timer.ONE_SHOT:
                    self.due = rig.world.t + period * 1000000 // tick_hz
                    self.callback = callback
                    if self not in rig.alarms:
                        rig.alarms.append(self)

            def deinit(self):
                if self in rig.alarms:
                    rig.alarms.remove(self)

        m.Pin = Pin
        if timers:
            m.Timer = Timer
        store = scratch_store()
        write_file(store, "config.json", CONFIG4)
        for k in range(4):
            write_file(store, "lut%d.bin" % k, synthetic_blob())
        self.serial = FakeSerial()
        self.board = Board(m, store, self, self.serial)
        self.rng = Lcg(11)

    def ticks_us(self):
        return self.world.t

    def run_until(self, t_us):
        # Alarms due before t_us fire at their time; the loop ticks every 1 ms, late by 0-0.9 ms.
        while True:
            due = None
            for a in self.alarms:
                if a.due <= t_us and (due is None or a.due < due.due):
                    due = a
            if due is None:
                break
            self.world.t = due.due
            self.alarms.remove(due)
            due.callback(due)
        self.world.t = t_us

    def loop(self, ms):
        for k in range(ms):
            tick = (self.world.t // 1000 + 1) * 1000
            self.run_until(tick + self.rng.below(900))
            if k % 3 == 0:
                self.serial.send("STATUS\n")  # serial traffic the loop serves meanwhile
            self.board.step(self.world.t)
            self.world.p = 20000  # the tank holds still: no channel meets its limits


def held_us(rig, on_us):
    rig.board.channels[0].set_controller("off")
    del rig.edges[:]
    rig.serial.send("PULSE 0 charge %d\n" % on_us)
    rig.loop(on_us // 1000 + 20)
    ups = [t for t, n, v in rig.edges if n == 2 and v]
    downs = [t for t, n, v in rig.edges if n == 2 and not v]
    assert len(ups) == 1 and len(downs) == 1, rig.edges
    return downs[0] - ups[0]


def test_pulses_end_on_their_timer():
    rig = Rig(timers=True)
    rig.loop(50)
    for on_us in (20000, 37000, 100000, 250000, 2500):
        held = held_us(rig, on_us)
        assert -100 <= held - on_us <= 100, (on_us, held)


def test_without_timers_the_loop_ends_them():
    rig = Rig(timers=False)
    rig.loop(50)
    errors = [held_us(rig, on_us) - on_us for on_us in (20000, 37000, 100000, 250000)]
    assert max(abs(e) for e in errors) > 100, errors  # the test above measures something


def test_a_pulse_re_timed_by_aim_ends_on_its_timer_at_its_new_length():
    # inverse-plus (aim is in its default): the reference moves on while its charge runs, the
    # pulse is re-timed and its alarm set again for what is left; the pin goes high once and
    # low once, at the table's on-time from the reading it started at to the new reference.
    from shared.lut import Lut
    rig = Rig(timers=True)
    rig.serial.send("CTRL 0 inverse-plus\n")
    rig.serial.send("SET 0 20000\n")
    rig.loop(50)
    lut = Lut(synthetic_blob())
    del rig.edges[:]
    rig.serial.send("SET 0 22000\n")
    rig.loop(3)
    rig.serial.send("SET 0 23000\n")
    rig.loop(lut.on_time_us(20000, 3000) // 1000 + 20)
    ups = [t for t, n, v in rig.edges if n == 2 and v]
    downs = [t for t, n, v in rig.edges if n == 2 and not v]
    assert len(ups) == 1 and len(downs) == 1, rig.edges
    held = downs[0] - ups[0]
    assert lut.on_time_us(20000, 2000) < lut.on_time_us(20000, 3000)
    assert -100 <= held - lut.on_time_us(20000, 3000) <= 100, held

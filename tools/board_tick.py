# The firmware's loop tick on a fake machine, for tools/board_cost.py (run by the unix port):
#     MICROPYPATH=.:.frozen micropython tools/board_tick.py CHANNELS CONTROLLER TICKS DIR [REFERENCE]
# Boots 1 channel (analog sensor, the default config) or 4 (I2C sensors: an RP2040 has three ADC
# inputs), runs TICKS of Board.step on a reference (REFERENCE): "steps" (the default) between 15 and
# 30 kPa every 500 ms, "creep" up from 15 kPa in rows of 10 Pa every 20 ms (zoo:creep's fastest
# drift), or "triangle" between 15 and 25 kPa at 1 Hz, a new value every tick (a chirp or a
# ramp streamed at 1 kHz), and prints the wall
# microseconds per tick, median of 5 blocks.  CONTROLLER "none" runs the same loop without the
# board (the fake plant alone), the baseline that board_cost.py subtracts.  DIR is an empty
# directory of this run's own, the board's flash (runs under valgrind may go in parallel).  It also prints how
# often a tick asks the serial line for input (one select.poll of stdin each on a board) and
# reads an I2C sensor (a bus transaction each).
#
# The machine here is as cheap as the fakes can be: the tank's sensor words are computed once
# per millisecond, with the plant, so a sensor read costs the firmware one call, as a register
# read does on a board, and not the fake's arithmetic.

import gc
import sys
import time

from firmware.store import Store
from tests.core.fakes import FakeSerial, World, write_file
from tests.core.fakes import make_machine as fake_machine
from tests.core.fixtures import synthetic_blob

SENSOR1 = '{"type": "analog", "adc": 0}'
SENSOR4 = '{"type": "i2c", "address": %d}'
PINS = ((2, 3), (6, 7), (8, 9), (10, 11))
REFERENCES = ("steps", "creep", "triangle")  # as tools/board_cost.py names them (this file runs on the unix port: nothing imports it)


def config(channels, controller):
    rows = []
    for k in range(channels):
        sensor = SENSOR1 if channels == 1 else SENSOR4 % (40 + k)
        rows.append('{"charge_pin": %d, "discharge_pin": %d, "sensor": %s, "lut": "lut%d.bin", "controller": "%s"}'
                    % (PINS[k][0], PINS[k][1], sensor, k, controller))
    return ('{"board": "pico", "limits": {"max_kpa": 102.0, "max_on_ms": 6000}, "watchdog_ms": 0, "channels": [%s]}'
            % ", ".join(rows))


class Tank(World):
    def __init__(self):
        World.__init__(self, p_pa=20000)
        self.i2c_reads = 0
        self.refresh()

    def refresh(self):
        self.adc = self.counts()
        self.i2c = self.i2c_word(0)

    def advance_ms(self):
        World.advance_ms(self)
        self.refresh()


def make_machine(world):
    # The tests' fake machine, with sensors that read the words the tank left.
    m = fake_machine(world)

    class ADC:
        def __init__(self, pin):
            pass

        def read_u16(self):
            return world.adc

    class I2C:
        def __init__(self, bus, sda=None, scl=None, freq=400000):
            pass

        def readfrom_into(self, address, buf):
            world.i2c_reads += 1
            c = world.i2c
            buf[0] = (c >> 8) & 0x3F
            buf[1] = c & 0xFF

    m.ADC, m.I2C = ADC, I2C
    return m


class FakeClock:
    def __init__(self, world):
        self.world = world

    def ticks_us(self):
        return self.world.t


class CountingSerial(FakeSerial):
    polls = 0

    def any(self):
        self.polls += 1
        return False


def main():
    channels, controller, ticks = int(sys.argv[1]), sys.argv[2], int(sys.argv[3])
    reference = sys.argv[5] if len(sys.argv) > 5 else "steps"
    if reference not in REFERENCES:
        print("error: reference %r: use one of %s" % (reference, ", ".join(REFERENCES)))
        sys.exit(2)
    mode = REFERENCES.index(reference)  # an int, so the loop compares no strings
    world = Tank()
    board = None
    if controller != "none":
        from firmware.app import Board

        store = Store(sys.argv[4])
        write_file(store, "config.json", config(channels, controller))
        blob = synthetic_blob()
        for k in range(channels):
            write_file(store, "lut%d.bin" % k, blob)
        serial = CountingSerial()
        board = Board(make_machine(world), store, FakeClock(world), serial)
        if len(board.channels) != channels or board.problems:
            print("boot_error", board.problems)
            sys.exit(1)
    gc.collect()  # as Board.run does before its loop
    blocks = []
    per = ticks // 5
    for b in range(5):
        t0 = time.ticks_us()
        for k in range(per):
            if board is not None:
                ms = world.t // 1000
                if mode == 1:  # creep
                    ref = 15000 + 10 * (ms // 20)
                elif mode == 2:  # triangle
                    ref = 15000 + 20 * (ms % 500 if ms % 1000 < 500 else 500 - ms % 500)
                else:
                    ref = 30000 if (ms // 500) % 2 else 15000
                for ch in board.channels:
                    ch.reference.ref_pa = ref
                board.step(world.t)
            world.advance_ms()
        blocks.append(time.ticks_diff(time.ticks_us(), t0) / per)
    if board is not None:
        for ch in board.channels:
            if ch.faults:
                print("fault", ch.index, ch.fault_text())
                sys.exit(1)
    print("us_per_tick %.3f" % sorted(blocks)[2])
    print("polls_per_tick %.3f" % (serial.polls / (5 * per) if board is not None else 0))
    print("i2c_reads_per_tick %.3f" % (world.i2c_reads / (5 * per)))


main()

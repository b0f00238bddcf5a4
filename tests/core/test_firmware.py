# The firmware on a fake machine: boot, protocol, faults, uploads.  Runs on all interpreters.

from binascii import crc32, hexlify

from firmware import tick as T
from shared.inverse_plus import ALL, DEFAULT, ECONOMY
from shared.lut import Lut
from shared.protocol import parse_reply
from tests.core.fakes import CONFIG, World, ask, boot, read_line, run_ms
from tests.core.fixtures import Lcg, locked, synthetic_blob


def reply(lines):
    replies = [ln for ln in lines if not ln.startswith("T ") and not ln.startswith("#")]
    assert len(replies) == 1, replies
    return parse_reply(replies[0])


def test_hello():
    board, world, serial = boot(CONFIG, synthetic_blob())
    ok, kind, f = reply(ask(board, world, serial, "HELLO"))
    assert ok and kind == "hello"
    assert f["proto"] == "1" and f["board"] == "pico" and f["channels"] == "1" and f["fw"]


def test_every_malformed_line_gets_err_and_no_valve_moves():
    board, world, serial = boot(CONFIG, synthetic_blob())
    ask(board, world, serial, "CTRL 0 off")
    rng = Lcg(5)
    bad = ["", "FOO", "SET", "SET 0", "SET x 100", "SET 9 100", "SET 0 1e3", "PULSE 0 sideways 100",
           "PULSE 0 charge -5", "PULSE 0 charge 99999999", "EXP 0 charge", "CTRL 0 pid", "LUT 0 DATA 0 00",
           "LUT 0 END", "STREAM fast", "READ 7", "HELLO there", "stop now"]
    for k in range(300):
        if k < len(bad):
            line = bad[k].encode()
        else:
            line = bytes(rng.below(256) for _ in range(1 + rng.below(40)))
            line = line.replace(b"\n", b"").replace(b"\x03", b"")
        n = len(serial.lines)
        serial.send(line + b"\n")
        read_line(board, world, serial)
        out = serial.lines[n:]
        assert len(out) == 1 and out[0].startswith("ERR "), (line, out)
    assert world.opened == 0
    ok, kind, _ = reply(ask(board, world, serial, "HELLO"))
    assert ok and kind == "hello"


def test_over_long_line_is_refused():
    board, world, serial = boot(CONFIG, synthetic_blob())
    ok, code, _ = reply(ask(board, world, serial, "SET 0 " + "1" * 400))
    assert not ok and code == "TOOLONG"


def test_set_reference_drives_the_inverse_controller():
    board, world, serial = boot(CONFIG, synthetic_blob())
    ok, kind, f = reply(ask(board, world, serial, "SET 0 20000"))
    assert ok and f["ref_pa"] == "20000"
    run_ms(board, world, 200)
    assert world.p > 5000 and world.opened >= 1


def test_over_pressure_vents_and_latches():
    board, world, serial = boot(CONFIG, synthetic_blob())
    ask(board, world, serial, "CTRL 0 off")
    world.leak = 300
    run_ms(board, world, 400)
    assert world.pins[3] == 1 or world.p <= 80000 + 300 * 2
    ok, kind, f = reply(ask(board, world, serial, "READ 0"))
    assert "over" in f["fault"]
    world.leak = 0
    run_ms(board, world, 300)
    ok, code, _ = reply(ask(board, world, serial, "SET 0 1000"))
    assert not ok and code == "FAULT"
    ok, kind, _ = reply(ask(board, world, serial, "CLEAR 0"))
    assert ok


def test_sensor_fault_closes_the_valves():
    board, world, serial = boot(CONFIG, synthetic_blob())
    ask(board, world, serial, "SET 0 30000")
    run_ms(board, world, 5)
    world.forced = 0  # open wire
    run_ms(board, world, 3)
    assert world.pins.get(2, 0) == 0 and world.pins.get(3, 0) == 0
    ok, kind, f = reply(ask(board, world, serial, "READ 0"))
    assert "sensor" in f["fault"]


def test_missing_lut_keeps_the_channel_closed():
    board, world, serial = boot(CONFIG, None)
    assert any("no file lut0.bin" in ln for ln in serial.lines)
    ok, code, msg = reply(ask(board, world, serial, "CTRL 0 inverse"))
    assert not ok and code == "NOLUT"
    ask(board, world, serial, "SET 0 30000", ms=100)
    assert world.opened == 0


def test_bad_config_reports_and_stays_safe():
    for text, needle in (("{", "not valid JSON"), ('{"board": "pico"}', "missing key 'limits'"),
                         (CONFIG.replace('"discharge_pin": 3', '"discharge_pin": 2'), "already used"),
                         (CONFIG.replace('"max_kpa": 80.0', '"max_kpa": "high"'), "must be a number"),
                         (CONFIG.replace('"controller": "inverse"', '"controller": "inverse-plus", "plus_opts": "turbo"'),
                          "channels[0].plus_opts: 'turbo': use default, all, none")):
        board, world, serial = boot(text, synthetic_blob())
        assert any(needle in ln for ln in serial.lines), (needle, serial.lines)
        ok, kind, f = reply(ask(board, world, serial, "STATUS"))
        assert ok and f["channels"] == "0" and f["problems"] == "1"
        assert world.opened == 0


def test_config_switches_inverse_plus_refinements_per_channel():
    for opts, want in (("", DEFAULT), ('"plus_opts": "-economy", ', ALL & ~ECONOMY), ('"plus_opts": "none", ', 0)):
        text = CONFIG.replace('"controller": "inverse"', opts + '"controller": "inverse-plus"')
        board, world, serial = boot(text, synthetic_blob())
        assert board.channels[0].ctl.opts == want, (opts, board.channels[0].ctl.opts)


def test_lut_upload_in_chunks():
    board, world, serial = boot(CONFIG, None)
    blob = synthetic_blob(settle_ms=700)
    ok, _, _ = reply(ask(board, world, serial, "LUT 0 BEGIN %d %d" % (len(blob), crc32(blob) & 0xFFFFFFFF)))
    assert ok
    for off in range(0, len(blob), 64):
        ok, _, f = reply(ask(board, world, serial, "LUT 0 DATA %d %s" % (off, hexlify(blob[off:off + 64]).decode())))
        assert ok
    ok, kind, f = reply(ask(board, world, serial, "LUT 0 END"))
    assert ok and f["installed"] == str(len(blob)) and f["settle_ms"] == "700"
    ok, kind, _ = reply(ask(board, world, serial, "CTRL 0 inverse"))
    assert ok
    f = open(board.store.path("lut0.bin"), "rb")
    assert f.read() == blob
    f.close()


def test_lut_upload_with_bad_crc_changes_nothing():
    board, world, serial = boot(CONFIG, None)
    blob = synthetic_blob()
    reply(ask(board, world, serial, "LUT 0 BEGIN %d %d" % (len(blob), 12345)))
    for off in range(0, len(blob), 64):
        ask(board, world, serial, "LUT 0 DATA %d %s" % (off, hexlify(blob[off:off + 64]).decode()))
    ok, code, _ = reply(ask(board, world, serial, "LUT 0 END"))
    assert not ok and code == "CRC"
    assert board.channels[0].lut is None


def test_experiment_replies_when_settled():
    board, world, serial = boot(CONFIG, synthetic_blob())
    ask(board, world, serial, "CTRL 0 off")
    n = len(serial.lines)
    serial.send("EXP 0 charge 20000\n")
    run_ms(board, world, 3000)
    ok, kind, f = reply(serial.lines[n:])
    assert ok and kind == "exp"
    assert int(f["after"]) - int(f["before"]) > 7000  # 20 ms at 400 Pa/ms, minus the sensor's steps
    assert int(f["rig_ms"]) >= 500


def test_stop_closes_everything():
    board, world, serial = boot(CONFIG, synthetic_blob())
    ask(board, world, serial, "SET 0 50000", ms=5)
    assert world.pins.get(2) == 1
    ok, kind, _ = reply(ask(board, world, serial, "STOP", ms=1))
    assert ok and world.pins.get(2) == 0 and world.pins.get(3) == 0


def test_channel_tick_allocates_nothing():
    board, world, serial = boot(CONFIG, synthetic_blob(settle_ms=100))
    ch = board.channels[0]

    def ticks():
        t = world.t
        for k in range(3000):
            ch.reference.ref_pa = 30000 if (k // 500) % 2 else 10000
            ch.tick(t)
            world.advance_ms()
            t = world.t
        return ch.out

    ticks()
    assert locked(ticks) >= 0


def test_analog_reference_source():
    cfg = CONFIG.replace('"reference": {"source": "serial", "initial_kpa": 0}',
                         '"reference": {"source": "analog", "adc": 1, "max_kpa": 60}')
    board, world, serial = boot(cfg, synthetic_blob(), World(noise=False))
    ask(board, world, serial, "CTRL 0 off")
    run_ms(board, world, 2)
    # The fake ADC reports the tank's counts on every input; the reference follows that input,
    # to within the deadband.
    ch = board.channels[0]
    k = (60000 << 12) // 65535
    assert ch.ref_source == "analog" and abs(ch.ref_pa - ((world.counts() * k) >> 12)) <= (192 * k >> 12) + 1
    ok, code, _ = reply(ask(board, world, serial, "SET 0 1000"))
    assert not ok and code == "BADARG"


def test_analog_reference_ignores_noise_on_a_pot_standing_still():
    from firmware.hal import AnalogReference

    class Adc:
        def __init__(self):
            self.level, self.rng, self.reads = 30000, Lcg(3), 0

        def read_u16(self):
            # +-60 counts of noise, and every 50th read a 150-count spike
            self.reads += 1
            spike = 150 if self.reads % 50 == 0 else 0
            return self.level + self.rng.below(121) - 60 + (spike if self.rng.below(2) else -spike)

    adc = Adc()
    ref = AnalogReference(adc, 100000)
    k = (100000 << 12) // 65535
    first = ref.read()
    assert abs(first - (30000 * k >> 12)) <= 200  # within 200 Pa of the pot

    def moved():
        n = 0
        for _ in range(5000):
            if ref.read() != first:
                n += 1
        return n

    assert locked(moved) == 0  # five seconds of noise move it not a pascal, and read allocates nothing
    adc.level = 31000  # the pot turned by 1.5 kPa: one step, a read later
    assert ref.read() == first and abs(ref.read() - (31000 * k >> 12)) <= 200


def test_sequence_reference_source():
    from tests.core.fakes import write_file

    cfg = CONFIG.replace('"reference": {"source": "serial", "initial_kpa": 0}',
                         '"reference": {"source": "sequence", "file": "grip.seq", "loop": true}')
    board, world, serial = boot(None, synthetic_blob())
    write_file(board.store, "config.json", cfg)
    write_file(board.store, "grip.seq", "# grasp cycle\n0 0\n100 25000\n300 5000\n400 0\n")
    from firmware.app import Board
    from tests.core.fakes import FakeClock, make_machine

    board = Board(make_machine(world), board.store, FakeClock(world), serial)
    seen = []
    for _ in range(900):
        board.step(world.t)
        world.advance_ms()
        seen.append(board.channels[0].ref_pa)
    assert seen[50] == 0 and seen[150] == 25000 and seen[350] == 5000 and seen[450] == 0 and seen[550] == 25000


def test_buttons_reference_source():
    cfg = CONFIG.replace('"reference": {"source": "serial", "initial_kpa": 0}',
                         '"reference": {"source": "buttons", "grip_pin": 20, "release_pin": 21, '
                         '"grip_kpa": 40, "release_kpa": 2}')
    board, world, serial = boot(cfg, synthetic_blob())
    run_ms(board, world, 2)
    assert board.channels[0].ref_pa == 2000
    world.pins[20] = 0  # grip pressed (to ground)
    run_ms(board, world, 2)
    world.pins[20] = 1
    run_ms(board, world, 2)
    assert board.channels[0].ref_pa == 40000
    world.pins[21] = 0
    run_ms(board, world, 2)
    assert board.channels[0].ref_pa == 2000


def test_store_survives_a_write_cut_at_every_offset():
    from firmware.store import Store
    from tests.core.fakes import scratch_store, write_file

    store = scratch_store()
    old, new = synthetic_blob(settle_ms=100), synthetic_blob(settle_ms=200)
    for cut in range(0, len(new), 97):
        write_file(store, "lut0.bin", old)
        write_file(store, "lut0.bin.new", new[:cut])  # the power went during the write
        data, lut, why = Store(store.root).load("lut0.bin", Lut)
        assert data == old and why is None


def test_timer_guard_closes_a_valve_when_the_loop_stalls():
    from firmware.app import Board
    from tests.core.fakes import FakeClock, FakeSerial, World, make_machine, scratch_store, write_file

    world = World()
    m = make_machine(world)
    timers = []

    class Timer:
        PERIODIC = 1

        def __init__(self, ident):
            pass

        def init(self, period=0, mode=1, callback=None):
            timers.append(callback)

    m.Timer = Timer
    store = scratch_store()
    write_file(store, "config.json", CONFIG)
    write_file(store, "lut0.bin", synthetic_blob())
    serial = FakeSerial()
    board = Board(m, store, FakeClock(world), serial)
    assert len(timers) == 1
    serial.send("PULSE 0 charge 2000000\n")
    run_ms(board, world, 5)
    assert world.pins[2] == 1
    world.t += 3000000 + 50000  # the loop stalls past max_on (3 s) without ticking
    timers[0](None)
    assert world.pins[2] == 0 and world.pins[3] == 0
    assert "stall" in board.channels[0].fault_text()


def test_inverse_plus_adapts_and_the_board_saves_the_table_atomically():
    board, world, serial = boot(CONFIG, synthetic_blob())
    ok, _, _ = reply(ask(board, world, serial, "CTRL 0 inverse-plus"))
    assert ok
    for k in range(14):  # steps up and down; the fake tank is 3x faster than the table thinks
        ask(board, world, serial, "SET 0 %d" % (26000 if k % 2 else 20000))
        run_ms(board, world, 700)
    ch = board.channels[0]
    assert ch.ctl.adapter.updates >= 8
    before = board.store.load("lut0.bin", Lut)[0]
    board._persist()
    saved, lut, why = board.store.load("lut0.bin", Lut)
    assert why is None and saved != before  # a valid blob (CRC resealed), and the adapted one
    assert lut.on_time_us(20000, 6000) == ch.lut.on_time_us(20000, 6000) < Lut(before).on_time_us(20000, 6000)
    assert ch.adapted_blob(8) is None  # nothing new since


def fault_after(controller, ref_pa, ms):
    # A fresh board holding ref_pa with this controller for ms: the fault READ then reports.
    board, world, serial = boot(CONFIG, synthetic_blob())
    ask(board, world, serial, "CTRL 0 " + controller)
    ask(board, world, serial, "SET 0 %d" % ref_pa)
    run_ms(board, world, ms)
    return reply(ask(board, world, serial, "READ 0"))[2]["fault"]


def test_a_frozen_reading_closes_the_valves():
    # Valves closed: 1.5 s of identical readings; a working valve: 12 ms.
    for ref, limit_ms in ((0, 1500), (40000, 15)):
        board, world, serial = boot(CONFIG, synthetic_blob())
        ask(board, world, serial, "CTRL 0 hysteresis")
        run_ms(board, world, 200)
        ask(board, world, serial, "SET 0 %d" % ref)
        world.forced = world.counts()  # the sensor freezes
        run_ms(board, world, limit_ms + 10)
        ok, _, f = reply(ask(board, world, serial, "READ 0"))
        assert "frozen" in f["fault"] and world.pins.get(2, 0) == 0 and world.pins.get(3, 0) == 0, (ref, f)
    # A live reading at rest for as long is no fault.
    assert fault_after("off", 0, 3000) == "none"


def test_a_quiet_run_at_rest_does_not_carry_into_a_valves_opening():
    # A live sensor at rest repeats itself now and then (runs of 20 in an hour); the valve's
    # first milliseconds, before the air moves, must not add to such a run.
    board, world, serial = boot(CONFIG, synthetic_blob())
    ask(board, world, serial, "CTRL 0 hysteresis")
    world.forced = world.counts()
    run_ms(board, world, 30)  # a quiet run at rest ...
    ask(board, world, serial, "SET 0 40000")
    run_ms(board, world, 8)  # ... and the valve's opening delay: the reading has not moved yet
    world.forced = None
    run_ms(board, world, 50)
    assert reply(ask(board, world, serial, "READ 0"))[2]["fault"] == "none"


def test_a_leak_to_atmosphere_closes_the_valves():
    board, world, serial = boot(CONFIG, synthetic_blob())
    ask(board, world, serial, "CTRL 0 hysteresis")
    ask(board, world, serial, "SET 0 40000")
    run_ms(board, world, 2500)
    assert reply(ask(board, world, serial, "READ 0"))[2]["fault"] == "none"  # settled, no leak yet
    world.leak = -3  # 3 kPa/s out through a hole
    run_ms(board, world, 1100)
    ok, _, f = reply(ask(board, world, serial, "READ 0"))
    assert "drain" in f["fault"] and world.opened == 1
    p = world.p
    run_ms(board, world, 500)
    assert world.opened == 1 and world.p < p  # closed, not fighting the leak


def test_a_lost_supply_closes_the_valves_but_a_filling_receiver_does_not():
    cfg = CONFIG.replace('"channels"', '"supply_sensor": {"type": "analog", "adc": 1, "range_kpa": 103.421},\n  '
                                       '"channels"')
    world = World()
    world.supply_pin = 27
    world.supply_pa = 5000  # at boot the pump is still filling the receiver
    board, world, serial = boot(cfg, synthetic_blob(), world)
    run_ms(board, world, 50)
    assert reply(ask(board, world, serial, "READ 0"))[2]["fault"] == "none"
    world.supply_pa = 100000
    run_ms(board, world, 50)
    ask(board, world, serial, "SET 0 30000")
    world.supply_pa = 10000  # the supply is lost (under supply_min, 20 kPa by default)
    run_ms(board, world, 3)
    ok, _, f = reply(ask(board, world, serial, "READ 0"))
    assert "supply" in f["fault"] and world.pins.get(2, 0) == 0
    ok, _, st = reply(ask(board, world, serial, "STATUS"))
    assert st["supply_pa"] == "0" or int(st["supply_pa"]) < 20000


def test_a_boot_after_power_loss_is_reported_until_cleared():
    board, world, serial = boot(CONFIG, synthetic_blob())
    assert reply(ask(board, world, serial, "STATUS"))[2]["boot"] == "clean"
    # The power goes: no clean stop, so the marker stays; the next boot finds it.
    from firmware.app import Board
    from tests.core.fakes import FakeClock, FakeSerial, make_machine

    serial2 = FakeSerial()
    board2 = Board(make_machine(world), board.store, FakeClock(world), serial2)
    assert any("without a clean stop" in ln for ln in serial2.lines)
    ok, _, st = reply(ask(board2, world, serial2, "STATUS"))
    assert st["boot"] == "unclean" and "fault:none" in st["ch0"]  # reported, and the channel runs
    assert reply(ask(board2, world, serial2, "STATUS"))[2]["boot"] == "unclean"  # latched
    reply(ask(board2, world, serial2, "CLEAR"))
    assert reply(ask(board2, world, serial2, "STATUS"))[2]["boot"] == "clean"
    # A clean stop removes the marker.
    board2.close_all()
    board3 = Board(make_machine(world), board.store, FakeClock(world), FakeSerial())
    assert board3.server.boot == "clean"


def test_a_leak_the_controller_keeps_topping_up_is_caught_too():
    # A hole big enough that hysteresis recharges every ~1.2 s: never 2 s of quiet, but charge
    # after charge on a reference that has been steady for 10 s.
    board, world, serial = boot(CONFIG, synthetic_blob())
    ask(board, world, serial, "CTRL 0 hysteresis")
    world.p = 40000
    world.leak = -12
    ask(board, world, serial, "SET 0 40000")
    run_ms(board, world, 9900)
    assert reply(ask(board, world, serial, "READ 0"))[2]["fault"] == "none" and world.opened >= 6
    run_ms(board, world, 4000)
    assert "drain" in reply(ask(board, world, serial, "READ 0"))[2]["fault"]
    # Without the hole, 15 s on the same reference raise nothing.
    assert fault_after("hysteresis", 40000, 15000) == "none"
    # CLEAR, a raw pulse or an experiment moves the pressure away: the top-ups on the way back
    # count only once the reference has been steady for 10 s again.
    assert reply(ask(board, world, serial, "CLEAR 0"))[0]
    world.leak = 0
    run_ms(board, world, 100)
    steady, refills = T.LAYOUT[4:6]
    st = board.channels[0].st
    assert st[steady] == 0 and st[refills] == 0  # counting afresh


def test_a_noisy_reading_closes_the_valves():
    board, world, serial = boot(CONFIG, synthetic_blob())
    ask(board, world, serial, "SET 0 30000")
    run_ms(board, world, 20)
    base = world.counts()
    for k in range(6):  # +-2.2 kPa sample to sample: no air moves like that
        world.forced = base + (1000 if k % 2 else -1000)
        run_ms(board, world, 1)
    ok, _, f = reply(ask(board, world, serial, "READ 0"))
    assert f["fault"] == "noisy" and world.pins.get(2, 0) == 0 and world.pins.get(3, 0) == 0


def test_clear_starts_the_leak_watch_afresh():
    # What the windows saw before CLEAR does not latch `drain` again at once: the watch waits
    # for 2 s of rest, as after any pulse, and then finds a hole that is still there.
    board, world, serial = boot(CONFIG, synthetic_blob())
    ask(board, world, serial, "CTRL 0 hysteresis")
    ask(board, world, serial, "SET 0 40000")
    run_ms(board, world, 2500)
    ask(board, world, serial, "CTRL 0 off")
    world.leak = -3
    run_ms(board, world, 1100)
    assert "drain" in reply(ask(board, world, serial, "READ 0"))[2]["fault"]
    assert reply(ask(board, world, serial, "CLEAR 0"))[0]
    run_ms(board, world, 1500)
    assert reply(ask(board, world, serial, "READ 0"))[2]["fault"] == "none"
    run_ms(board, world, 1500)
    assert "drain" in reply(ask(board, world, serial, "READ 0"))[2]["fault"]


def test_leak_checks_still_work_after_a_long_hold():
    # Ten minutes on one reference, resting: past 2**29 us, where a tick difference wraps.
    board, world, serial = boot(CONFIG, synthetic_blob())
    ask(board, world, serial, "CTRL 0 hysteresis")
    ask(board, world, serial, "SET 0 40000")
    run_ms(board, world, 300)
    for _ in range(6000):  # 600 s at a 100 ms tick
        board.step(world.t)
        world.advance(100)
    assert reply(ask(board, world, serial, "READ 0"))[2]["fault"] == "none"
    world.leak = -3
    for _ in range(40):
        board.step(world.t)
        world.advance(100)
    assert "drain" in reply(ask(board, world, serial, "READ 0"))[2]["fault"]


def test_sequences_keep_time_for_hours():
    from firmware.sequence import Sequence
    from shared.compat import ticks_add

    # Past 2**29 us a single ticks difference from the start would wrap; the sequence must not.
    once = Sequence("0 1000\n600000 2000\n1500000 3000\n")
    loop = Sequence("0 10\n7000 20\n9000 30\n", loop=True)  # a 9 s period
    now = ticks_add(0, -5000000)
    once.start(now)
    loop.start(now)
    seen = set()
    for k in range(1, 20001):  # 2000 s at a 100 ms tick
        now = ticks_add(now, 100000)
        seen.add(once.read(now))
        ms = (k * 100) % 9000
        assert loop.read(now) == (10 if ms < 7000 else 20), (k, ms)
    assert seen == {1000, 2000, 3000} and once.read(now) == 3000


def test_adapted_tables_are_saved_only_with_the_valves_closed():
    from firmware.app import PERSIST_US
    from shared.compat import ticks_add

    board, world, serial = boot(CONFIG, synthetic_blob())
    ask(board, world, serial, "CTRL 0 inverse-plus")
    for k in range(14):
        ask(board, world, serial, "SET 0 %d" % (26000 if k % 2 else 20000))
        run_ms(board, world, 700)
    assert board.channels[0].ctl.adapter.dirty >= 8
    before = board.store.load("lut0.bin", Lut)[0]
    ask(board, world, serial, "SET 0 45000")  # a long charge is open ...
    assert world.pins.get(2) == 1
    board.persisted_at = ticks_add(world.t, -PERSIST_US - 1)
    run_ms(board, world, 1)
    assert board.store.load("lut0.bin", Lut)[0] == before  # ... so nothing is written now
    run_ms(board, world, 1500)  # closed again: the table goes to flash
    assert board.store.load("lut0.bin", Lut)[0] != before

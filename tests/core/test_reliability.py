# Corrupt blobs, cut writes and protocol garbage, on every interpreter (issue: reliability).

from shared.blob import BlobError, parse
from tests.core.fakes import CONFIG, ask, boot, read_line, scratch_store, write_file
from tests.core.fixtures import Lcg, raises, synthetic_blob

FUZZ_LINES = 20000  # tests/test_reliability.py runs 100 000 on the unix port


def test_every_flipped_byte_is_rejected():
    blob = synthetic_blob()
    bad = bytearray(blob)
    for k in range(len(blob)):
        bad[k] ^= 0xFF
        e = raises(BlobError, parse, bytes(bad))
        assert str(e)
        bad[k] ^= 0xFF


def test_a_corrupt_table_keeps_the_channel_closed():
    blob = bytearray(synthetic_blob())
    blob[200] ^= 1
    board, world, serial = boot(CONFIG, bytes(blob))
    assert any("bad CRC" in ln for ln in serial.lines)
    ask(board, world, serial, "SET 0 30000", ms=200)
    assert world.opened == 0


def cut_states(old, new):
    # Every state a power loss can leave the store in while it replaces old by new.
    for cut in range(0, len(new) + 1, 61):
        yield {"lut0.bin": old, "lut0.bin.new": new[:cut]}  # cut while writing .new
    yield {"lut0.bin": old, "lut0.bin.new": new}  # written, not yet renamed
    yield {"lut0.bin.old": old, "lut0.bin.new": new}  # between the two renames
    yield {"lut0.bin": new, "lut0.bin.old": old}  # renamed, .old not yet removed


def test_power_loss_while_writing_a_table_leaves_old_or_new():
    from firmware.store import Store
    from shared.lut import Lut

    old, new = synthetic_blob(settle_ms=100), synthetic_blob(settle_ms=200)
    for files in cut_states(old, new):
        store = scratch_store()
        for name in files:
            write_file(store, name, files[name])
        data, lut, why = Store(store.root).load("lut0.bin", Lut)
        assert why is None and data in (old, new)
        if "lut0.bin.new" in files and len(files["lut0.bin.new"]) == len(new):
            assert data == new  # the newest valid copy wins


MAX_ARGS = {"HELLO": 0, "READ": 1, "SET": 2, "CTRL": 2, "PULSE": 3, "EXP": 4, "STREAM": 1, "STATUS": 0, "CLEAR": 1,
            "STOP": 0, "LUT": 4}
WRONG = ("x", "1e3", "--", "charg", "0x10", "99999999999", "-99999999999", "1.5", "inverse+", "")
NAMES = sorted(MAX_ARGS)


def malformed(rng):
    # One malformed line: random bytes, a command with too many arguments, a mangled command
    # name, or a command with arguments of the wrong form.
    kind = rng.below(4)
    if kind == 0:  # never \n (it ends the line) nor Ctrl-C (the REPL's keyboard interrupt)
        return bytes(b for b in (rng.below(256) for _ in range(1 + rng.below(30))) if b not in (10, 3))
    cmd = NAMES[rng.below(len(NAMES))]
    if kind == 1:
        n = MAX_ARGS[cmd] + 1 + rng.below(3)
        return (cmd + " " + " ".join(str(rng.below(50)) for _ in range(n))).encode()
    if kind == 2:
        return (cmd.lower() + "xyz"[rng.below(3)] + " 0 1").encode()
    forms = {"SET": "SET 0 %s", "PULSE": "PULSE 0 %s 1000", "EXP": "EXP 0 charge %s", "CTRL": "CTRL 0 %s",
             "STREAM": "STREAM %s", "READ": "READ %s", "CLEAR": "CLEAR %s", "LUT": "LUT 0 DATA %s 00"}
    key = sorted(forms)[rng.below(len(forms))]
    return (forms[key] % WRONG[rng.below(len(WRONG) - 1)]).encode()


def fuzz(board, world, serial, n, seed):
    # Returns how many lines did not get exactly one ERR.
    rng = Lcg(seed)
    bad = 0
    for _ in range(n):
        serial.send(malformed(rng) + b"\n")
        read_line(board, world, serial)
        if len(serial.lines) != 1 or not serial.lines[0].startswith("ERR "):
            bad += 1
        del serial.lines[:]
    return bad


def test_protocol_fuzz_never_crashes_nor_moves_a_valve():
    board, world, serial = boot(CONFIG, synthetic_blob())
    ask(board, world, serial, "CTRL 0 off")
    del serial.lines[:]
    opened = world.opened
    bad = fuzz(board, world, serial, FUZZ_LINES, 9)
    assert bad == 0
    assert world.opened == opened and world.pins[2] == 0 and world.pins[3] == 0
    ok = ask(board, world, serial, "HELLO")
    assert len(ok) == 1 and ok[0].startswith("OK hello")

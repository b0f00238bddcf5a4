# The protocol fuzz at scale, on whichever interpreter runs it:
#     MICROPYPATH=.:.frozen micropython tests/fuzz_firmware.py 100000
import sys

from tests.core.fakes import CONFIG, ask, boot, remove_scratch
from tests.core.fixtures import synthetic_blob
from tests.core.test_reliability import fuzz

n = int(sys.argv[1])
board, world, serial = boot(CONFIG, synthetic_blob())
ask(board, world, serial, "CTRL 0 off")
del serial.lines[:]
opened = world.opened
bad = fuzz(board, world, serial, n, 20261213)
hello = ask(board, world, serial, "HELLO")
remove_scratch()
print("lines %d not_err %d valve_openings %d hello %s" % (n, bad, world.opened - opened,
                                                            "ok" if hello and hello[0].startswith("OK hello") else "no"))

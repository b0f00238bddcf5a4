"""The REPL and re-flashing on a board whose firmware arms the watchdog (config.json's 1 s): the
virtual board's watchdog runs in every state, as the silicon's does, so the race is real here."""

import os
import sys
import time

from tests.targets import needs_micropython
from tests.vboard import VBoard, run

MPREMOTE = os.path.join(os.path.dirname(sys.executable), "mpremote")


def mpremote(port, *args, timeout=15):
    r = run(["timeout", str(timeout), MPREMOTE, "connect", port, *args], timeout=timeout + 10)
    return r.returncode, r.stdout + r.stderr


@needs_micropython
def test_the_repl_and_make_flash_survive_the_watchdog():
    with VBoard("--orifice", "0.9") as board:
        time.sleep(2)  # the firmware runs, feeding its watchdog
        rc, out = mpremote(board.port, "exec", "import time; time.sleep(3); print('alive')")
        assert rc == 0 and "alive" in out, out  # 3 s at the REPL: the hand-over stopped the watchdog
        r = run(["timeout", "120", "make", "-s", "flash", f"PORT={board.port}", "LUT="], timeout=150)
        assert r.returncode == 0 and "flashed" in r.stdout, r.stdout + r.stderr


@needs_micropython
def test_an_armed_watchdog_resets_the_repl():
    # The race the hand-over prevents: a watchdog left armed resets a board at its REPL.
    with VBoard("--orifice", "0.9") as board:
        rc, out = mpremote(board.port, "exec", "import machine; machine.WDT(timeout=1000); print('armed')")
        assert rc == 0 and "armed" in out, out
        rc, out = mpremote(board.port, "exec", "import time; time.sleep(3); print('alive')", timeout=10)
        assert rc != 0 and "alive" not in out, out

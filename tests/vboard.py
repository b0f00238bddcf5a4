"""Helpers for tests that drive virtual boards (python -m sim.board)."""

import subprocess
import time

from sim.board import BoardProcess as VBoard  # noqa: F401  (the tests' name for it)
from tests.targets import ROOT


def run(cmd, timeout=600):
    return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=timeout)


def wait_for(predicate, timeout=30.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.05)
    return False

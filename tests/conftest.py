import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def pytest_sessionfinish(session, exitstatus):
    # The firmware cases' scratch stores (tests/core/fakes.py) are removed once the run ends.
    fakes = sys.modules.get("tests.core.fakes")
    if fakes:
        fakes.remove_scratch()

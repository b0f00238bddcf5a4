"""Where the installed tools are: next to this Python first (the project's .venv), then PATH."""

import shutil
import sys
from pathlib import Path


def find(name):
    """The path of an executable such as micropython, mpy-cross or mpremote, or None."""
    here = Path(sys.executable).parent / name
    return str(here) if here.exists() else shutil.which(name)

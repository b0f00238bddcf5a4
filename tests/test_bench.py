"""tools/bench.py --only: one section re-run, the rest of BENCHMARKS.md as it was."""

import subprocess
import sys

import pytest

from tools.bench import SECTIONS, replace_section

TEXT = "# Benchmarks\n\n## A\n\nold a\n\n## B\n\nold b\n\n## C\n\nold c\n"


def test_a_section_is_replaced_up_to_the_next_heading():
    assert replace_section(TEXT, ["## B", "", "new b", ""]) == TEXT.replace("old b", "new b")
    assert replace_section(TEXT, ["## C", "", "new c"]) == TEXT.replace("old c\n", "new c")


def test_a_section_missing_from_the_file_is_refused():
    with pytest.raises(SystemExit, match="no section '## D' in the file"):
        replace_section(TEXT, ["## D", ""])


def test_only_refuses_a_missing_file_before_measuring(tmp_path):
    out = tmp_path / "none.md"
    r = subprocess.run([sys.executable, "tools/bench.py", "--only", "board-cost", "--out", str(out)],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 1 and "no such file to replace a section in" in r.stderr
    assert not out.exists()
    r = subprocess.run([sys.executable, "tools/bench.py", "--only", "nonesuch"], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 2 and "invalid choice: 'nonesuch'" in r.stderr
    assert sorted(SECTIONS) == ["board-cost", "closed-loop", "core", "firmware", "held-out", "held-out-2",
                                "held-out-plans", "plans", "plus", "vboard", "zoo", "zoo-plans"]

"""The core cases (tests/core) on the board interpreters, and mpy-cross over all board code."""

import re

import pytest

from tests.targets import (MPY_CROSS, ROOT, needs_micropython, needs_mpy_cross, needs_wasm,
                           run_micropython, run_wasm)

RUNNER = ROOT / "tests/core/runner.py"


def summary(out):
    m = re.search(r"(\d+) passed, (\d+) failed", out)
    assert m, out
    return int(m.group(1)), int(m.group(2))


def core_case_count():
    n = 0
    for path in (ROOT / "tests/core").glob("test_*.py"):
        n += len(re.findall(r"^def test_", path.read_text(), re.M))
    return n


@pytest.mark.parametrize("runner", [pytest.param(run_micropython, id="unix-port", marks=needs_micropython),
                                    pytest.param(run_wasm, id="wasm-port-32bit", marks=needs_wasm)])
def test_core_cases_on_micropython(runner):
    r = runner(RUNNER)
    passed, failed = summary(r.stdout)
    assert failed == 0 and r.returncode == 0, r.stdout[-3000:] + r.stderr
    assert passed == core_case_count()


@needs_micropython
@needs_mpy_cross
def test_core_cases_on_the_boards_build_with_the_tick_in_viper(tmp_path):
    # What `make flash` installs, built for this machine (x64 here): every board module as mpy-cross
    # bytecode and the tick's modules as viper code, as a Pico gets them for armv6m.  The same
    # cases pass, so the viper tick and quiet window decide as the source does everywhere else.
    from host.flash import VIPER, build, local_arch

    arch = local_arch()
    if arch is None:
        pytest.skip("this unix port runs no native code")
    dest = build(tmp_path / "board", arch=arch)
    probe = tmp_path / "probe.py"
    probe.write_text("import firmware.tick, shared.window\nprint(firmware.tick.__file__, shared.window.__file__)\n")
    r = run_micropython(probe, first=dest)
    assert r.stdout.split() == [str(dest / m.with_suffix(".mpy")) for m in VIPER], r.stdout + r.stderr
    r = run_micropython(RUNNER, first=dest)
    passed, failed = summary(r.stdout)
    assert failed == 0 and r.returncode == 0, r.stdout[-3000:] + r.stderr
    assert passed == core_case_count()


@needs_micropython
def test_core_cases_on_a_source_build_with_the_tick_in_viper(tmp_path):
    # A board whose MicroPython cannot read this mpy-cross's output gets .py sources; the tick's
    # modules come marked @micropython.viper, and the board's own compiler (the unix port's,
    # here) emits them as native code.  The same cases pass.
    from host.flash import VIPER, build, local_arch

    arch = local_arch()
    if arch is None:
        pytest.skip("this unix port runs no native code")
    dest = build(tmp_path / "board", bytecode=False, arch=arch)
    assert all("@micropython.viper\ndef tick(" in (dest / m).read_text() for m in VIPER[:1])
    probe = tmp_path / "probe.py"
    probe.write_text("import firmware.tick\nprint(type(firmware.tick.tick).__name__, firmware.tick.__file__)\n")
    r = run_micropython(probe, first=dest)
    assert r.stdout.split()[-1] == str(dest / VIPER[0]), r.stdout + r.stderr
    r = run_micropython(RUNNER, first=dest)
    passed, failed = summary(r.stdout)
    assert failed == 0 and r.returncode == 0, r.stdout[-3000:] + r.stderr
    assert passed == core_case_count()


@needs_wasm
def test_wasm_port_is_32_bit():
    probe = ROOT / "tests/wasm/probe.py"
    r = run_wasm(probe)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "ticks_period=1073741824 smallint_alloc=True" in r.stdout


BOARD_FILES = sorted(p for d in ("shared", "firmware") for p in (ROOT / d).rglob("*.py"))


@needs_mpy_cross
@pytest.mark.parametrize("path", BOARD_FILES, ids=lambda p: str(p.relative_to(ROOT)))
def test_mpy_cross_compiles(path, tmp_path):
    import subprocess

    r = subprocess.run([MPY_CROSS, "-o", str(tmp_path / "out.mpy"), str(path)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr

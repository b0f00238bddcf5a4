# Runs the core cases on any interpreter (the MicroPython ports have no pytest):
#     micropython tests/core/runner.py            (MICROPYPATH=<repo>:.frozen)
# Prints PASS/FAIL per case and closes with "N passed, M failed".

import gc
import sys

MODULES = ("test_lut", "test_pulse", "test_controllers", "test_plus", "test_alloc", "test_firmware", "test_timing",
           "test_reliability")


def run(modules=MODULES):
    passed = failed = 0
    for name in modules:
        full = "tests.core." + name
        __import__(full)
        mod = sys.modules[full]
        for attr in sorted(dir(mod)):
            if not attr.startswith("test_"):
                continue
            gc.collect()  # each case starts on a heap the cases before left whole (a port's is small)
            try:
                getattr(mod, attr)()
                passed += 1
                print("PASS", name, attr)
            except Exception as e:  # report every failing case, then carry on
                failed += 1
                print("FAIL", name, attr, repr(e))
                if hasattr(sys, "print_exception"):
                    sys.print_exception(e)
    if "tests.core.fakes" in sys.modules:
        sys.modules["tests.core.fakes"].remove_scratch()
    print("%s: %d passed, %d failed" % (sys.implementation.name, passed, failed))
    return failed


if __name__ == "__main__":
    sys.exit(1 if run(sys.argv[1:] or MODULES) else 0)

"""The tally of one test script: `check(name, ok, detail)` prints PASS or
FAIL and counts; `check.finish()` prints "N passed, M failed" and exits 1
if any failed (tests/canopen/run reads the exit status)."""
import sys


class Checks:
    def __init__(self):
        self.passed = self.failed = 0

    def __call__(self, name, ok, detail=""):
        if ok:
            self.passed += 1
            print(f"PASS {name}")
        else:
            self.failed += 1
            print(f"FAIL {name}: {detail}")
        return ok

    def finish(self):
        print(f"{self.passed} passed, {self.failed} failed")
        sys.exit(1 if self.failed else 0)

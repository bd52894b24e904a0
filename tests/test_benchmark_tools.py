"""The benchmark tools refuse bad input with one clear line (the timing itself is not tested)."""

import subprocess
import sys
from pathlib import Path

COMPARE = Path(__file__).parents[1] / "benchmarks" / "compare.py"


def test_compare_refuses_a_version_that_is_not_a_revision():
    done = subprocess.run([sys.executable, str(COMPARE), "no-such-revision-xyz", "."],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    assert "'no-such-revision-xyz' is not a git revision" in lines[0]
    assert "'.' for the working tree" in lines[0]
    assert done.stdout == ""

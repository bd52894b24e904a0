"""Settling benchmark of issue 3: prints particle-steps per second, writes a table.

    python benchmarks/run.py [--grains 2000] [--duration 4] [--threads 2] [--shape disk ...]

Same as ``spheropoly bench``; the table goes to benchmarks/results.md. Compilation is done by a
warm-up run and not counted; see spheropoly/bench.py for the scene and the error figure.
"""

import sys
from pathlib import Path

from spheropoly.cli import main

if __name__ == "__main__":
    args = sys.argv[1:]
    if "--table" not in args:
        args += ["--table", str(Path(__file__).with_name("results.md"))]
    sys.exit(main(["bench", *args]))

"""Time to ``import coopctl`` and to its first use, beside the libraries it builds on.

Each figure is the median wall time [s] of ``repeats`` fresh interpreters running one
statement (``python -c ...``), measured in the same run; ``python -c pass`` is the
interpreter's own start-up, and the "net" column subtracts it.  ``import coopctl``
loads only the error tree: the public names are imported on first access (PEP 562),
so the rows after it show what a first use costs (the model layer, then the whole
application layer with python-control, matplotlib and rerun).

Run: ``.venv/bin/python benchmarks/bench_import.py [--repeats 11]``.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time

STATEMENTS = [
    ("interpreter start-up", "pass"),
    ("import coopctl", "import coopctl"),
    ("peer: import pinocchio", "import pinocchio"),
    ("peer: import numpy, scipy.linalg", "import numpy, scipy.linalg"),
    ("first use: coopctl.CooperativeSystem", "import coopctl; coopctl.CooperativeSystem"),
    ("first use: coopctl.load_system", "import coopctl; coopctl.load_system"),
    ("first use: coopctl.run_experiment", "import coopctl; coopctl.run_experiment"),
    ("peer: import control (python-control)", "import control"),
]


def wall(statement: str) -> float:
    """Return the wall time [s] of one fresh interpreter running ``statement``."""
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", statement], check=True)
    return time.perf_counter() - t0


def main() -> None:
    """Print the table of medians."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=11)
    args = parser.parse_args()
    for _, statement in STATEMENTS:   # warm the file cache
        wall(statement)
    rows = []
    for label, statement in STATEMENTS:
        rows.append((label, statistics.median(wall(statement) for _ in range(args.repeats))))
    base = rows[0][1]
    print(f"| statement | median [s] | net of start-up [s] |  ({args.repeats} runs each)")
    print("|---|---|---|")
    for label, value in rows:
        print(f"| {label} | {value:.3f} | {value - base:.3f} |")


if __name__ == "__main__":
    main()

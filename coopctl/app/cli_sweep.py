"""The ``coopctl sweep`` sub-command: its arguments and what it prints."""

from __future__ import annotations

import argparse
from typing import Any


def add_sweep_parser(sub: Any) -> None:
    """Add ``sweep`` to the command line's sub-parsers."""
    p_swp = sub.add_parser("sweep", help="run every combination of a grid of overrides")
    p_swp.add_argument("config", help="path to a YAML config")
    p_swp.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2,...",
                       help="a config key path and its values (repeat for more keys)")
    p_swp.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                       dest="fixed", help="an override applied to every run (repeatable)")
    p_swp.add_argument("--workers", type=int, default=None,
                       help="local worker processes (default min(2, CPUs))")
    p_swp.add_argument("--dask", default=None, metavar="ADDRESS",
                       help="run on the Dask scheduler at ADDRESS instead")
    p_swp.add_argument("--out", default=None, help="sweep folder (default sweeps/<name>-<time>)")
    p_swp.add_argument("--no-record", action="store_true",
                       help="do not write each run's recording")
    p_swp.add_argument("--point-timeout", type=float, default=None, metavar="SECONDS",
                       help="wall-time limit of one point: over it the point gets SIGINT "
                       "(a partial folder), is killed if still running 30 s later, and "
                       "is marked timeout")


def run_sweep(args: argparse.Namespace) -> int:
    """Run ``coopctl sweep``; print its table; return the exit code."""
    from coopctl.app.sweep import sweep

    result = sweep(args.config, args.grid, fixed=args.fixed, workers=args.workers,
                   dask_address=args.dask, out_dir=args.out, record=not args.no_record,
                   progress=True, point_timeout=args.point_timeout)
    print(result.summary())
    return result.exit_code

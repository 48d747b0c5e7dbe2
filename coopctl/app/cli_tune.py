"""The ``coopctl tune`` sub-command: its arguments and what it prints."""

from __future__ import annotations

import argparse
import sys
from typing import Any


def add_tune_parser(sub: Any) -> None:
    """Add ``tune`` to the command line's sub-parsers."""
    p = sub.add_parser("tune", help="search a config's controller settings over a space file "
                       "(Optuna; screened on the linear loop, confirmed on the plant)")
    p.add_argument("config", help="path to a YAML config")
    p.add_argument("--space", required=True, help="the space file: parameters, objectives, "
                   "constraints, variants (docs/tune.md)")
    p.add_argument("--budget", type=int, default=200,
                   help="trials to screen in the study, earlier sessions' included (default 200)")
    p.add_argument("--study", default=None,
                   help="the study's name (default the space file's name); run again with the "
                   "same name and folder to resume")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=None,
                       help="local worker processes (default min(2, CPUs))")
    where.add_argument("--dask", default=None, metavar="ADDRESS",
                       help="evaluate the trials on the Dask scheduler at ADDRESS instead (the "
                       "workers must see the config and the tune folder at the same paths)")
    p.add_argument("--out", default=None,
                   help="the tune folder (default tunes/<config name>-<study>)")
    p.add_argument("--storage", default=None, metavar="URL",
                   help="the study's database as a SQLAlchemy URL (default "
                   "sqlite:///<tune folder>/study.db)")


def run_tune(args: argparse.Namespace) -> int:
    """Run ``coopctl tune``; print the front and the folder; return the exit code."""
    from coopctl.app.tune import tune

    result = tune(args.config, args.space, budget=args.budget, study=args.study,
                  workers=args.workers, dask_address=args.dask, out_dir=args.out,
                  storage=args.storage, progress=True)
    print(f"tune folder  {result.folder}")
    print(f"{result.screened} trials screened ({result.pruned} pruned), "
          f"{result.confirmed} confirmed on the plant (* best.yaml)")
    print(result.table)
    if result.dominating:
        print("dominating the config's design on every objective: trials "
              + ", ".join(str(n) for n in result.dominating))
    if result.interrupted:
        print(f"coopctl: tune interrupted ({result.interrupted}); run the same command "
              "again to resume", file=sys.stderr)
    return result.exit_code
